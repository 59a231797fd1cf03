"""The ``handheld_real`` condition as labelled sequences, scored by ``looming evaluate`` like the real clips.

Usage::

    .venv/bin/python benchmarks/handheld_real.py [--out /tmp/looming_handheld_real] [--seeds 0,1]
        [--variants approach,recede] [--methods robust,ecc_affine,flow_divergence,horn,keypoint_scale]
        [--mode both] [--window-px 96] [--real] [--keep]

Renders one clip per seed and variant (:mod:`looming.synthetic.handheld_real`: the 7-Scenes
camera carried by hand toward a scene or away from it, rolling shutter, motion blur,
auto-exposure, the clips' frame timing) and writes each as a labelled sequence folder
(``frames/NNNNNN.png`` and ``truth.json``, the format of ``../shared/data/real/README.md``)
under ``--out`` (outside the repository by default); then runs ``looming evaluate`` on them
(its table is printed as it is) and prints the median relative error per point and pooled,
per method and mode.  ``--real`` does the same for the real 7-Scenes clips
(``../shared/data/real/7scenes_redkitchen_{a,b,c}``, when present) and prints both side by
side; ``--keep`` reuses folders already written with the same parameters.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "real"
REAL_CLIPS = ("7scenes_redkitchen_a", "7scenes_redkitchen_b", "7scenes_redkitchen_c")
METHODS = "robust,ecc_affine,flow_divergence,horn,keypoint_scale"


def write(out: Path, seeds: list[int], variants: list[str], keep: bool) -> list[Path]:
    """Write the clips (each folder's truth.json records the parameters: ``--keep`` reuses a folder
    only when they are today's)."""
    from looming.synthetic.handheld_real import HandheldRealParams, HandheldRealScene, write_labelled_sequence

    params = HandheldRealParams()
    folders = []
    for seed in seeds:
        for variant in variants:
            path = out / f"{variant}_seed{seed}"
            tj = path / "truth.json"
            if keep and tj.is_file():
                doc = json.loads(tj.read_text())
                prov = doc.get("provenance", "")
                if doc.get("params") == json.loads(json.dumps(params.to_dict())) and f"(variant {variant}, seed {seed})" in prov:
                    print(f"kept {path}", flush=True)
                    folders.append(path)
                    continue
            t0 = time.perf_counter()
            scene = HandheldRealScene(params, variant, seed)
            write_labelled_sequence(path, scene=scene)
            s = scene.summary()
            pts = ", ".join(f"{q['surface']} {q['range_m'][0]:.2f}->{q['range_m'][1]:.2f} m" for q in s["points"])
            print(f"wrote {path} in {time.perf_counter() - t0:.1f} s: travel {s['travel_m']:.2f} m, turn {s['turn_deg']:.0f} deg, "
                  f"rms rate {'/'.join(f'{v:.1f}' for v in s['angular_velocity_rms_deg_s'])} deg/s; {pts}", flush=True)
            folders.append(path)
    return folders


def evaluate(folders: list[Path], methods: str, mode: str, window_px: int, out: Path) -> dict:
    """``looming evaluate FOLDERS...`` (its table printed as it is); its JSON result."""
    cmd = [sys.executable, "-m", "looming", "evaluate", *map(str, folders), "--methods", methods, "--mode", mode,
           "--window-px", str(window_px), "--out", str(out), "--no-progress"]
    print("$ looming " + " ".join(cmd[3:]), flush=True)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    print(f"({time.perf_counter() - t0:.0f} s)", flush=True)
    return json.loads((out / "evaluate.json").read_text())


def summary_table(results: dict[str, dict], methods: list[str]) -> str:
    """Per method and mode: the median relative error of each point (sequence:point) and pooled, per result."""
    lines = []
    for label, res in results.items():
        modes = [m for m in ("given", "tracked") if any(r["mode"] == m for r in res["rows"])]
        lines += [f"### {label}", "", "| method | mode | median relative error per point (sequence: point 0 / 1 / ...) | pooled |",
                  "| --- | --- | --- | ---: |"]
        for m in methods:
            for mode in modes:
                rows = [r for r in res["rows"] if r["method"] == m and r["mode"] == mode]
                seqs = list(dict.fromkeys(r["sequence"] for r in rows))
                per = "; ".join(_short(q) + " " + " / ".join(_pct(r["median_rel_err"], "") for r in rows if r["sequence"] == q) + " %"
                                for q in seqs)
                key = f"{m}/{mode}" if f"{m}/{mode}" in res["summary"] else m
                lines.append(f"| {m} | {mode} | {per} | {_pct(res['summary'].get(key, {}).get('median_rel_err'))} |")
        lines.append("")
    return "\n".join(lines)


def _short(name: str) -> str:
    return name.replace("7scenes_redkitchen_", "").replace("_seed", "")


def _pct(v: float | None, unit: str = " %") -> str:
    return "-" if v is None else f"{100 * v:.0f}{unit}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/looming_handheld_real"), help="where the sequence folders go")
    ap.add_argument("--seeds", default="0,1", help="comma-separated seeds (default 0,1)")
    ap.add_argument("--variants", default="approach,recede", help="comma-separated variants (default approach,recede)")
    ap.add_argument("--methods", default=METHODS)
    ap.add_argument("--mode", default="both", choices=("given", "tracked", "both"))
    ap.add_argument("--window-px", type=int, default=96)
    ap.add_argument("--real", action="store_true", help="also evaluate the real 7-Scenes clips, for comparison")
    ap.add_argument("--keep", action="store_true", help="reuse folders already written with today's parameters")
    args = ap.parse_args(argv)
    try:
        args.out.resolve().relative_to(ROOT)
        print(f"note: {args.out} is inside the repository", file=sys.stderr)
    except ValueError:
        pass
    seeds = [int(v) for v in args.seeds.split(",") if v.strip()]
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    folders = write(args.out, seeds, variants, args.keep)
    results = {"handheld_real (rendered)": evaluate(folders, args.methods, args.mode, args.window_px, args.out / "evaluate")}
    if args.real:
        real = [REAL / c for c in REAL_CLIPS if (REAL / c / "truth.json").is_file()]
        if real:
            results["7-Scenes (real)"] = evaluate(real, args.methods, args.mode, args.window_px, args.out / "evaluate_real")
        else:
            print(f"the real clips are absent ({REAL}); rendered only", file=sys.stderr)
    print()
    print(summary_table(results, args.methods.split(",")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
