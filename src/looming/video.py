"""Frame sources and result writers for ``looming estimate``, streaming one frame at a time.

Sources (:func:`open_source`): a video file, a folder or glob of images
(sorted by name, numbers in names compared as numbers), or a camera index.
Each yields :class:`Frame` values; nothing but the current frame is held in
memory.  Frames keep their type: grey, colour (converted to RGB order) and
16-bit images all pass to :func:`looming.image.to_gray_float`.

Writers: :class:`CsvFrameWriter` writes and flushes one row per frame, so an
interrupted run leaves a complete CSV of the frames done;
:func:`write_result_json` writes the whole document atomically (at the end or
on error); :class:`OverlayWriter` draws the window, the fixation point, the
looming and the time to contact on each frame of an MP4; :func:`write_plot`
plots looming and time to contact against time.

:func:`process_stream` is the loop that the command line runs: it reads,
estimates and writes frame by frame and finishes every writer when it stops
early.

:class:`FreeCameraScene` renders a free (non-fixating) camera approaching a
textured plane, with the ground truth of the surface point that a tracker
should follow: the test sequences and the benchmark of this module.
"""

from __future__ import annotations

import csv
import glob as _glob
import math
import os
import re
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import cv2
import numpy as np

from .geometry import Camera, CameraPose, Plane, looming_from_range_fn, plane_from_slant_tilt, range_along_ray_mm, rotation_about_axis
from .io import atomic_write_json
from .render import CameraEffects, render_plane
from .textures import Texture, load_texture
from .types import LoomingError, LoomingEstimate

__all__ = [
    "IMAGE_SUFFIXES",
    "Frame",
    "ImageSequenceSource",
    "VideoFileSource",
    "CameraSource",
    "open_source",
    "frame_record",
    "summarise_records",
    "CsvFrameWriter",
    "write_result_json",
    "OverlayWriter",
    "display_bgr",
    "draw_overlay",
    "write_plot",
    "writable_path",
    "process_stream",
    "FreeCameraScene",
    "FreeCameraFrame",
]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm", ".pnm", ".webp")


def _quiet_opencv() -> None:
    """Silence OpenCV's own warnings (they go straight to file descriptor 2)."""
    try:
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    except AttributeError:  # pragma: no cover - older builds
        pass


# --------------------------------------------------------------------------- sources


@dataclass(frozen=True)
class Frame:
    """One frame of a source: ``image`` as read (grey, RGB or RGBA; uint8, uint16 or float)."""

    index: int
    t_s: float
    image: np.ndarray = field(repr=False)
    name: str = ""


def _to_rgb(img: np.ndarray) -> np.ndarray:
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    if img.ndim == 3 and img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGBA)
    if img.ndim == 3 and img.shape[2] == 1:
        return img[..., 0]
    return img


def _natural_key(path: Path) -> list:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", path.name)]


class ImageSequenceSource:
    """Images of a folder or a glob pattern, in name order, at ``fps`` frames per second.

    Raises
    ------
    LoomingError
        When no image matches, an image cannot be read, or an image's size
        differs from the first one's (at that frame: the frames before it have
        been processed).
    """

    def __init__(self, spec: str, fps: float = 1.0) -> None:
        _check_fps(fps)
        p = Path(spec)
        if p.is_dir():
            paths = [q for q in p.iterdir() if q.is_file() and q.suffix.lower() in IMAGE_SUFFIXES]
            where = f"folder {spec}"
        else:
            paths = [Path(q) for q in _glob.glob(spec) if Path(q).is_file()]
            where = f"pattern {spec}"
        if not paths:
            raise LoomingError(f"no images ({', '.join(IMAGE_SUFFIXES[:4])} ...) in {where}")
        self.paths = sorted(paths, key=_natural_key)
        self.fps = float(fps)
        self.description = where
        first = self._read(self.paths[0])
        self.height, self.width = first.shape[:2]
        self._first = first

    def __len__(self) -> int:
        return len(self.paths)

    @staticmethod
    def _read(path: Path) -> np.ndarray:
        _quiet_opencv()
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None or img.size == 0:
            raise LoomingError(f"cannot read image {path} (not an image, or corrupt)")
        return _to_rgb(img)

    def __iter__(self) -> Iterator[Frame]:
        for i, path in enumerate(self.paths):
            img = self._first if i == 0 else self._read(path)
            if img.shape[:2] != (self.height, self.width):
                raise LoomingError(
                    f"image {path.name} is {img.shape[1]} x {img.shape[0]} but the first image is {self.width} x {self.height}"
                )
            yield Frame(index=i, t_s=i / self.fps, image=img, name=path.name)
        self._first = None

    def close(self) -> None:
        self._first = None


