"""Regenerate every figure the README and docs show, and the numbers they quote, from the current code.

Usage::

    make docs-figures                                   # everything (about two hours on 2 cores), then the tables
    .venv/bin/python benchmarks/docs_figures.py --only paper,robust --sim-episodes 20

Writes the PNGs into ``docs/img/`` and every quoted number into
``docs/figures.json`` (by section, with the command and options that made it
and the machine's load), then prints a markdown summary.  The sections:

``paper``
    the scaling laws on ``blobs`` (fitted exponent of the count against range,
    density ratio against 1/cos(slant); the protocol of
    ``tests/test_paper_method.py``), the exponent on ``gravel`` and ``D66`` at
    several thresholds, and the figures of the paper's experiments (figs. 7-14).
``paper_fair``
    the paper's method under the conditions its authors had (issue 14;
    ``benchmarks/paper_fair.py``): both cameras, every variant and the
    hindsight bounds on the paper's textures, the target per rule, and the
    figures ``paper_fair_*.png`` (figs. 7-14 with the paper's camera).
``robust``
    the full suite, both methods, every texture (as
    ``benchmarks/robust_suite.py``), its targets, ``relative_scale``, and the
    figure robust against paper.
``bench``
    ``looming bench`` (every method, six conditions) and its figure.
``video``
    the free-camera benchmark (``benchmarks/video_free_camera.py``), its
    figure, and the overlay still and plot of ``looming estimate`` on a
    rendered video.
``video_map``
    ``looming estimate`` with a looming map, warnings and ``--truth`` on the
    real clip ``../shared/data/real/kitti_leadcar`` (read from there, never
    copied; skipped when absent): the overlay's frame 30 and the plot.
``speed``
    ``benchmarks/estimate_speed.py`` (1280 x 720: decoding alone, one point,
    16 points, the method's cost).
``sim``
    the closed-loop figures and the benchmark table
    (``benchmarks/sim_benchmark.py``; ``--sim-episodes`` per row).
``real``
    ``looming evaluate`` on every sequence of ``../shared/data/real/`` (each with
    its own window from its truth.json; every method but ``paper``, both modes),
    a figure per sequence (``real_<sequence>.png``) and KITTI's point 1 with the
    true track (``real_kitti_point1_given.png``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
IMG = ROOT / "docs" / "img"
SECTIONS = ("paper", "paper_fair", "robust", "bench", "video", "video_map", "speed", "sim", "real")

#: The figures of the paper_fair section that the docs show (from benchmarks/paper_fair.py --figures).
PAPER_FAIR_FIGURES = (
    "looming_paper_D101_slant0", "looming_paper_D101_slant30", "looming_paper_D101_slant45",
    "looming_paper_D66_slant0", "looming_paper_D66_slant30", "looming_paper_D66_slant45",
    "looming_paper_D66_slant30_rot-1", "looming_paper_D34_slant0", "looming_sharp_D101_slant0",
    "density_paper_D101_transitions", "density_paper_D66_transitions", "density_paper_D34_transitions",
    "density_paper_D101_components", "density_paper_D34_components",
)
#: the real clip of the looming-map figure (CC BY-NC-SA 3.0: read from the shared folder, never copied here)
KITTI = ROOT.parent / "shared" / "data" / "real" / "kitti_leadcar"
#: its options: the lead car's rear as the primary point, a 2 x 4 map, warnings under 4 s
KITTI_OPTIONS = ["--fixation", "630,250", "--window-px", "110", "--grid", "2x4", "--warn-ttc", "4"]


def _machine() -> dict:
    return {"cpu_count": os.cpu_count(), "loadavg_1min": round(os.getloadavg()[0], 2)}


def paper_section() -> dict:
    from looming import LoomingEstimator
    from looming.evaluation import run_approach
    from looming.evaluation.figures import plot_density, plot_looming
    from looming.synthetic.scenes import ApproachScene
    from looming.synthetic.textures import brodatz_dir

    out: dict = {}
    # the scaling laws of tests/test_paper_method.py: blobs, 1000 -> 400 mm in 40 mm steps
    gammas = {}
    for slant in (0, 30, 45):
        scene = ApproachScene("blobs", slant_deg=slant, step_mm=40.0)
        est = LoomingEstimator(scene.camera, 200, method="paper")
        frames = list(scene.frames())
        gammas[slant] = (np.array([f.range_mm for f in frames]), np.array([est.update(f.image, f.t_s, slant_rate_rad_s=0.0).extras["gamma_per_px"] for f in frames]))
    out["blobs_scaling"] = [
        {
            "slant_deg": s,
            "exponent": float(np.polyfit(np.log(r), np.log(g), 1)[0]),
            "ratio_to_slant0": float(np.exp(np.mean(np.log(g / gammas[0][1])))),
            "one_over_cos": 1.0 / math.cos(math.radians(s)),
        }
        for s, (r, g) in gammas.items()
    ]
    # the R^2 law at several thresholds on real textures
    texs = ["gravel"] + (["D66"] if brodatz_dir() is not None else [])
    out["threshold_exponents"] = {}
    for tex in texs:
        scene = ApproachScene(tex).rendered()
        row = {}
        for thr in (0.05, 0.1, 0.15, 0.3):
            res = run_approach(scene, f"paper:threshold={thr}")
            r = np.array([f["range_mm"] for f in res.frames])
            d = np.array(res.densities)
            ok = np.isfinite(d) & (d > 0)
            row[str(thr)] = float(np.polyfit(np.log(r[ok]), np.log(d[ok]), 1)[0]) if ok.sum() >= 2 else None
        out["threshold_exponents"][tex] = row
    # figures 7-14
    figs = [("blobs", 0.0, 0.0), ("blobs", 45.0, 0.0)]
    if brodatz_dir() is not None:
        figs += [("D66", 0.0, 0.0), ("D101", 30.0, 0.0), ("D66", 30.0, -1.0)]
    out["figures"] = {}
    for tex, slant, rot in figs:
        res = run_approach(ApproachScene(tex, slant_deg=slant, rotation_deg_per_step=rot), "paper")
        name = f"paper_looming_{tex}_" + ("rotating" if rot else f"slant{slant:g}") + ".png"
        plot_looming(res, IMG / name)
        out["figures"][name] = res.summary
    for tex in ("blobs", "gravel"):
        plot_density(run_approach(ApproachScene(tex), "paper"), IMG / f"paper_density_{tex}.png")
    return out


def paper_fair_section() -> dict:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import paper_fair as pf

    from looming.evaluation.paper_fair import fair_textures

    if not fair_textures():
        return {"skipped": "the Brodatz plates are absent"}
    with tempfile.TemporaryDirectory() as tmp:
        pf.main(["--out", tmp, "--figures"])
        doc = json.loads((Path(tmp) / "fair.json").read_text())
        for name in PAPER_FAIR_FIGURES:
            src = Path(tmp) / "figures" / f"{name}.png"
            if src.exists():
                (IMG / f"paper_fair_{name}.png").write_bytes(src.read_bytes())
    return doc


def robust_section() -> dict:
    from looming.evaluation.figures import plot_robust_vs_paper
    from looming.evaluation.reports import suite_summary_row
    from looming.evaluation.scale import scale_rows, worst_scale_error
    from looming.evaluation.suite import robust_targets, run_suite
    from looming.synthetic.textures import brodatz_names, embedded_texture_names

    t0 = time.time()
    textures = embedded_texture_names() + brodatz_names()
    rows, _ = run_suite(textures, ["paper", "robust"])
    srows = scale_rows(textures)
    plot_robust_vs_paper(IMG / "robust_vs_paper.png")
    return {
        "textures": textures,
        "summary": [suite_summary_row(rows, m) for m in ("paper", "robust")],
        "targets": [{"target": n, "pass": ok, "detail": d} for n, ok, d in robust_targets(rows, srows)],
        "relative_scale_worst": worst_scale_error(srows),
        "rows": [r.to_dict() for r in rows],
        "elapsed_s": time.time() - t0,
    }


def bench_section() -> dict:
    from looming.evaluation import bench as b

    result = b.run_bench(b.BenchConfig())
    with tempfile.TemporaryDirectory() as tmp:
        b.write_outputs(result, tmp, plot=True)
        (IMG / "bench_error_vs_cost.png").write_bytes((Path(tmp) / "bench.png").read_bytes())
    return {"rows": [r.to_dict() for r in result.rows], "elapsed_s": result.elapsed_s, "machine": result.machine}


def video_section() -> dict:
    """The free-camera benchmark docs/video.md quotes (``benchmarks/video_free_camera.py`` with the
    three methods and the hard sequences), its figure, and ``looming estimate`` on a rendered video."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import video_free_camera as vfc

    out: dict = {}
    argv = ["--methods", "robust,paper,paper:use_image_slant_rate=False", "--hard", "--plot", str(IMG / "video_free_camera.png")]
    with tempfile.TemporaryDirectory() as tmp:
        vfc.main([*argv, "--json", str(Path(tmp) / "free.json")])
        out["free_camera_benchmark"] = json.loads((Path(tmp) / "free.json").read_text())
    out["free_camera_command"] = "python benchmarks/video_free_camera.py " + " ".join(f'"{a}"' if "," in a else a for a in argv[:3]) + " --plot docs/img/video_free_camera.png"
    out["free_camera"] = {m: {**d["median_rel_err"], "max_track_err_px": max(r["max_track_err_px"] for r in d["sequences"])}
                          for m, d in out["free_camera_benchmark"]["methods"].items()}
    # looming estimate on a rendered video: the overlay's frame 24 and the plot
    with tempfile.TemporaryDirectory() as tmp:
        mp4, ov, plot, js = (Path(tmp) / n for n in ("free_camera.mp4", "overlay.mp4", "plot.png", "out.json"))
        subprocess.run([sys.executable, str(ROOT / "benchmarks" / "video_free_camera.py"), "--write-video", str(mp4), "--textures", "brick"], check=True, capture_output=True)
        subprocess.run([sys.executable, "-m", "looming", "estimate", str(mp4), "--focal-px", "800", "--overlay", str(ov), "--plot", str(plot), "--json-out", str(js)],
                       check=True, capture_output=True)
        import cv2

        cap = cv2.VideoCapture(str(ov))
        cap.set(cv2.CAP_PROP_POS_FRAMES, 24)
        ok, frame = cap.read()
        cap.release()
        if ok:
            cv2.imwrite(str(IMG / "video_overlay.png"), frame)
        (IMG / "video_plot.png").write_bytes(plot.read_bytes())
        out["estimate_on_rendered_video"] = json.loads(js.read_text())["summary"]
    return out


