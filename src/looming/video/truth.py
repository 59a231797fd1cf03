"""Measured ground truth of a real sequence: the ``truth.json`` format of ``../shared/data/real/README.md``.

``truth.json`` holds ``fps``, ``timestamps_s`` (per frame), ``width``,
``height``, ``focal_px`` (``[fx, fy]``), ``principal_point_px`` and
``points``: tracked surface points, each with ``id``, ``uv_frame0`` and per
frame ``uv`` (pixels), ``range_m`` and ``looming_per_s`` (``-d ln R / dt``,
smoothed; ``looming_raw_per_s`` the central difference).  Optional:
``window_px``, the measuring window suited to the sequence (an integer >= 16
that fits in the frame), and ``angular_velocity_rad_s``, per frame the
camera's angular velocity ``[wx, wy, wz]`` in its own frame (what a gyro on
the camera reads; ``null`` for a frame without one).  A user's own
labelled sequence in this format works the same way: ``looming estimate
--truth`` draws it in the plot.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.results import LoomingError
from ..core.validate import check_xy

__all__ = ["TruthPoint", "TruthSequence", "load_truth", "truth_looming", "compare_with_truth"]


@dataclass(frozen=True)
class TruthPoint:
    """One surface point's truth per frame: ``uv`` (N, 2) pixels, ``range_m`` (N,), ``looming_per_s`` (N,), NaN where unknown."""

    id: str
    uv: np.ndarray = field(repr=False)
    range_m: np.ndarray = field(repr=False)
    looming_per_s: np.ndarray = field(repr=False)
    #: the point's position in the first frame when the file gives it (else None)
    uv_frame0: tuple[float, float] | None = None
    #: the unsmoothed looming (central difference) when the file gives it (else None)
    looming_raw_per_s: np.ndarray | None = field(default=None, repr=False)


@dataclass(frozen=True)
class TruthSequence:
    """The truth of a sequence: frame times and the tracked points (:func:`load_truth`)."""

    fps: float
    timestamps_s: np.ndarray = field(repr=False)
    points: tuple[TruthPoint, ...] = ()
    width: int | None = None
    height: int | None = None
    focal_px: tuple[float, float] | None = None
    principal_point_px: tuple[float, float] | None = None
    source: str = ""
    #: the frames' files relative to the sequence folder, when the file lists them
    frame_files: tuple[str, ...] = ()
    #: the measuring window suited to the sequence (pixels), when the file gives one (else None)
    window_px: int | None = None
    #: (N, 3) the camera's angular velocity per frame (rad/s, camera frame), NaN rows where unknown;
    #: None when the file gives none
    angular_velocity_rad_s: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_frames(self) -> int:
        return int(self.timestamps_s.size)

    def nearest(self, index: int, xy: tuple[float, float]) -> tuple[TruthPoint | None, float]:
        """The truth point nearest to ``xy`` in frame ``index``, and its distance in pixels (None, inf when none)."""
        best, dist = None, math.inf
        if not 0 <= index < self.n_frames:
            return None, math.inf
        for p in self.points:
            u = p.uv[index]
            if np.all(np.isfinite(u)):
                d = math.hypot(float(u[0]) - xy[0], float(u[1]) - xy[1])
                if d < dist:
                    best, dist = p, d
        return best, dist


def _array(v: object, what: str, n: int, width: int = 0) -> np.ndarray:
    try:
        a = np.array([np.nan if x is None else x for x in v] if width == 0 else
                     [[np.nan] * width if x is None else x for x in v], dtype=np.float64)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise LoomingError(f"{what} must be a list of numbers") from None
    if a.shape[0] != n or (width and a.shape != (n, width)):
        raise LoomingError(f"{what} must have one entry per frame ({n}), got {a.shape[0]}")
    return a


def load_truth(path: str | os.PathLike) -> TruthSequence:
    """Read a ``truth.json``; LoomingError (one line) when it is missing or not in the format."""
    p = Path(path)
    if not p.is_file():
        raise LoomingError(f"no such truth file: {p}")
    try:
        doc = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LoomingError(f"cannot read truth {p}: {exc}") from None
    if not isinstance(doc, dict) or "timestamps_s" not in doc or "points" not in doc:
        raise LoomingError(f"truth {p} must hold 'timestamps_s' and 'points' (the format of ../shared/data/real/README.md)")
    for key in ("timestamps_s", "points"):
        if not isinstance(doc[key], list):
            raise LoomingError(f"truth {p.name}: {key} must be a list, got {type(doc[key]).__name__}")
    ts = _array(doc["timestamps_s"], f"truth {p.name}: timestamps_s", len(doc["timestamps_s"]))
    n = ts.size
    fps = doc.get("fps")
    if not isinstance(fps, (int, float)) or not fps > 0:
        fps = 1.0 / float(np.median(np.diff(ts))) if n > 1 and np.all(np.diff(ts) > 0) else 1.0
    points = []
    for i, q in enumerate(doc["points"]):
        if not isinstance(q, dict) or "uv" not in q or "looming_per_s" not in q:
            raise LoomingError(f"truth {p.name}: point {i} needs 'uv' and 'looming_per_s' per frame")
        pid = str(q.get("id", i))
        uv0 = q.get("uv_frame0")
        raw = q.get("looming_raw_per_s")
        points.append(TruthPoint(
            pid, _array(q["uv"], f"truth {p.name}: point {pid} uv", n, 2),
            _array(q.get("range_m", [None] * n), f"truth {p.name}: point {pid} range_m", n),
            _array(q["looming_per_s"], f"truth {p.name}: point {pid} looming_per_s", n),
            check_xy(f"truth {p.name}: point {pid} uv_frame0", uv0) if uv0 is not None else None,
            _array(raw, f"truth {p.name}: point {pid} looming_raw_per_s", n) if raw is not None else None,
        ))
    f = doc.get("focal_px")
    pp = doc.get("principal_point_px")
    files = doc.get("frame_files")
    return TruthSequence(
        float(fps), ts, tuple(points), doc.get("width"), doc.get("height"),
        check_xy(f"truth {p.name}: focal_px", f) if f is not None else None,
        check_xy(f"truth {p.name}: principal_point_px", pp) if pp is not None else None,
        p.name,
        tuple(str(x) for x in files) if isinstance(files, list) else (),
        _window_px(doc, p.name),
        _angular_velocity(doc.get("angular_velocity_rad_s"), p.name, n),
    )


