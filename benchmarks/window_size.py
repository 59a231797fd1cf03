"""Accuracy against window size (200, 100 and 64 px) for the paper's method and ``method="robust"``.

Usage::

    .venv/bin/python benchmarks/window_size.py [--windows 200,100,64] [--textures brick,grass,gravel,blobs,dots]
        [--methods paper,robust] [--detail]

Runs the suite's cases (slants 0, 30, 45 under translation, and the rotating
row with the encoder's slant rate; 1000 -> 400 mm in 20 mm steps) for every
window size and prints a markdown table: per window and method, the median
over rows of the per-row median relative looming error, the worst row, the
number of rows within 5 %, the median per-row slant MAE at slants 30 and 45,
and the fraction of valid frames.  ``--detail`` adds the per-row table.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from looming.evaluation.reports import suite_table_markdown
from looming.evaluation.suite import run_suite, suite_cases
from looming.synthetic.textures import brodatz_names, embedded_texture_names


def _pct(x: float | None) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{100 * x:.1f}%"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--windows", default="200,100,64")
    ap.add_argument("--textures", default=",".join(embedded_texture_names()), help="comma-separated, or 'all'")
    ap.add_argument("--methods", default="paper,robust")
    ap.add_argument("--detail", action="store_true")
    args = ap.parse_args(argv)
    textures = embedded_texture_names() + brodatz_names() if args.textures == "all" else args.textures.split(",")
    methods = args.methods.split(",")
    lines = [
        f"Textures: {', '.join(textures)}; cases: slant 0/30/45 and tilted 30 deg turning 1 deg/step (encoder rate).",
        "",
        "| window (px) | method | median of row medians | worst row median | rows within 5 % | slant MAE at 30/45 (median of rows, deg) | valid frames |",
        "| ---: | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    details = []
    for w in (int(x) for x in args.windows.split(",")):
        rows, _ = run_suite(textures, methods, cases=suite_cases(), window_px=w,
                            progress=lambda r: print(f"  {w} {r.texture} {r.slant_deg:g} {r.rotation_deg_per_step:+g} {r.method}", file=sys.stderr, flush=True))
        details.append((w, rows))
        for m in methods:
            rs = [r for r in rows if r.method == m]
            med = np.array([np.inf if r.median_rel_err is None else r.median_rel_err for r in rs])
            sl = [r.slant_mae_deg for r in rs if r.slant_deg in (30.0, 45.0) and r.rotation_deg_per_step == 0 and r.slant_mae_deg is not None]
            valid = np.mean([r.valid_fraction for r in rs])
            lines.append(
                f"| {w} | {m} | {_pct(float(np.median(med)))} | {_pct(float(np.max(med)))} | {int(np.sum(med <= 0.05))}/{len(rs)} | "
                f"{np.median(sl):.1f} | {100 * valid:.0f}% |" if sl else f"| {w} | {m} | {_pct(float(np.median(med)))} | {_pct(float(np.max(med)))} | "
                f"{int(np.sum(med <= 0.05))}/{len(rs)} | n/a | {100 * valid:.0f}% |"
            )
        print("\n".join(lines[-len(methods):]), file=sys.stderr, flush=True)
    print("\n".join(lines))
    if args.detail:
        for w, rows in details:
            print(f"\n### {w} px window\n")
            print(suite_table_markdown(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