def video_map_section() -> dict:
    """The looming map on the real clip, with its truth: overlay frame 30 and the plot."""
    if not (KITTI / "truth.json").is_file():
        return {"skipped": f"{KITTI} is absent"}
    import cv2

    truth = json.loads((KITTI / "truth.json").read_text())
    (fx, _), (cx, cy) = truth["focal_px"], truth["principal_point_px"]
    with tempfile.TemporaryDirectory() as tmp:
        ov, plot, js = (Path(tmp) / n for n in ("overlay.mp4", "plot.png", "out.json"))
        opts = ["--fps", f"{truth['fps']:g}", "--focal-px", f"{fx:g}", "--principal-point", f"{cx:g},{cy:g}", *KITTI_OPTIONS]
        cmd = [sys.executable, "-m", "looming", "estimate", str(KITTI / "frames"), *opts, "--truth", str(KITTI / "truth.json"),
               "--overlay", str(ov), "--plot", str(plot), "--json-out", str(js), "--no-progress"]
        run = subprocess.run(cmd, check=True, capture_output=True, text=True)
        cap = cv2.VideoCapture(str(ov))
        cap.set(cv2.CAP_PROP_POS_FRAMES, 30)
        ok, frame = cap.read()
        cap.release()
        if ok:
            cv2.imwrite(str(IMG / "video_map_kitti.png"), frame, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        (IMG / "video_map_kitti_plot.png").write_bytes(plot.read_bytes())
        summary = json.loads(js.read_text())["summary"]
    shown = ["looming", "estimate", "../shared/data/real/kitti_leadcar/frames", *opts, "--truth", "../shared/data/real/kitti_leadcar/truth.json",
             "--overlay", "overlay.mp4", "--plot", "plot.png", "--json-out", "out.json"]
    return {"command": " ".join(shown), "line": run.stdout.strip(), "summary": summary}


def speed_section() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        js = Path(tmp) / "speed.json"
        run = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "estimate_speed.py"), "--json", str(js)], check=True, capture_output=True, text=True)
        return {"table": run.stdout, **json.loads(js.read_text())}


