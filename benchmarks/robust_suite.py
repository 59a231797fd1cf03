"""The full suite for ``method="robust"`` beside ``method="paper"``, checked against the robust method's targets.

Usage::

    .venv/bin/python benchmarks/robust_suite.py [--textures all] [--methods paper,robust]
        [--window-px 200] [--out results/robust_suite.json] [--no-scale] [--figure PATH.png]

Every texture (brick, grass, gravel, blobs, dots and every Brodatz plate
present) at slants 0, 30 and 45 degrees under translation and the rotating
row (tilted 30 degrees, turning 1 degree per step, slant rate from the
"encoder"), approach 1000 -> 400 mm in 20 mm steps, causal estimates
(:func:`looming.evaluation.run_suite`).  Then ``relative_scale`` on
fronto-parallel pairs, magnifications 1.02 to 2
(:func:`looming.evaluation.scale.scale_rows`).  Prints markdown tables and
the targets (:func:`looming.evaluation.suite.robust_targets`) with
PASS/FAIL; exits 1 if a target fails.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from looming.core.io import atomic_write_json
from looming.evaluation.figures import plot_robust_vs_paper
from looming.evaluation.reports import format_percent, scale_table_markdown, suite_table_markdown
from looming.evaluation.scale import scale_rows
from looming.evaluation.suite import robust_targets, run_suite, suite_cases
from looming.synthetic.textures import brodatz_names, embedded_texture_names


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--textures", default="all", help="comma-separated names, or 'all' (embedded + Brodatz present)")
    ap.add_argument("--methods", default="paper,robust")
    ap.add_argument("--window-px", type=int, default=200)
    ap.add_argument("--out", type=Path, default=Path("results/robust_suite.json"))
    ap.add_argument("--no-scale", action="store_true", help="skip the relative_scale table")
    ap.add_argument("--figure", type=Path, default=None, help="only write the figure (estimates against truth, spectra) to this PNG")
    args = ap.parse_args(argv)
    if args.figure is not None:
        print(f"wrote {plot_robust_vs_paper(args.figure)}")
        return 0
    textures = embedded_texture_names() + brodatz_names() if args.textures == "all" else args.textures.split(",")
    methods = args.methods.split(",")
    t0 = time.time()

    def progress(row):
        print(f"  {row.texture:7s} slant {row.slant_deg:4g} rot {row.rotation_deg_per_step:+g} {row.method:7s} "
              f"median {format_percent(row.median_rel_err, 2, 'n/a', '%')}", file=sys.stderr, flush=True)

    rows, _ = run_suite(textures, methods, cases=suite_cases(), window_px=args.window_px, progress=progress)
    srows = [] if args.no_scale else scale_rows(textures)
    print(f"## Approach suite, {args.window_px} px window, 1000 -> 400 mm in 20 mm steps\n")
    print(suite_table_markdown(rows))
    if srows:
        print("## relative_scale, fronto-parallel, error |est/true - 1| (a->b)\n")
        print(scale_table_markdown(srows))
    print("## Targets (robust)\n")
    results = robust_targets(rows, srows)
    for name, ok, detail in results:
        print(f"- {'PASS' if ok else 'FAIL'}: {name}: {detail}")
    print(f"\n({time.time() - t0:.0f} s)")
    atomic_write_json(args.out, {"rows": [r.to_dict() for r in rows], "relative_scale": srows,
                                 "targets": [{"target": n, "pass": ok, "detail": d} for n, ok, d in results]})
    return 0 if all(ok for _, ok, _ in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