def _window_px(doc: dict, name: str) -> int | None:
    """``window_px`` of a truth file: None when absent, else an integer >= 16 that fits in ``width x height``."""
    w = doc.get("window_px")
    if w is None:
        return None
    if isinstance(w, bool) or not isinstance(w, int):
        raise LoomingError(f"truth {name}: window_px must be an integer number of pixels (>= 16), got {w!r}")
    if w < 16:
        raise LoomingError(f"truth {name}: window_px must be >= 16 pixels, got {w}")
    size = [v for v in (doc.get("width"), doc.get("height")) if isinstance(v, int) and not isinstance(v, bool)]
    if size and w > min(size):
        raise LoomingError(f"truth {name}: window_px={w} does not fit in the {doc.get('width')} x {doc.get('height')} frames")
    return w


def _angular_velocity(v: object, name: str, n: int) -> np.ndarray | None:
    """``angular_velocity_rad_s`` of a truth file: None when absent, else (n, 3) rad/s with NaN rows
    for the frames given as null; every given reading three finite numbers of at most 100 rad/s."""
    if v is None:
        return None
    what = f"truth {name}: angular_velocity_rad_s"
    if not isinstance(v, list):
        raise LoomingError(f"{what} must be a list with one [wx, wy, wz] per frame, got {type(v).__name__}")
    if len(v) != n:
        raise LoomingError(f"{what} must have one entry per frame ({n}), got {len(v)}")
    for k, x in enumerate(v):
        if x is not None and (not isinstance(x, list) or len(x) != 3):
            raise LoomingError(f"{what}[{k}] must be three numbers [wx, wy, wz] (or null), got {x!r}")
    a = _array(v, what, n, 3)
    known = np.array([x is not None for x in v], dtype=bool)
    bad = known & ~np.isfinite(a).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise LoomingError(f"{what}[{k}] must be three finite numbers (rad/s), got {v[k]!r}")
    big = known & (np.abs(np.where(np.isfinite(a), a, 0.0)) > 100.0).any(axis=1)
    if big.any():
        k = int(np.argmax(big))
        raise LoomingError(f"{what}[{k}] must be a physical rate (each |w| <= 100 rad/s), got {v[k]!r}")
    return a


def truth_looming(truth: TruthSequence, index: int, xy: tuple[float, float] | None, max_dist_px: float) -> tuple[float, str | None]:
    """The truth looming (1/s) at frame ``index`` of the truth point nearest ``xy`` within ``max_dist_px`` (NaN, None when none)."""
    if xy is None:
        return math.nan, None
    p, d = truth.nearest(index, (float(xy[0]), float(xy[1])))
    if p is None or d > max_dist_px or not math.isfinite(float(p.looming_per_s[index])):
        return math.nan, None
    return float(p.looming_per_s[index]), p.id


def compare_with_truth(records: list[dict], truth: TruthSequence, window_px: int, time_unit: str = "s", approach_per_s: float = 1.0 / 60.0) -> dict:
    """The primary point's looming against the truth point within half a window of it, frame by frame.

    Frame ``i`` of the records is frame ``i`` of the truth.  Returns the
    number of frames compared (valid, a truth point inside the window), the
    median absolute error (1/s) over them, and the median relative error
    over those where the truth approaches (looming >= ``approach_per_s``).
    With ``time_unit="frame"`` the estimates are per frame and are turned
    into 1/s by the truth's frame rate.
    """
    per_s = truth.fps if time_unit == "frame" else 1.0
    abs_err, rel_err, ids = [], [], set()
    for r in records:
        if not r.get("valid") or r.get("looming_per_s") is None:
            continue
        L_true, pid = truth_looming(truth, int(r["index"]), r.get("fixation_xy"), window_px / 2.0)
        if pid is None:
            continue
        ids.add(pid)
        L = float(r["looming_per_s"]) * per_s
        abs_err.append(abs(L - L_true))
        if L_true >= approach_per_s:
            rel_err.append(abs(L - L_true) / L_true)
    return {
        "file": truth.source, "frames_compared": len(abs_err), "truth_points": sorted(ids),
        "median_abs_error_per_s": float(np.median(abs_err)) if abs_err else None,
        "approaching_frames_compared": len(rel_err),
        "median_rel_error_approaching": float(np.median(rel_err)) if rel_err else None,
    }