class _CaptureSource:
    """Frames of an open ``cv2.VideoCapture``; the first frame is read at once, so a source
    that opens but gives nothing fails at open with ``empty_message``."""

    def __init__(self, cap: "cv2.VideoCapture", empty_message: str) -> None:
        ok, first = cap.read()
        if not ok or first is None:
            cap.release()
            raise LoomingError(empty_message)
        self._cap, self._first = cap, _to_rgb(first)
        self.height, self.width = first.shape[:2]

    def _time(self, index: int) -> float:
        raise NotImplementedError

    def __iter__(self) -> Iterator[Frame]:
        i, img = 0, self._first
        self._first = None
        while img is not None:
            if img.shape[:2] != (self.height, self.width):
                raise LoomingError(f"frame {i} is {img.shape[1]} x {img.shape[0]} but the first is {self.width} x {self.height}")
            yield Frame(index=i, t_s=self._time(i), image=img, name=str(i))
            ok, nxt = self._cap.read()
            img = _to_rgb(nxt) if ok and nxt is not None else None
            i += 1
        self.close()

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None


class VideoFileSource(_CaptureSource):
    """Frames of a video file, timed by the container's frame rate (or ``fps`` when given)."""

    def __init__(self, path: str, fps: float | None = None) -> None:
        p = Path(path)
        if not p.is_file():
            raise LoomingError(f"no such video file: {path}")
        if p.stat().st_size == 0:
            raise LoomingError(f"video file {path} is empty")
        _quiet_opencv()
        cap = cv2.VideoCapture(str(p))
        if not cap.isOpened():
            raise LoomingError(f"cannot open video {path} (not a video, corrupt, or an unsupported codec)")
        super().__init__(cap, f"video {path} holds no readable frames")
        if fps is None:
            fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
            if not math.isfinite(fps) or fps <= 0:
                self.close()
                raise LoomingError(f"video {path} does not state its frame rate; give --fps")
        _check_fps(fps)
        self.fps = float(fps)
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        self._count = n if n > 0 else None
        self.description = f"video {path}"

    def __len__(self) -> int:
        """Frame count stated by the container (0 when unknown)."""
        return self._count or 0

    def _time(self, index: int) -> float:
        return index / self.fps


class CameraSource(_CaptureSource):
    """Live frames of camera ``index``, timed by the monotonic clock from the first frame."""

    def __init__(self, index: int) -> None:
        _quiet_opencv()
        cap = cv2.VideoCapture(int(index))
        if not cap.isOpened():
            raise LoomingError(f"cannot open camera {index}")
        super().__init__(cap, f"camera {index} opened but gives no frames")
        self._t0 = time.monotonic()
        self.fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0) or None
        self.description = f"camera {index}"

    def _time(self, index: int) -> float:
        return 0.0 if index == 0 else time.monotonic() - self._t0


def _check_fps(fps: float) -> None:
    if not isinstance(fps, (int, float)) or not math.isfinite(fps) or fps <= 0:
        raise LoomingError(f"fps must be a positive number, got {fps!r}")


