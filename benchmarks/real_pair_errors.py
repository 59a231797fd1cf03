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
import math
from pathlib import Path

import numpy as np

from looming.core.image import to_gray_float
from looming.evaluation.real import load_sequence
from looming.robust.config import RobustConfig
from looming.robust.direct import direct_log_scale, direct_template

DEFAULT = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "kitti_leadcar"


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
    cfg = RobustConfig()
    frames = [to_gray_float(f) for f in seq.frames]
    cam = seq.camera

    print(f"{seq.name}, {args.window_px} px window: direct alignment's log scale against the lidar's, per pair")
    print("| point | lag 1: bias / sd | lag 2 | lag 4 | lag 8 | accepted |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: |")
    for p in seq.points:
        R, uv = np.asarray(p.range_m), np.asarray(p.uv)
        cells, acc, tot = [], 0, 0
        for lag in (1, 2, 4, 8):
            errs = []
            for j in range(0, min(args.frames, seq.n_frames) - lag):
                k = j + lag
                tpl = direct_template(frames[j], uv[j], args.window_px, cfg)
                if tpl is None:
                    continue
                tr = math.log(R[j] / R[k])
                s, c = direct_log_scale(tpl, frames[k], uv[k], 0.8 * tr, 0.0, cfg)
                tot += 1
                if not (math.isfinite(s) and c >= cfg.direct_min_corr):
                    continue
                acc += 1
                errs.append((s - (cam.log_sec(uv[k]) - cam.log_sec(uv[j])) - tr) / tr)
            e = np.array(errs)
            cells.append(f"{np.median(e) * 100:+.1f} / {np.std(e) * 100:.1f} %" if e.size else "none")
        print(f"| {p.id} | " + " | ".join(cells) + f" | {acc} of {tot} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
