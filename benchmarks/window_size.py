"""The suite at several window sizes: how small a window each method needs.

Usage::

    .venv/bin/python benchmarks/window_size.py [--windows 200,100,64] [--textures all] [--methods paper,robust] [--detail]

Every texture at slants 0/30/45 and the rotating row (as ``looming experiment
suite``), once per window size; one line per window and method
(:func:`looming.evaluation.reports.suite_summary_row`).
"""

from __future__ import annotations

import argparse
import sys

from looming.evaluation.reports import format_percent, format_value, suite_summary_row, suite_table_markdown
from looming.evaluation.suite import run_suite, suite_cases
from looming.synthetic.textures import brodatz_names, embedded_texture_names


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
            s = suite_summary_row(rows, m)
            lines.append(
                f"| {w} | {m} | {format_percent(s['median_of_row_medians'], 1, 'n/a', '%')} | {format_percent(s['worst_row_median'], 1, 'n/a', '%')} | "
                f"{s['rows_within_5pct']}/{s['rows']} | {format_value(s['slant_mae_30_45_deg'], digits=1, missing='n/a')} | "
                f"{format_percent(s['valid_fraction'], 0, unit='%')} |"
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
