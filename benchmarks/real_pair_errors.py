"""The direct alignment's error on a labelled real sequence, pair by pair (no temporal model).

Usage::

    .venv/bin/python benchmarks/real_pair_errors.py [../shared/data/real/kitti_leadcar] [--window-px 64] [--frames 53]

For every point and lag (1, 2, 4, 8 frames) over the moving frames: the keyframe
window at the point's true position in frame j aligned onto frame j + lag
(:func:`looming.robust.direct.direct_log_scale`, started at 0.8 x the true log
range ratio, the off-axis correction applied), against the lidar's
``ln(R_j / R_{j+lag})``.  Prints the median relative error (the bias) and its
standard deviation per point and lag, and the share of pairs the refinement
accepts (correlation, structure kept).
"""

from __future__ import annotations

import argparse
import contextlib
import math
from pathlib import Path
from typing import Callable

import numpy as np

import looming.robust.direct as direct
from looming.core.image import to_gray_float
from looming.evaluation.real import RealSequence, TruthPoint, load_sequence
from looming.robust.config import RobustConfig
from looming.robust.direct import direct_log_scale, direct_template

DEFAULT = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "kitti_leadcar"


@contextlib.contextmanager
def _warps(got: list):
    """Within the block, every affine warp the direct alignment ends with is appended to ``got``."""
    original = direct._align

    def align(*a, **k):
        r = original(*a, **k)
        got.append(None if r is None else r[0])
        return r

    direct._align = align
    try:
        yield
    finally:
        direct._align = original


def pair_errors(seq: RealSequence, gray: list[np.ndarray], point: TruthPoint, lag: int, window_px: int, frames: int,
                template: Callable = direct_template) -> tuple[list[tuple[float, float, float]], int]:
    """Relative errors of the direct alignment's log scale over the pairs ``lag`` frames apart
    among the first ``frames`` (``gray``: the sequence's frames as grey floats): per accepted
    pair ``(mean, along x, along y)`` (the mean is ``ln sqrt(det A)``, the method's), and the
    number of pairs tried.  ``template`` makes the keyframe's window
    (:func:`looming.robust.direct.direct_template` or a variant of it)."""
    cfg = RobustConfig()
    cam = seq.camera
    R, uv = np.asarray(point.range_m), np.asarray(point.uv)
    errs, tried = [], 0
    for j in range(0, min(frames, seq.n_frames) - lag):
        k = j + lag
        tpl = template(gray[j], uv[j], window_px, cfg)
        if tpl is None:
            continue
        tr = math.log(R[j] / R[k])
        off = cam.log_sec(uv[k]) - cam.log_sec(uv[j])
        got: list = []
        with _warps(got):
            s, c = direct_log_scale(tpl, gray[k], uv[k], 0.8 * tr, 0.0, cfg)
        tried += 1
        if not (math.isfinite(s) and c >= cfg.direct_min_corr) or not got or got[-1] is None:
            continue
        a11, a12, a21, a22 = got[-1]
        errs.append(((s - off - tr) / tr, (math.log(math.hypot(a11, a21)) - off - tr) / tr, (math.log(math.hypot(a12, a22)) - off - tr) / tr))
    return errs, tried


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequence", nargs="?", type=Path, default=DEFAULT)
    ap.add_argument("--window-px", type=int, default=64)
    ap.add_argument("--frames", type=int, default=53, help="the first frames (KITTI: 53 moving ones)")
    args = ap.parse_args(argv)
    if not (args.sequence / "truth.json").is_file():
        print(f"error: no truth.json in {args.sequence}")
        return 2
    seq = load_sequence(args.sequence)
    gray = [to_gray_float(f) for f in seq.frames]
    print(f"{seq.name}, {args.window_px} px window: direct alignment's log scale against the lidar's, per pair")
    print("| point | lag 1: bias / sd | lag 2 | lag 4 | lag 8 | accepted |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: |")
    for p in seq.points:
        cells, acc, tot = [], 0, 0
        for lag in (1, 2, 4, 8):
            errs, tried = pair_errors(seq, gray, p, lag, args.window_px, args.frames)
            acc, tot = acc + len(errs), tot + tried
            e = np.array([v[0] for v in errs])
            cells.append(f"{np.median(e) * 100:+.1f} / {np.std(e) * 100:.1f} %" if e.size else "none")
        print(f"| {p.id} | " + " | ".join(cells) + f" | {acc} of {tot} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
