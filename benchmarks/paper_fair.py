"""The paper's method under the conditions its authors had (issue 14), checked against the issue's target.

Usage::

    .venv/bin/python benchmarks/paper_fair.py [--textures D101,D66,D34,D1] [--cameras sharp,paper]
        [--out results/paper_fair] [--end-mm 400] [--figures]

Every variant of :data:`looming.evaluation.paper_fair.FAIR_VARIANTS` (as
printed; a threshold rule on the first frame, percentile or Otsu, with either
reading of the count) and the best fixed threshold in hindsight of each
reading, on the paper's textures (cane D101, plastic pellets D66, the steel
net D34, and D1) at slants 0/30/45 and the rotating surface, with today's
sharp camera and the paper's (:mod:`looming.synthetic.cameras`); approach
1000 -> 400 mm in 20 mm steps, causal estimates
(:func:`looming.evaluation.paper_fair.run_fair`).  Prints markdown tables
(median relative error per frame with the causal 3-point average / with
every three points averaged into one), the fitted density exponents, the slant
errors and the target (30 % on the paper's three textures at slants 0/30/45
with the paper's camera) per rule; writes ``fair.json`` (and with
``--figures`` the figures like figs. 7-14) into ``--out``.  The target is
reported, not enforced (exit 0).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from looming.core.io import atomic_write_json
from looming.evaluation.paper_fair import (
    FAIR_VARIANTS,
    HINDSIGHT_SPECS,
    PAPER_TEXTURES,
    density_exponent,
    fair_targets,
    fair_textures,
    run_fair,
)
from looming.evaluation.reports import format_percent, format_value

COLUMNS = list(FAIR_VARIANTS) + list(HINDSIGHT_SPECS)


def error_tables(rows, cameras) -> str:
    out = []
    for cam in cameras:
        out += [f"### camera `{cam}`: median relative error, 3-point moving average / blocks of three (the paper's)\n",
                "| texture | slant | rot | " + " | ".join(COLUMNS) + " |", "| --- | ---: | ---: |" + " ---: |" * len(COLUMNS)]
        cases = list(dict.fromkeys((r.texture, r.slant_deg, r.rotation_deg_per_step) for r in rows if r.camera == cam))
        for tex, slant, rot in cases:
            cells = []
            for lab in COLUMNS:
                rs = [r for r in rows if (r.camera, r.texture, r.slant_deg, r.rotation_deg_per_step, r.variant) == (cam, tex, slant, rot, lab)]
                if not rs:
                    cells.append("")
                    continue
                r = rs[0]
                m = format_percent(r.median_rel_err, 0, "n/a", "%")
                if r.variant == "as printed":
                    cells.append(m)  # no averaging: per frame only
                elif r.block3_median_rel_err is None:
                    cells.append(m + (f" (t={r.method.split('threshold=')[1].split()[0]})" if "threshold=" in r.method else ""))
                else:
                    cells.append(f"{m} / {format_percent(r.block3_median_rel_err, 0, 'n/a', '%')}")
            out.append(f"| {tex} | {slant:g} | {rot:+g} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def exponent_table(rows, cameras) -> str:
    out = ["### fitted exponent of the regional density against range, slant 0 (law: 2 components, 1 transitions)\n",
           "| camera | texture | " + " | ".join(COLUMNS[1:]) + " |", "| --- | --- |" + " ---: |" * (len(COLUMNS) - 1)]
    for cam in cameras:
        for tex in dict.fromkeys(r.texture for r in rows if r.camera == cam):
            cells = []
            for lab in COLUMNS[1:]:
                rs = [r for r in rows if (r.camera, r.texture, r.slant_deg, r.rotation_deg_per_step, r.variant) == (cam, tex, 0.0, 0.0, lab)]
                cells.append(f"{format_value(rs[0].density_exponent, digits=2)} ({rs[0].density_power:g})" if rs else "")
            out.append(f"| {cam} | {tex} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def slant_table(rows, cameras) -> str:
    out = ["### slant MAE (deg), eq. (17) over 8 radial lines\n",
           "| camera | texture | slant | " + " | ".join(COLUMNS[1:]) + " |", "| --- | --- | ---: |" + " ---: |" * (len(COLUMNS) - 1)]
    for cam in cameras:
        for tex in dict.fromkeys(r.texture for r in rows if r.camera == cam):
            for slant in (0.0, 30.0, 45.0):
                cells = []
                for lab in COLUMNS[1:]:
                    rs = [r for r in rows if (r.camera, r.texture, r.slant_deg, r.rotation_deg_per_step, r.variant) == (cam, tex, slant, 0.0, lab)]
                    cells.append(format_value(rs[0].slant_mae_deg, digits=1, missing="n/a") if rs else "")
                out.append(f"| {cam} | {tex} | {slant:g} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def target_lines(targets) -> str:
    out = ["### target: median <= 30 % with the paper's camera on " + ", ".join(PAPER_TEXTURES) + " at slants 0/30/45\n"]
    for t in targets:
        cells = "; ".join(
            f"{tex} " + "/".join(format_percent(c["median"], 0, "n/a", "%") if c else "n/a" for c in per.values())
            for tex, per in t["cells"].items()
        )
        out.append(f"- {'PASS' if t['met'] else 'FAIL'} (blocks of three: {'PASS' if t['met_block3'] else 'FAIL'}): "
                   f"`{t['spec']}` ({t['variant']}): {cells}")
    return "\n".join(out) + "\n"


def magnitude_fall(textures, cameras, end_mm: float) -> list[dict]:
    """The 90th percentile of the window's Sobel magnitude at 1000 mm and at the end of the approach:
    how much the plate's edges soften as it is magnified (a fixed threshold then loses them)."""
    from looming.core.image import extract_window
    from looming.paper.density import sobel_magnitude
    from looming.synthetic.cameras import camera_effects
    from looming.synthetic.scenes import ApproachScene

    out = []
    for tex in textures:
        for cam in cameras:
            scene = ApproachScene(tex, effects=camera_effects(cam), end_mm=end_mm)
            t_last = (scene.n_frames - 1) * scene.frame_period_s
            p90 = [float(np.percentile(sobel_magnitude(extract_window(scene.render(t, rng=0), scene.camera.principal_point, scene.window_px)), 90))
                   for t in (0.0, t_last)]
            name = tex if isinstance(tex, str) else tex.name
            out.append({"texture": name, "camera": cam, "far_mm": scene.range_at(0.0), "near_mm": scene.range_at(t_last),
                        "p90_far": p90[0], "p90_near": p90[1], "fall": p90[0] / p90[1]})
    return out


