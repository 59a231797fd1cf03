"""The full suite for ``method="robust"`` beside ``method="paper"``, checked against the issue's targets.

Usage::

    .venv/bin/python benchmarks/robust_suite.py [--textures all] [--methods paper,robust]
        [--window-px 200] [--out results/robust_suite.json] [--no-scale]

Every texture (brick, grass, gravel, blobs, dots and every Brodatz plate
present) at slants 0, 30 and 45 degrees under translation and the rotating
row (tilted 30 degrees, turning 1 degree per step, slant rate from the
"encoder"), approach 1000 -> 400 mm in 20 mm steps, causal estimates.  Then
``relative_scale`` on fronto-parallel pairs, magnifications 1.02 to 2.

Targets (robust): median relative looming error <= 5 % in every translation
row, no row above 10 %, rotating rows <= 8 %; slant MAE <= 3 deg at slants 30
and 45 on the isotropic textures (``looming.synthetic.textures.ISOTROPIC``);
``relative_scale`` within 2 % from 1.02 to 2.  Prints markdown tables and a
list of the targets with PASS/FAIL; exits 1 if a target fails.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from looming import relative_scale
from looming.core.geometry import plane_from_slant_tilt
from looming.evaluation.reports import suite_table_markdown
from looming.evaluation.suite import run_suite, suite_cases
from looming.synthetic.render import render_plane
from looming.synthetic.scenes import DEFAULT_CAMERA
from looming.synthetic.textures import ISOTROPIC, brodatz_names, embedded_texture_names, load_texture

SCALES = (1.02, 1.05, 1.1, 1.25, 1.5, 2.0)


def scale_rows(textures: list[str], r0_mm: float = 800.0) -> list[dict]:
    """Relative scale of fronto-parallel pairs ``(r0, r0 / m)``, both directions."""
    cam = DEFAULT_CAMERA
    roi = (20, 20, cam.width - 20, cam.height - 20)  # room for a window enlarged by 2
    rows = []
    for tex_name in textures:
        tex = load_texture(tex_name)
        a = render_plane(cam, tex, plane_from_slant_tilt(r0_mm), roi=roi)
        for m in SCALES:
            b = render_plane(cam, tex, plane_from_slant_tilt(r0_mm / m), roi=roi)
            fwd, back = relative_scale(a, b, cam), relative_scale(b, a, cam)
            rows.append(
                {
                    "texture": tex_name, "true": m,
                    "est": fwd.scale if fwd.valid else None, "err": abs(fwd.scale / m - 1) if fwd.valid else None,
                    "est_inverse": back.scale if back.valid else None,
                    "err_inverse": abs(back.scale * m - 1) if back.valid else None,
                }
            )
    return rows


def scale_table_markdown(rows: list[dict]) -> str:
    texs = list(dict.fromkeys(r["texture"] for r in rows))
    head = "| texture | " + " | ".join(f"{m:g}" for m in SCALES) + " | worst (a->b, b->a) |"
    lines = [head, "| --- |" + " ---: |" * (len(SCALES) + 1)]
    for t in texs:
        rs = [r for r in rows if r["texture"] == t]
        cells = [("invalid" if r["err"] is None else f"{100 * r['err']:.2f}%") for r in rs]
        errs = [e for r in rs for e in (r["err"], r["err_inverse"])]
        worst = "invalid" if any(e is None for e in errs) else f"{100 * max(errs):.2f}%"
        lines.append(f"| {t} | " + " | ".join(cells) + f" | {worst} |")
    return "\n".join(lines) + "\n"


def figure(path: Path, texture: str = "gravel", slant_deg: float = 45.0) -> None:
    """Looming of both methods against the truth on one approach, and the log-polar
    radial spectrum of the fixated window at three ranges (it shifts by ln of the range ratio)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from looming import LoomingEstimator
    from looming.robust import window_spectrum
    from looming.synthetic.scenes import ApproachScene

    scene = ApproachScene(texture, slant_deg=slant_deg)
    frames = list(scene.frames())
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    ax = axes[0]
    ranges = [f.range_mm for f in frames]
    ax.plot(ranges, [f.looming_true_per_s for f in frames], "k-", label="truth")
    for m, style in (("paper", "C3o--"), ("robust", "C0s-")):
        est = LoomingEstimator(scene.camera, scene.window_px, method=m)
        vals = [est.update(f.image, f.t_s, slant_rate_rad_s=f.slant_rate_rad_s) for f in frames]
        ax.plot(ranges, [v.looming_per_s if v.valid else np.nan for v in vals], style, ms=3, label=m)
    ax.set_xlim(max(ranges) + 10, min(ranges) - 10)
    ax.set_ylim(0, 0.1)
    ax.set_xlabel("range (mm)")
    ax.set_ylabel("looming (1/s)")
    ax.set_title(f"{texture}, slant {slant_deg:g} deg, causal estimates")
    ax.legend()
    ax = axes[1]
    blobs = load_texture("blobs")
    cam = scene.camera
    for r_mm in (1000.0, 700.0, 400.0):
        img = render_plane(cam, blobs, plane_from_slant_tilt(r_mm), roi=(100, 100, cam.width - 100, cam.height - 100))
        sp = window_spectrum(img, cam.principal_point, scene.window_px)
        g = sp.grid
        ax.plot(g.u - np.log(scene.window_px), np.log(sp.power.mean(axis=0)), label=f"R = {r_mm:.0f} mm")
    ax.set_xlabel("ln(spatial frequency, cycles/px)")
    ax.set_ylabel("ln power (mean over directions)")
    ax.set_title("blobs: the spectrum moves by ln(R1/R2)")
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)


