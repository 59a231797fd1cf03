"""What the window's content costs on a labelled real sequence: the robust method with part of its window masked.

Usage::

    .venv/bin/python benchmarks/window_masks.py [../shared/data/real/kitti_leadcar] [--points 2,3]
        [--masks "0 1 0 1;0 0.75 0 1;0 1 0 0.7"] [--window-px 64]

A diagnostic, not a method: every mask is a rectangle ``x0 x1 y0 y1`` in fractions of the
window (``0 1 0 1`` is the whole window; ``0 0.75 0 1`` drops its right quarter), chosen by
someone who has looked at the frames.  The direct refinement's weights
(:func:`looming.robust.direct.direct_template`) are set to zero outside it, as if the
alignment knew which pixels are the surface; the spectrum still sees the whole window.
For each point and mask, the robust method runs on the point's true track (mode ``given``)
and the script prints the median relative error per frame (``looming evaluate``'s
score), the median signed error, and per pair (lag 4, started at 0.8 x the truth, no
temporal model) the log scale's bias along x, along y and as the mean (``ln sqrt(det A)``).

On KITTI's lead car it shows whether a point's error is in the window's content (road or
the car's side in it) or in the measurement: no rectangle brings point 3 below 9 %.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
from pathlib import Path

import numpy as np
from real_pair_errors import pair_errors  # this folder's script (the scripts run from here)

import looming.robust.direct as direct
import looming.robust.method as robust_method
from looming.core.image import to_gray_float
from looming.evaluation.real import MIN_LOOMING_PER_S, evaluate, load_sequence

DEFAULT = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "kitti_leadcar"
DEFAULT_MASKS = "0 1 0 1;0 0.8 0 1;0 0.75 0 1;0 0.7 0 1;0 1 0 0.8;0 1 0 0.7;0.2 1 0 1"


def masked_template(mask: tuple[float, float, float, float]):
    """:func:`looming.robust.direct.direct_template` with zero weight outside ``mask``."""
    x0, x1, y0, y1 = mask

    def template(gray, xy, window_px, cfg):
        tpl = direct.direct_template(gray, xy, window_px, cfg)
        if tpl is None:
            return None
        g = tpl.t.shape[0]
        inside = (tpl.dx >= (x0 - 0.5) * g) & (tpl.dx <= (x1 - 0.5) * g) & (tpl.dy >= (y0 - 0.5) * g) & (tpl.dy <= (y1 - 0.5) * g)
        return dataclasses.replace(tpl, w0=(tpl.w0 * inside).astype(np.float32), info=(tpl.info * inside).astype(np.float32))

    return template


@contextlib.contextmanager
def masked_templates(template):
    """Within the block, the robust method makes its direct templates with ``template``."""
    original = robust_method.direct_template
    robust_method.direct_template = template
    try:
        yield
    finally:
        robust_method.direct_template = original


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequence", nargs="?", type=Path, default=DEFAULT)
    ap.add_argument("--points", default="2,3", help="point ids, comma-separated")
    ap.add_argument("--masks", default=DEFAULT_MASKS, help="rectangles 'x0 x1 y0 y1' in window fractions, ';'-separated")
    ap.add_argument("--window-px", type=int, default=64)
    args = ap.parse_args(argv)
    if not (args.sequence / "truth.json").is_file():
        print(f"error: no truth.json in {args.sequence}")
        return 2
    try:
        ids = [int(v) for v in args.points.split(",")]
        masks = [tuple(float(v) for v in m.split()) for m in args.masks.split(";")]
    except ValueError:
        print("error: --points must be integers and --masks numbers ('x0 x1 y0 y1;...')")
        return 2
    if any(len(m) != 4 or not (0 <= m[0] < m[1] <= 1 and 0 <= m[2] < m[3] <= 1) for m in masks):
        print("error: every mask needs 0 <= x0 < x1 <= 1 and 0 <= y0 < y1 <= 1")
        return 2
    seq = load_sequence(args.sequence, point_ids=ids)
    gray = [to_gray_float(f) for f in seq.frames]
    print(f"{seq.name}, {args.window_px} px window, mode given; the direct refinement's weights masked")
    print("| point | mask x0 x1 y0 y1 | median rel. err | median signed | pairs at lag 4: x / y / mean bias | pairs accepted |")
    print("| ---: | --- | ---: | ---: | --- | ---: |")
    for p in seq.points:
        sub = dataclasses.replace(seq, points=[p])
        for m in masks:
            template = masked_template(m)
            with masked_templates(template):
                d = evaluate([sub], ["robust"], args.window_px, ["given"], keep_series=True)
            row = d["rows"][0]
            s = row["series"]
            tr = np.array(s["truth"], float)
            es = np.array([np.nan if v is None else v for v in s["estimate"]], float)
            sel = (np.abs(tr) >= MIN_LOOMING_PER_S) & np.isfinite(es)
            signed = float(np.median((es[sel] - tr[sel]) / np.abs(tr[sel]))) if sel.any() else math.nan
            errs, _ = pair_errors(seq, gray, p, 4, args.window_px, 45, template)
            bd, bx, by = (float(np.median([e[i] for e in errs])) if errs else math.nan for i in range(3))
            n = len(errs)
            err = row["median_rel_err"]
            print(f"| {p.id} | {' '.join(f'{v:g}' for v in m)} | {'none' if err is None else f'{err * 100:.1f} %'} | {signed * 100:+.1f} % | "
                  f"{bx * 100:+.1f} / {by * 100:+.1f} / {bd * 100:+.1f} % | {n} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