def open_source(spec: str, fps: float | None = None) -> ImageSequenceSource | VideoFileSource | CameraSource:
    """Open ``spec``: a camera index (``"0"``), a folder, a glob pattern, a video file or one image.

    ``fps`` times image sequences (default 1 frame per second) and overrides
    the frame rate of a video file.
    """
    spec = str(spec)
    if re.fullmatch(r"\d+", spec) and not Path(spec).exists():
        return CameraSource(int(spec))
    p = Path(spec)
    if p.is_dir() or (any(c in spec for c in "*?[") and not p.exists()):
        return ImageSequenceSource(spec, fps if fps is not None else 1.0)
    if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES:
        return ImageSequenceSource(spec, fps if fps is not None else 1.0)
    if not p.exists():
        raise LoomingError(f"no such file, folder or camera: {spec}")
    return VideoFileSource(spec, fps)


# --------------------------------------------------------------------------- records and writers

CSV_FIELDS = ("index", "t_s", "looming_per_s", "ttc_s", "slant_deg", "fixation_x", "fixation_y", "valid", "reason")


def _finite(v: float) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def frame_record(index: int, estimate: LoomingEstimate) -> dict[str, Any]:
    """The JSON record of one frame (non-finite numbers become None)."""
    fx = estimate.extras.get("fixation_xy")
    return {
        "index": int(index),
        "t_s": float(estimate.t_s),
        "looming_per_s": _finite(estimate.looming_per_s) if estimate.valid else None,
        "ttc_s": _finite(estimate.ttc_s),
        "slant_deg": _finite(math.degrees(estimate.slant_rad)) if math.isfinite(estimate.slant_rad) else None,
        "fixation_xy": [round(float(fx[0]), 3), round(float(fx[1]), 3)] if fx is not None else None,
        "valid": bool(estimate.valid),
        "reason": estimate.reason,
    }


def summarise_records(records: list[dict[str, Any]]) -> dict[str, Any]:
    """``{"frames", "valid_fraction", "median_looming_per_s"}`` of the frame records."""
    n = len(records)
    vals = [r["looming_per_s"] for r in records if r["valid"] and r["looming_per_s"] is not None]
    return {
        "frames": n,
        "valid_fraction": (len(vals) / n) if n else 0.0,
        "median_looming_per_s": float(np.median(vals)) if vals else None,
    }


class CsvFrameWriter:
    """One CSV row per frame, flushed at once (columns :data:`CSV_FIELDS`)."""

    def __init__(self, path: str | os.PathLike) -> None:
        p = writable_path(path, "CSV")
        try:
            self._fh = open(p, "w", newline="")
        except OSError as exc:
            raise LoomingError(f"cannot write CSV {p}: {exc.strerror}") from None
        self._w = csv.writer(self._fh)
        self._w.writerow(CSV_FIELDS)
        self._fh.flush()

    def write(self, rec: dict[str, Any]) -> None:
        fx = rec["fixation_xy"] or (None, None)
        row = {**rec, "fixation_x": fx[0], "fixation_y": fx[1]}
        self._w.writerow(["" if row[k] is None else row[k] for k in CSV_FIELDS])
        self._fh.flush()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


def write_result_json(path: str | os.PathLike, records: list[dict[str, Any]], meta: dict[str, Any] | None = None) -> Path:
    """Write ``{"frames": [...], "summary": {...}}`` atomically (a temporary file renamed onto ``path``)."""
    return atomic_write_json(path, result_document(records, meta))


def result_document(records: list[dict[str, Any]], meta: dict[str, Any] | None = None) -> dict[str, Any]:
    return {"frames": records, "summary": {**summarise_records(records), **(meta or {})}}