def check_targets(rows, srows) -> list[tuple[str, bool, str]]:
    out = []
    rob = [r for r in rows if r.method == "robust"]
    trans = [r for r in rob if r.rotation_deg_per_step == 0]
    rot = [r for r in rob if r.rotation_deg_per_step != 0]

    def worst(rs, key):
        vals = [getattr(r, key) for r in rs]
        if any(v is None for v in vals):
            return math.inf, "a row has no valid estimate"
        i = int(np.argmax(vals))
        return vals[i], f"{rs[i].texture} slant {rs[i].slant_deg:g} rot {rs[i].rotation_deg_per_step:+g}"

    w, where = worst(trans, "median_rel_err")
    out.append(("translation rows: median rel. err <= 5 % in each row", w <= 0.05, f"worst {100 * w:.2f} % ({where})"))
    out.append(("no translation row above 10 %", w <= 0.10, f"worst {100 * w:.2f} %"))
    if rot:
        w, where = worst(rot, "median_rel_err")
        out.append(("rotating rows: median rel. err <= 8 %", w <= 0.08, f"worst {100 * w:.2f} % ({where})"))
    iso = [r for r in trans if r.texture in ISOTROPIC and r.slant_deg in (30.0, 45.0)]
    if iso:
        w, where = worst(iso, "slant_mae_deg")
        fails = [f"{r.texture}@{r.slant_deg:g}: {r.slant_mae_deg:.1f}" for r in iso if r.slant_mae_deg is None or r.slant_mae_deg > 3.0]
        out.append(("slant MAE <= 3 deg at 30/45 on isotropic textures", w <= 3.0, f"worst {w:.2f} deg ({where}); over: {', '.join(fails) or 'none'}"))
    if srows:
        errs = [e for r in srows for e in (r["err"], r["err_inverse"])]
        w = math.inf if any(e is None for e in errs) else max(errs)
        out.append(("relative_scale within 2 % from 1.02 to 2", w <= 0.02, f"worst {100 * w:.3f} %"))
    return out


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
        figure(args.figure)
        print(f"wrote {args.figure}")
        return 0
    textures = embedded_texture_names() + brodatz_names() if args.textures == "all" else args.textures.split(",")
    methods = args.methods.split(",")
    t0 = time.time()

    def progress(row):
        print(f"  {row.texture:7s} slant {row.slant_deg:4g} rot {row.rotation_deg_per_step:+g} {row.method:7s} "
              f"median {row.median_rel_err if row.median_rel_err is None else f'{100 * row.median_rel_err:.2f}%'}", file=sys.stderr, flush=True)

    rows, _ = run_suite(textures, methods, cases=suite_cases(), window_px=args.window_px, progress=progress)
    srows = [] if args.no_scale else scale_rows([t for t in textures])
    print(f"## Approach suite, {args.window_px} px window, 1000 -> 400 mm in 20 mm steps\n")
    print(suite_table_markdown(rows))
    if srows:
        print("## relative_scale, fronto-parallel, error |est/true - 1| (a->b)\n")
        print(scale_table_markdown(srows))
    print("## Targets (robust)\n")
    results = check_targets(rows, srows)
    for name, ok, detail in results:
        print(f"- {'PASS' if ok else 'FAIL'}: {name}: {detail}")
    print(f"\n({time.time() - t0:.0f} s)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"rows": [r.to_dict() for r in rows], "relative_scale": srows,
                                    "targets": [{"target": n, "pass": ok, "detail": d} for n, ok, d in results]}, indent=2))
    return 0 if all(ok for _, ok, _ in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
