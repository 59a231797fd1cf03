"""Looming against measured truth on real footage: labelled sequences, scored per point and method.

A sequence is a folder in the format of ``../shared/data/real/README.md``
(a user's own labelled footage in that format works the same way):

* ``frames/NNNNNN.png`` (or the paths in ``truth.json["frame_files"]``), 8-bit, in time order;
* ``truth.json`` with ``fps``, ``timestamps_s``, ``width``, ``height``,
  ``focal_px`` ``[fx, fy]``, ``principal_point_px`` ``[cx, cy]`` and ``points``:
  each with ``id``, ``uv_frame0`` and per frame ``uv``, ``range_m``,
  ``looming_per_s`` (smoothed) and ``looming_raw_per_s``.

Two modes (:data:`MODES`):

``given``
    every method is fed each point's true track as its fixation point (the
    window is cut there in the original frame): the method alone is scored;
``tracked``
    the full video path, :class:`looming.video.VideoLoomingEstimator`
    (tracking and virtual fixation), started at the point's first-frame
    position, without re-fixation (a new point would be another surface than
    the labelled one: once the tracker gives the point up, its frames are invalid).

Scores per (sequence, method, point, mode), :func:`score_series`:
``median_rel_err`` over the frames whose true looming is at least
:data:`MIN_LOOMING_PER_S` (0.02/s) in magnitude; ``mid_1e4``, the median over
valid frames of ``|ln(1 + L_est dt) - ln(1 + L_true dt)| x 1e4`` (the TSTTC
benchmark's motion-in-depth error); ``valid_fraction``; ``false_alarm_rate``,
the share of frames with ``|L_true| < 0.01/s`` whose estimate is above 0.05/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import cv2
import numpy as np

from ..core.estimator import LoomingEstimator
from ..core.geometry import Camera
from ..core.methods import parse_method_spec
from ..core.results import LoomingError, json_safe
from ..video.estimator import VideoLoomingEstimator
from ..video.truth import load_truth
from .metrics import median_or_none, mid_error_1e4, relative_error

__all__ = [
    "MODES",
    "MIN_LOOMING_PER_S",
    "STILL_LOOMING_PER_S",
    "FALSE_ALARM_LOOMING_PER_S",
    "TruthPoint",
    "RealSequence",
    "load_sequence",
    "run_point",
    "frame_scores",
    "score_series",
    "evaluate",
    "summarize_rows",
]

MODES = ("given", "tracked")
#: frames whose true looming is at least this (1/s) in magnitude count for the relative error
MIN_LOOMING_PER_S = 0.02
#: frames whose true looming is below this in magnitude count as standing still
STILL_LOOMING_PER_S = 0.01
#: an estimate above this while standing still is a false alarm
FALSE_ALARM_LOOMING_PER_S = 0.05


@dataclass(frozen=True)
class TruthPoint:
    """One tracked surface point of a sequence with its measured truth, per frame."""

    id: int
    uv_frame0: tuple[float, float]
    uv: np.ndarray = field(repr=False)  # (n, 2) pixels
    range_m: np.ndarray = field(repr=False)
    looming_per_s: np.ndarray = field(repr=False)
    looming_raw_per_s: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class RealSequence:
    """A labelled sequence: its frames (grey uint8, loaded once), times, camera and points."""

    name: str
    path: Path
    frames: list[np.ndarray] = field(repr=False)
    t_s: np.ndarray = field(repr=False)
    camera: Camera
    points: list[TruthPoint]

    @property
    def n_frames(self) -> int:
        return len(self.frames)


def load_sequence(path: str | Path, max_frames: int | None = None, point_ids: Sequence[int] | None = None) -> RealSequence:
    """Read a sequence folder (``frames/`` and ``truth.json``, read by :func:`looming.video.truth.load_truth`,
    the one parser of that format); LoomingError naming what is wrong.

    ``max_frames`` keeps the first frames only; ``point_ids`` the points with these ids only
    (each must be in the file).
    """
    p = Path(path)
    tj = p / "truth.json"
    if not p.is_dir():
        raise LoomingError(f"no such sequence folder: {p}")
    if not tj.is_file():
        raise LoomingError(f"{p} holds no truth.json (see the format in ../shared/data/real/README.md)")
    truth = load_truth(tj)
    files = list(truth.frame_files) or sorted(str(q.relative_to(p)) for q in (p / "frames").glob("*.png"))
    t = truth.timestamps_s
    n = min(len(files), len(t)) if max_frames is None else min(len(files), len(t), int(max_frames))
    if n < 3:
        raise LoomingError(f"{p}: fewer than 3 frames")
    if not np.all(np.diff(t[:n]) > 0):
        raise LoomingError(f"{tj}: timestamps_s must increase")
    for key, v in (("focal_px", truth.focal_px), ("principal_point_px", truth.principal_point_px)):
        if v is None:
            raise LoomingError(f"{tj}: truth.json has no {key!r} (see the format in ../shared/data/real/README.md)")
    (fx, fy), (cx, cy) = truth.focal_px, truth.principal_point_px
    if not (fx > 0 and fy > 0):
        raise LoomingError(f"{tj}: focal_px must be positive, got {fx:g}, {fy:g}")
    if abs(fx / fy - 1.0) > 0.01:
        raise LoomingError(f"{tj}: focal lengths {fx:g} and {fy:g} differ by more than 1 %; non-square pixels are not supported")
    frames = []
    for f in files[:n]:
        img = cv2.imread(str(p / f), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise LoomingError(f"cannot read frame {p / f}")
        frames.append(img)
    h, w = frames[0].shape
    cam = Camera(int(w), int(h), 0.5 * (fx + fy), cx, cy)
    points = []
    for q in truth.points:
        try:
            pid = int(q.id)
        except ValueError:
            raise LoomingError(f"{tj}: point ids must be integers, got {q.id!r}") from None
        uv0 = q.uv_frame0 if q.uv_frame0 is not None else (float(q.uv[0, 0]), float(q.uv[0, 1]))
        if not all(math.isfinite(v) for v in uv0):
            raise LoomingError(f"{tj}: point {pid} has no position in the first frame (uv_frame0, or uv of frame 0)")
        points.append(
            TruthPoint(
                id=pid, uv_frame0=uv0,
                uv=q.uv[:n], range_m=q.range_m[:n], looming_per_s=q.looming_per_s[:n],
                looming_raw_per_s=(q.looming_raw_per_s if q.looming_raw_per_s is not None else q.looming_per_s)[:n],
            )
        )
    if not points:
        raise LoomingError(f"{tj}: no points")
    if point_ids is not None:
        known = [q.id for q in points]
        missing = [i for i in point_ids if i not in known]
        if missing:
            raise LoomingError(f"{tj}: no point {missing[0]} (its points: {', '.join(map(str, known))})")
        points = [q for q in points if q.id in point_ids]
    return RealSequence(name=p.name, path=p, frames=frames, t_s=t[:n], camera=cam, points=points)


def run_point(seq: RealSequence, point: TruthPoint, method: str, window_px: int, mode: str) -> dict[str, np.ndarray]:
    """Run one method over one point of a sequence; per-frame ``looming_per_s`` (NaN when
    invalid), ``valid`` and the reasons."""
    if mode not in MODES:
        raise LoomingError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    n = seq.n_frames
    est_L = np.full(n, np.nan)
    valid = np.zeros(n, bool)
    reasons: list[str] = []
    if mode == "given":
        est = LoomingEstimator(seq.camera, window_px, method=method)
        for k in range(n):
            e = est.update(seq.frames[k], float(seq.t_s[k]), fixation_xy=tuple(point.uv[k]))
            valid[k], reasons = e.valid, reasons + [e.reason]
            est_L[k] = e.looming_per_s if e.valid else np.nan
    else:
        # no re-fixation: a new point would be another surface than the labelled one
        vest = VideoLoomingEstimator(seq.camera, window_px, method, fixation=point.uv_frame0, refixate=False)
        for k in range(n):
            e = vest.update(seq.frames[k], float(seq.t_s[k]))
            valid[k], reasons = e.valid, reasons + [e.reason]
            est_L[k] = e.looming_per_s if e.valid else np.nan
    return {"looming_per_s": est_L, "valid": valid, "reasons": reasons}


def frame_scores(est_L: np.ndarray, true_L: np.ndarray, t_s: np.ndarray) -> dict[str, np.ndarray]:
    """Per-frame ingredients of the scores: relative errors (moving, valid frames), MiD errors
    (valid frames with a previous frame), validity (from the second frame on), false alarms (still frames)."""
    est_L, true_L, t_s = np.asarray(est_L, float), np.asarray(true_L, float), np.asarray(t_s, float)
    valid = np.isfinite(est_L)
    dt = np.concatenate([[np.nan], np.diff(t_s)])
    moving = np.abs(true_L) >= MIN_LOOMING_PER_S
    still = np.abs(true_L) < STILL_LOOMING_PER_S
    rel = np.array([relative_error(e, t) for e, t in zip(est_L[valid & moving], true_L[valid & moving])])
    ok = valid & np.isfinite(dt) & (est_L * dt > -1)
    mid = np.array([mid_error_1e4(math.log1p(e * d), math.log1p(t * d)) for e, t, d in zip(est_L[ok], true_L[ok], dt[ok])])
    return {"rel": rel, "mid": mid, "valid": valid[1:], "still": still, "alarm": still & valid & (est_L > FALSE_ALARM_LOOMING_PER_S)}


def _scores(parts: list[dict[str, np.ndarray]]) -> dict[str, float | None]:
    cat = {k: np.concatenate([p[k] for p in parts]) if parts else np.zeros(0) for k in ("rel", "mid", "valid", "still", "alarm")}
    n_still = int(cat["still"].sum())
    return {
        "median_rel_err": median_or_none(cat["rel"]),
        "mid_1e4": median_or_none(cat["mid"]),
        "valid_fraction": float(cat["valid"].mean()) if cat["valid"].size else 0.0,
        "false_alarm_rate": float(cat["alarm"].sum() / n_still) if n_still else None,
        "false_alarms": int(cat["alarm"].sum()),
        "still_frames": n_still,
    }


def score_series(est_L: np.ndarray, true_L: np.ndarray, t_s: np.ndarray) -> dict[str, float | None]:
    """The scores of one estimate series against the truth (module docstring)."""
    return _scores([frame_scores(est_L, true_L, t_s)])


def evaluate(
    sequences: Sequence[str | Path | RealSequence],
    methods: Sequence[str],
    window_px: int = 64,
    modes: Sequence[str] = ("given",),
    progress: Callable[[dict], None] | None = None,
    keep_series: bool = False,
) -> dict[str, Any]:
    """Score every method on every point of every sequence in every mode.

    Returns ``{"rows": [...], "summary": {method: {...}}}`` (JSON-safe): one row
    per (sequence, method, point, mode) with the scores of :func:`score_series`;
    the summary pools every row's frames of a method (per mode when several).
    With ``keep_series`` each row also holds ``t_s``, ``truth`` and ``estimate``.
    """
    for m in methods:
        parse_method_spec(m)
    for mode in modes:
        if mode not in MODES:
            raise LoomingError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    rows = []
    for s in sequences:
        seq = s if isinstance(s, RealSequence) else load_sequence(s)
        for mode in modes:
            for method in methods:
                for pt in seq.points:
                    r = run_point(seq, pt, method, window_px, mode)
                    row = {"sequence": seq.name, "method": method, "point": pt.id, "mode": mode,
                           **score_series(r["looming_per_s"], pt.looming_per_s, seq.t_s)}
                    if keep_series:
                        row["series"] = {"t_s": seq.t_s, "truth": pt.looming_per_s, "estimate": r["looming_per_s"]}
                    row["_pool"] = (r["looming_per_s"], pt.looming_per_s, seq.t_s)
                    rows.append(row)
                    if progress is not None:
                        progress(row)
    summary = summarize_rows(rows, several_modes=len(modes) > 1)
    for row in rows:
        row.pop("_pool")
    return json_safe({"rows": rows, "summary": summary})


def summarize_rows(rows: list[dict], several_modes: bool = False) -> dict[str, Any]:
    """Per method (``method/mode`` when there are several modes): the scores of all its rows' frames pooled."""
    groups: dict[str, list] = {}
    for r in rows:
        key = f"{r['method']}/{r['mode']}" if several_modes else r["method"]
        groups.setdefault(key, []).append(frame_scores(*r["_pool"]))
    return {key: {k: v for k, v in _scores(parts).items() if k in ("median_rel_err", "mid_1e4", "valid_fraction", "false_alarm_rate")}
            for key, parts in groups.items()}