def sim_section(episodes: int) -> dict:
    """The closed-loop table of the README and docs/simulation.md (``benchmarks/sim_benchmark.py``
    on two local processes: both worlds, static and moving, every perception mode) and its figures."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import sim_benchmark as sb

    argv = ["--episodes", str(episodes), "--workers", "2", "--figures", str(IMG)]
    with tempfile.TemporaryDirectory() as tmp:
        sb.main([*argv, "--out", tmp])
        rows = json.loads((Path(tmp) / "sim_benchmark.json").read_text())
    return {"command": "MUJOCO_GL=egl python benchmarks/sim_benchmark.py " + " ".join(argv[:4]), "episodes_per_row": episodes,
            "rows": rows, "table": sb.markdown(rows)}


def _shrink_png(src: Path, dst: Path) -> None:
    """``src`` written to ``dst`` with a 128-colour palette (the dense per-sequence figures: a third of the bytes)."""
    from PIL import Image

    with Image.open(src) as im:
        im.convert("RGB").quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(dst, optimize=True)


def real_section() -> dict:
    """``looming evaluate`` on every shared real sequence (each with its own window from its truth.json),
    every method but the paper's, both modes: a figure per sequence, and the KITTI point-1 plot the docs show."""
    from looming.evaluation.figures import plot_real_points, plot_real_sequences
    from looming.evaluation.real import evaluate, load_sequence

    real = ROOT.parent / "shared" / "data" / "real"
    dirs = sorted(p for p in real.iterdir() if (p / "truth.json").is_file()) if real.is_dir() else []
    if not dirs:
        return {"skipped": f"{real} holds no sequence (a folder with a truth.json)"}
    # the paper's method is left out: 600 % on KITTI and no estimate on the hand-held clips
    methods = ["robust", "ecc_affine", "flow_divergence", "horn", "keypoint_scale"]
    res = evaluate([load_sequence(p) for p in dirs], methods, None, ["given", "tracked"], keep_series=True)
    series = {(r["sequence"], r["method"], r["point"], r["mode"]): r.pop("series") for r in res["rows"]}
    with tempfile.TemporaryDirectory() as tmp:
        # one figure per sequence: every point, both modes, robust's +-2 sigma band, the truth-causal reference dashed
        for p in plot_real_sequences(series, tmp, res):
            name = p.name.removesuffix("_all_points.png")
            _shrink_png(p, IMG / f"real_{name}.png")
        # KITTI's point 1 with the true track and the reference (README.md and docs/robust.md show it)
        kitti = {k: v for k, v in series.items() if k[0] == "kitti_leadcar" and k[2] == 1 and k[3] in ("given", "reference")}
        for p in plot_real_points(kitti, tmp):
            (IMG / "real_kitti_point1_given.png").write_bytes(Path(p).read_bytes())
    return {"command": "looming evaluate ../shared/data/real/* --methods " + ",".join(methods) + " --mode both",
            "figures": [f"docs/img/real_{q['sequence']}.png" for q in res["sequences"]], **res}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=",".join(SECTIONS), help=f"comma-separated subset of {','.join(SECTIONS)}")
    ap.add_argument("--sim-episodes", type=int, default=100)
    ap.add_argument("--json", type=Path, default=ROOT / "docs" / "figures.json")
    args = ap.parse_args(argv)
    only = [s for s in args.only.split(",") if s]
    bad = [s for s in only if s not in SECTIONS]
    if bad:
        ap.error(f"unknown section {bad[0]!r}; choose from {', '.join(SECTIONS)}")
    IMG.mkdir(parents=True, exist_ok=True)
    doc = json.loads(args.json.read_text()) if args.json.exists() else {}
    for sec in only:
        t0 = time.time()
        print(f"== {sec}", file=sys.stderr, flush=True)
        fn = {"paper": paper_section, "paper_fair": paper_fair_section, "robust": robust_section, "bench": bench_section, "video": video_section,
              "video_map": video_map_section, "speed": speed_section, "sim": lambda: sim_section(args.sim_episodes), "real": real_section}[sec]
        doc[sec] = {**fn(), "made_by": f"benchmarks/docs_figures.py --only {sec}" + (f" --sim-episodes {args.sim_episodes}" if sec == "sim" else ""),
                    "seconds": round(time.time() - t0, 1), "machine": _machine(), "date": time.strftime("%Y-%m-%d")}
        from looming.core.io import atomic_write_json

        atomic_write_json(args.json, doc)
        print(json.dumps({k: v for k, v in doc[sec].items() if k != "rows"}, indent=1)[:3000], flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