def display_bgr(image: np.ndarray) -> np.ndarray:
    """An 8-bit BGR picture of a source frame (grey, RGB(A); uint8, uint16 or float 0..1)."""
    a = np.asarray(image)
    if a.dtype == np.uint16:
        a = (a >> 8).astype(np.uint8)
    elif a.dtype != np.uint8:
        a = np.clip(np.nan_to_num(a.astype(np.float32)) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    if a.ndim == 2:
        return cv2.cvtColor(a, cv2.COLOR_GRAY2BGR)
    if a.shape[2] == 4:
        return cv2.cvtColor(a, cv2.COLOR_RGBA2BGR)
    return cv2.cvtColor(a, cv2.COLOR_RGB2BGR)


def _fmt_ttc(ttc_s: float) -> str:
    return f"{ttc_s:.1f} s" if math.isfinite(ttc_s) else "--"


def draw_overlay(bgr: np.ndarray, estimate: LoomingEstimate, window_quad: np.ndarray | None) -> np.ndarray:
    """Draw the window (a 4 x 2 quadrilateral in the frame), the fixation point, looming and TTC."""
    out = bgr.copy()
    h, w = out.shape[:2]
    k = max(1.0, w / 640.0)
    green, red, white = (60, 220, 60), (60, 60, 230), (255, 255, 255)
    colour = green if estimate.valid else red
    if window_quad is not None:
        cv2.polylines(out, [np.round(window_quad).astype(np.int32).reshape(-1, 1, 2)], True, colour, max(1, int(k)), cv2.LINE_AA)
    fx = estimate.extras.get("fixation_xy")
    if fx is not None:
        c = (int(round(fx[0])), int(round(fx[1])))
        cv2.drawMarker(out, c, colour, cv2.MARKER_CROSS, int(18 * k), max(1, int(2 * k)), cv2.LINE_AA)
    if estimate.valid:
        lines = [f"looming {estimate.looming_per_s:+.4f} /s", f"time to contact {_fmt_ttc(estimate.ttc_s)}"]
    else:
        lines = [f"invalid: {estimate.reason[:60]}"]
    lines.insert(0, f"t = {estimate.t_s:.2f} s")
    scale, thick = 0.5 * k, max(1, int(k))
    widths = [cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)[0][0] for t in lines]
    x1, y1 = min(w, int(16 * k + max(widths))), min(h, int((12 + 20 * len(lines)) * k))
    out[:y1, :x1] = (0.35 * out[:y1, :x1]).astype(np.uint8)  # a dark panel under the text
    for i, text in enumerate(lines):
        org = (int(8 * k), int((22 + 20 * i) * k))
        cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, white if i == 0 else colour, thick, cv2.LINE_AA)
    return out


class OverlayWriter:
    """MP4 (``mp4v``) of the frames with :func:`draw_overlay` drawn on each."""

    def __init__(self, path: str | os.PathLike, fps: float, width: int, height: int) -> None:
        p = writable_path(path, "overlay video")
        _quiet_opencv()
        self._vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (int(width), int(height)))
        if not self._vw.isOpened():
            raise LoomingError(f"cannot write overlay video {p} (use a .mp4 path)")
        self.path = p

    def write(self, bgr: np.ndarray) -> None:
        self._vw.write(bgr)

    def close(self) -> None:
        if self._vw is not None:
            self._vw.release()
            self._vw = None


def write_plot(path: str | os.PathLike, records: list[dict[str, Any]], title: str = "") -> Path:
    """Looming and time to contact against time (valid frames), as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([r["t_s"] for r in records if r["valid"] and r["looming_per_s"] is not None], dtype=float)
    L = np.array([r["looming_per_s"] for r in records if r["valid"] and r["looming_per_s"] is not None], dtype=float)
    ttc = np.where(L > 0, 1.0 / np.where(L > 0, L, 1.0), np.nan)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    a1.plot(t, L, ".-", lw=1)
    a1.axhline(0, color="0.6", lw=0.8)
    a1.set_ylabel("looming L (1/s)")
    a2.plot(t, ttc, ".-", lw=1, color="C1")
    a2.set_ylabel("time to contact 1/L (s)")
    a2.set_xlabel("time (s)")
    if np.any(np.isfinite(ttc)):
        a2.set_ylim(0, float(np.nanpercentile(ttc, 95)) * 1.2)
    if title:
        a1.set_title(title)
    fig.tight_layout()
    p = writable_path(path, "plot")
    try:
        fig.savefig(p, dpi=100)
    except OSError as exc:
        raise LoomingError(f"cannot write plot {p}: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return p


def writable_path(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path, its folder created; a LoomingError naming ``what`` when it cannot be written."""
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LoomingError(f"cannot write {what} {p}: {exc.strerror or exc}") from None
    if p.is_dir() or not os.access(p.parent, os.W_OK):
        raise LoomingError(f"cannot write {what} {p}: not a writable file path")
    return p