def account_runs(end_mm: float, seeds: list[int]) -> dict:
    """What stops the method, measured: other noise seeds of the paper's camera, and the steel net
    printed at half the size (its scan then magnified half as much over the approach)."""
    from looming.synthetic.textures import Texture, load_texture

    keep = {k: FAIR_VARIANTS[k] for k in ("components, percentile", "transitions, Otsu")}
    trans = [(0.0, 0.0), (30.0, 0.0), (45.0, 0.0)]
    texs = [t for t in PAPER_TEXTURES if t in fair_textures()]
    seed_rows = []
    for seed in seeds:
        rows, _ = run_fair(texs, ["paper"], variants=keep, hindsight={}, cases=trans, end_mm=end_mm, seed=seed)
        seed_rows += [{**r.to_dict(), "seed": seed} for r in rows]
    out = {"seeds": seed_rows}
    # the preset's blur is an assumption: half again and two thirds of it
    from dataclasses import replace

    from looming.synthetic.cameras import PAPER_CAMERA

    blur = {f"paper, blur {b:g} px": replace(PAPER_CAMERA, blur_sigma_px=b) for b in (0.7, 1.5)}
    rows, _ = run_fair(texs, blur, variants=keep, hindsight={}, cases=trans, end_mm=end_mm)
    out["blur"] = [r.to_dict() for r in rows]
    if "D34" in fair_textures():
        d34 = load_texture("D34")
        small = Texture("D34@0.8mm", d34.image, 0.8, d34.border)
        rows, _ = run_fair([small], ["paper"], variants=keep, cases=trans, end_mm=end_mm)
        out["steel_net_half_size"] = [r.to_dict() for r in rows]
        out["magnitude_fall"] = magnitude_fall([*texs, small], ["sharp", "paper"], end_mm)
    return out


def account_lines(acc: dict) -> str:
    out = ["### other noise seeds of the paper's camera (median rel. err, 3-point moving average)\n",
           "| texture | slant | variant | " + " | ".join(f"seed {s}" for s in dict.fromkeys(r["seed"] for r in acc["seeds"])) + " |",
           "| --- | ---: | --- |" + " ---: |" * len(set(r["seed"] for r in acc["seeds"]))]
    keys = list(dict.fromkeys((r["texture"], r["slant_deg"], r["variant"]) for r in acc["seeds"]))
    for tex, slant, lab in keys:
        vals = [format_percent(r["median_rel_err"], 0, "n/a", "%") for r in acc["seeds"] if (r["texture"], r["slant_deg"], r["variant"]) == (tex, slant, lab)]
        out.append(f"| {tex} | {slant:g} | {lab} | " + " | ".join(vals) + " |")
    out += ["", "### the paper's camera with another blur (median rel. err, 3-point moving average)\n",
            "| texture | slant | variant | " + " | ".join(dict.fromkeys(r["camera"] for r in acc["blur"])) + " |",
            "| --- | ---: | --- |" + " ---: |" * len(set(r["camera"] for r in acc["blur"]))]
    for tex, slant, lab in dict.fromkeys((r["texture"], r["slant_deg"], r["variant"]) for r in acc["blur"]):
        vals = [format_percent(r["median_rel_err"], 0, "n/a", "%") for r in acc["blur"] if (r["texture"], r["slant_deg"], r["variant"]) == (tex, slant, lab)]
        out.append(f"| {tex} | {slant:g} | {lab} | " + " | ".join(vals) + " |")
    if "steel_net_half_size" in acc:
        out += ["", "### the steel net (D34) printed at 0.8 mm per scan pixel instead of 1.6, paper's camera\n",
                "| slant | variant | median rel. err | density exponent (law) |", "| ---: | --- | ---: | ---: |"]
        for r in acc["steel_net_half_size"]:
            out.append(f"| {r['slant_deg']:g} | {r['variant']} | {format_percent(r['median_rel_err'], 0, 'n/a', '%')} | "
                       f"{format_value(r['density_exponent'], digits=2)} ({r['density_power']:g}) |")
        out += ["", "### 90th percentile of the window's Sobel magnitude, first and last frame\n",
                "| texture | camera | at far | at near | far / near |", "| --- | --- | ---: | ---: | ---: |"]
        for m in acc["magnitude_fall"]:
            out.append(f"| {m['texture']} | {m['camera']} | {m['p90_far']:.3f} ({m['far_mm']:g} mm) | {m['p90_near']:.3f} ({m['near_mm']:g} mm) | {m['fall']:.2f} |")
    return "\n".join(out) + "\n"