def _window_quad(estimator: Any, estimate: LoomingEstimate) -> np.ndarray | None:
    """The measuring window in the source frame: the square, or its preimage under the virtual rotation."""
    fx = estimate.extras.get("fixation_xy")
    if fx is None:
        return None
    cam, half = estimator.camera, estimator.window_px / 2.0
    if getattr(estimator, "virtual_fixation", False):
        from .fixation import virtual_fixation_homography

        cx, cy = cam.principal_point
        sq = np.array([[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half], [cx - half, cy + half]], dtype=np.float64)
        Hinv = np.linalg.inv(virtual_fixation_homography(cam, fx))
        return cv2.perspectiveTransform(sq.reshape(-1, 1, 2), Hinv).reshape(-1, 2)
    x, y = fx
    return np.array([[x - half, y - half], [x + half, y - half], [x + half, y + half], [x - half, y + half]])


def process_stream(
    frames: Iterable[Frame],
    estimator: Any,
    csv_writer: CsvFrameWriter | None = None,
    overlay: OverlayWriter | None = None,
    on_frame: Callable[[dict[str, Any]], None] | None = None,
    finish: Callable[[list[dict[str, Any]], BaseException | None], None] | None = None,
) -> list[dict[str, Any]]:
    """Read, estimate and write one frame at a time; returns the frame records.

    ``estimator`` is a :class:`looming.fixation.VideoLoomingEstimator` (or
    anything with ``update(image, t_s) -> LoomingEstimate``).  Each record is
    written to the CSV (and flushed) and each overlay frame to the MP4 as soon
    as it is made.  Whatever stops the loop (the end, an error, Ctrl-C),
    the writers are closed and ``finish(records, error)`` runs (it writes the
    JSON document) before the error propagates.
    """
    records: list[dict[str, Any]] = []
    error: BaseException | None = None
    try:
        for fr in frames:
            est = estimator.update(fr.image, fr.t_s)
            rec = frame_record(fr.index, est)
            records.append(rec)
            if csv_writer is not None:
                csv_writer.write(rec)
            if overlay is not None:
                overlay.write(draw_overlay(display_bgr(fr.image), est, _window_quad(estimator, est)))
            if on_frame is not None:
                on_frame(rec)
    except BaseException as exc:  # noqa: BLE001 - re-raised after the writers are finished
        error = exc
        raise
    finally:
        if csv_writer is not None:
            csv_writer.close()
        if overlay is not None:
            overlay.close()
        if finish is not None:
            finish(records, error)
    return records


# --------------------------------------------------------------------------- a rendered free camera


@dataclass(frozen=True)
class FreeCameraFrame:
    """One rendered frame with the ground truth of the surface point ``P``.

    ``point_xy`` is the true projection of ``P``; ``range_mm`` the range to
    it; ``looming_true_per_s`` the instantaneous ``-(dR/dt)/R`` at ``t_s``
    (eq. 1 of the paper), of the range along the ray through ``point_xy``.
    """

    index: int
    t_s: float
    image: np.ndarray = field(repr=False)
    point_xy: tuple[float, float]
    range_mm: float
    looming_true_per_s: float
    pose: CameraPose = field(repr=False)