def write_figures(kept, out: Path) -> list[Path]:
    """Figures like figs. 7-14 for the paper's camera: per texture and case the as-printed method, the rules
    and the truth; per texture the density against range in each reading."""
    from looming.evaluation.figures import plot_density, plot_looming

    paths = []
    groups: dict[tuple, list] = {}
    for cam, lab, r in kept:
        groups.setdefault((cam, r.texture, r.slant_deg, r.rotation_deg_per_step), []).append((lab, r))
    show = ("as printed, 3-pt", "components, percentile", "transitions, percentile", "transitions, Otsu")
    for (cam, tex, slant, rot), items in groups.items():
        tag = f"{cam}_{tex}_" + (f"slant{slant:g}_rot{rot:+g}" if rot else f"slant{slant:g}")
        sel = [(lab, r) for lab, r in items if lab in show]
        case = f"slant {slant:g} deg" + (f", turning {rot:+g} deg/step (encoder rate)" if rot else "")
        paths.append(plot_looming([r for _, r in sel], out / f"looming_{tag}.png", labels=[lab for lab, _ in sel],
                                  title=f"{tex}, {case}, {cam} camera, paper's method"))
        if slant == 0 and not rot:
            for lab, r in items:
                if lab in ("components, percentile", "transitions, Otsu"):
                    reading = lab.split(",")[0]
                    exp = format_value(density_exponent(r), digits=2, missing="n/a")
                    paths.append(plot_density(r, out / f"density_{cam}_{tex}_{reading}.png",
                                              title=f"{tex}, {cam} camera, {lab}: exponent {exp} (law {r.density_power:g})"))
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--textures", default=None, help="comma-separated (default: D101, D66, D34 and D1, those present)")
    ap.add_argument("--cameras", default="sharp,paper")
    ap.add_argument("--end-mm", type=float, default=400.0)
    ap.add_argument("--out", type=Path, default=Path("results/paper_fair"))
    ap.add_argument("--figures", action="store_true", help="write the figures into OUT/figures/")
    ap.add_argument("--seeds", default="1,2", help="further noise seeds of the paper's camera for the account ('' for none)")
    ap.add_argument("--no-account", action="store_true", help="skip the account (seeds, the steel net at half size, Sobel magnitudes)")
    args = ap.parse_args(argv)
    textures = args.textures.split(",") if args.textures else fair_textures() + ["blobs"]
    if not fair_textures() and not args.textures:
        print("the paper's textures need the Brodatz plates (../shared/data/brodatz/), which are absent", file=sys.stderr)
        return 2
    cameras = args.cameras.split(",")
    t0 = time.time()
    rows, kept = run_fair(textures, cameras, end_mm=args.end_mm)
    elapsed = time.time() - t0
    targets = fair_targets(rows, [t for t in PAPER_TEXTURES if t in textures]) if "paper" in cameras else []
    print(error_tables(rows, cameras))
    print(exponent_table(rows, cameras))
    print(slant_table(rows, cameras))
    if targets:
        print(target_lines(targets))
    print(f"{len(rows)} rows in {elapsed:.0f} s (load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores)\n")
    account = {}
    if not args.no_account:
        account = account_runs(args.end_mm, [int(s) for s in args.seeds.split(",") if s.strip()])
        print(account_lines(account))
    atomic_write_json(args.out / "fair.json", {"rows": [r.to_dict() for r in rows], "targets": targets, "elapsed_s": elapsed,
                                               "textures": textures, "cameras": cameras, "account": account})
    if args.figures:
        print(f"{len(write_figures(kept, args.out / 'figures'))} figures in {args.out / 'figures'}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