@dataclass(frozen=True)
class FreeCameraScene:
    """A camera without a fixating head approaching a textured plane.

    The camera starts at the world origin looking along +z at the surface
    point ``P = (0, 0, start_mm)``.  It moves ``step_mm`` per frame (1 s) in
    a direction ``heading_deg`` away from ``P`` (towards ``drift_dir_deg`` in
    the image; the point then drifts outwards as the camera approaches) and
    yaws linearly to ``yaw_deg`` (about its own y axis) and rolls linearly to
    ``roll_deg`` (about its optical axis) by the last frame.  ``effects`` are
    applied to every frame, with the gain multiplied by
    ``1 + gain_flicker sin(k)`` in frame ``k`` (exposure changing from frame
    to frame).
    With ``fixate=True`` the camera instead turns each frame so that ``P``
    sits exactly on the principal point: the perfect gimbal, for comparison.

    The plane passes through ``P`` with ``slant_deg``/``tilt_deg`` relative
    to the initial line of sight (:func:`looming.geometry.plane_from_slant_tilt`).

    ``roi_px`` renders only a square of that side around the true projection
    (None: the whole frame).
    """

    texture: str | Texture = "blobs"
    slant_deg: float = 0.0
    tilt_deg: float = 90.0
    heading_deg: float = 0.0
    drift_dir_deg: float = 0.0
    yaw_deg: float = 0.0
    roll_deg: float = 0.0
    gain_flicker: float = 0.0
    fixate: bool = False
    start_mm: float = 1000.0
    step_mm: float = 20.0
    end_mm: float = 400.0
    camera: Camera = Camera(512, 512, 800.0)
    supersample: int = 4
    roi_px: int | None = None
    effects: CameraEffects | None = None
    seed: int = 0

    @property
    def n_frames(self) -> int:
        return int(round((self.start_mm - self.end_mm) / self.step_mm)) + 1

    @property
    def plane(self) -> Plane:
        return plane_from_slant_tilt(self.start_mm, math.radians(self.slant_deg), math.radians(self.tilt_deg))

    @property
    def point_world(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.start_mm])

    def _heading(self) -> np.ndarray:
        a, d = math.radians(self.heading_deg), math.radians(self.drift_dir_deg)
        # moving away from P towards -d in the image makes P drift towards +d
        return np.array([-math.sin(a) * math.cos(d), -math.sin(a) * math.sin(d), math.cos(a)])

    def pose_at(self, t_s: float) -> CameraPose:
        c = self._heading() * self.step_mm * t_s
        T = max(self.n_frames - 1, 1)
        R = rotation_about_axis((0.0, 1.0, 0.0), math.radians(self.yaw_deg) * t_s / T).T
        if self.roll_deg:
            R = rotation_about_axis((0.0, 0.0, 1.0), math.radians(self.roll_deg) * t_s / T) @ R
        pose = CameraPose(R_cam_from_world=R, center_world=c)
        if self.fixate:
            from .fixation import rotation_fixating

            xy = self.camera.project(pose.cam_from_world(self.point_world))[0]
            pose = CameraPose(R_cam_from_world=rotation_fixating(self.camera, xy) @ R, center_world=c)
        return pose

    def point_xy_at(self, t_s: float) -> tuple[float, float]:
        xy = self.camera.project(self.pose_at(t_s).cam_from_world(self.point_world))[0]
        return (float(xy[0]), float(xy[1]))

    def range_at(self, t_s: float) -> float:
        """Range to ``P`` along the ray through its true projection."""
        return range_along_ray_mm(self.camera, self.plane, self.pose_at(t_s), self.point_xy_at(t_s))

    def _texture(self) -> Texture:
        return self.texture if isinstance(self.texture, Texture) else load_texture(self.texture)

    def frames(self) -> Iterator[FreeCameraFrame]:
        tex, plane, cam = self._texture(), self.plane, self.camera
        rng = np.random.default_rng(self.seed)
        for k in range(self.n_frames):
            t = float(k)
            pose = self.pose_at(t)
            xy = self.point_xy_at(t)
            roi = None
            if self.roi_px is not None:
                h = self.roi_px // 2
                roi = (int(xy[0]) - h, int(xy[1]) - h, int(xy[0]) + h, int(xy[1]) + h)
            fx = self.effects
            if self.gain_flicker:
                fx = replace(fx or CameraEffects(), gain=(fx or CameraEffects()).gain * (1.0 + self.gain_flicker * math.sin(k)))
            img = render_plane(cam, tex, plane, pose, supersample=self.supersample, roi=roi, effects=fx, rng=rng)
            yield FreeCameraFrame(
                index=k, t_s=t, image=img, point_xy=xy, range_mm=self.range_at(t),
                looming_true_per_s=looming_from_range_fn(self.range_at, t), pose=pose,
            )
