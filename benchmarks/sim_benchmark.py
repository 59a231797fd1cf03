"""Closed-loop benchmark: 100 seeded episodes per row over worlds x motion x perception modes.

Usage::

    MUJOCO_GL=egl .venv/bin/python benchmarks/sim_benchmark.py [--episodes 100] [--seed 0]
        [--worlds cylinders,mixed] [--motion static,moving] [--modes none,oracle,measured]
        [--method NAME] [--workers 2 | --ray [ADDRESS]] [--out results/sim_benchmark.json]
        [--figures docs/img] [--speedup 10]

Every row runs the same seeds (``seed`` to ``seed + episodes - 1``), episode
``i`` with ``3 + i mod 5`` obstacles (3 to 7, each count equally often).
``cylinders`` is the paper's course; ``mixed`` holds cylinders, boxes and
thin poles of several heights painted with the photos and Brodatz plates.
``range_factor`` is 1 in every row (the rows say so).  Each row gives 95 %
Wilson intervals for its success and collision rates.

Targets: static cylinders ``none`` collides in at least 60 %, ``oracle``
succeeds in at least 98 % (static and moving, both worlds), ``measured`` in at
least 95 % (static: 99 % on the paper's cylinders); at least 30 simulation
steps per second per worker with measured perception.

``--speedup N`` instead runs N measured episodes serially and on 2 local
processes, checks that the two JSON summaries agree (timing aside) and
prints the speed-up and the steps per second per worker.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from looming.core.parallel import ParallelConfig  # noqa: E402
from looming.sim import PerceptionConfig, SimConfig  # noqa: E402
from looming.sim.episode import episode_record  # noqa: E402
from looming.sim.runs import batch_summary, run_episodes  # noqa: E402
from looming.sim.world import world_preset  # noqa: E402


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion ``k / n``."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def target(world: str, moving: bool, mode: str) -> tuple[str, float] | None:
    if mode == "none":
        return ("collision_rate", 0.60) if (world == "cylinders" and not moving) else None
    if mode == "oracle":
        return ("success_rate", 0.98)
    if world == "cylinders" and not moving:
        return ("success_rate", 0.99)
    return ("success_rate", 0.95)


def run_row(world: str, moving: bool, mode: str, a: argparse.Namespace, par: ParallelConfig) -> dict:
    base = SimConfig(perception=PerceptionConfig(mode=mode, method=a.method))
    base = dataclasses.replace(base, world=dataclasses.replace(world_preset(world), moving=moving))
    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    results, _ = run_episodes(base, a.episodes, a.seed, (3, 7), parallel=par)
    s = batch_summary(results)
    n = s["episodes"]
    s.update(world=world, mode=mode, moving=moving, range_factor=base.controller.range_factor)
    s["success_ci95"] = wilson(s["successes"], n)
    s["collision_ci95"] = wilson(s["collisions"], n)
    s["timing"].update(wall_s=time.perf_counter() - t0, backend=par.label, loadavg_1min_start=load0, loadavg_1min_end=os.getloadavg()[0])
    t = target(world, moving, mode)
    if t is not None:
        key, val = t
        s["target"] = f"{key} >= {val}"
        s["meets_target"] = bool(s[key] >= val)
    s["failures"] = [(r.seed, r.outcome) for r in results if not r.reached_goal]
    return s


def speedup(a: argparse.Namespace) -> int:
    base = SimConfig(perception=PerceptionConfig(mode="measured", method=a.method))
    out = {}
    for label, par in (("serial", ParallelConfig()), ("2 processes", ParallelConfig(workers=2))):
        t0 = time.perf_counter()
        load0 = os.getloadavg()[0]
        res, summ = run_episodes(base, a.speedup, a.seed, (3, 7), parallel=par)
        wall = time.perf_counter() - t0
        timing = summ.pop("timing")
        out[label] = (wall, timing["steps_per_s"], json.dumps([summ, [episode_record(r) for r in res]]), load0, os.getloadavg()[0])
        print(f"{label}: {wall:.1f} s wall, {timing['steps_per_s']:.1f} steps/s per worker, load {load0:.2f} -> {os.getloadavg()[0]:.2f}", flush=True)
    same = out["serial"][2] == out["2 processes"][2]
    print(f"same JSON (timing aside): {same}; speed-up {out['serial'][0] / out['2 processes'][0]:.2f}x")
    return 0 if same else 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--worlds", default="cylinders,mixed")
    ap.add_argument("--motion", default="static,moving")
    ap.add_argument("--modes", default="none,oracle,measured")
    ap.add_argument("--method", default=None, help="looming method for measured perception (default: robust if available, else paper)")
    ap.add_argument("--moving-too", action="store_true", help="(kept for old command lines: --motion static,moving is the default)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS")
    ap.add_argument("--out", default="results/sim_benchmark.json")
    ap.add_argument("--figures", default=None, help="also write sim_topview.png, sim_camera.png and sim_moving.png into this folder (e.g. docs/img)")
    ap.add_argument("--speedup", type=int, default=0, help="run this many measured episodes serially and on 2 processes instead")
    a = ap.parse_args(argv)
    if a.speedup:
        return speedup(a)
    par = ParallelConfig(workers=a.workers, ray=a.ray is not None, ray_address=None if a.ray in (None, "local") else a.ray)
    out = Path(a.out)
    if out.is_dir():  # a folder: the file in it (checked now, not after an hour of episodes)
        out = out / "sim_benchmark.json"
    from looming.core.io import writable_path

    writable_path(out, "benchmark JSON")
    if a.figures:
        from looming.sim.runs import make_figures, make_moving_figure

        print(json.dumps(make_figures(a.figures, seed=2, n_obstacles=5, method=a.method)), flush=True)
        print(json.dumps(make_moving_figure(a.figures, seed=4, n_obstacles=5, method=a.method)), flush=True)
    rows = []
    for world in a.worlds.split(","):
        for motion in a.motion.split(","):
            for mode in a.modes.split(","):
                if world != "cylinders" and mode == "none":
                    continue
                row = run_row(world, motion == "moving", mode, a, par)
                rows.append(row)
                print(json.dumps(row), flush=True)
    out.write_text(json.dumps(rows, indent=2))
    print(markdown(rows))
    return 0


def markdown(rows: list[dict]) -> str:
    head = "| world | obstacles | perception | method | success (95 % CI) | collisions (95 % CI) | timeouts | min clearance (m) | mean path ratio | mean fixations | steps/s per worker | target |"
    lines = [head, "|" + "---|" * 12]
    for r in rows:
        lo, hi = r["success_ci95"]
        clo, chi = r["collision_ci95"]
        tgt = f"{r['target']} {'✔' if r['meets_target'] else '✘'}" if "target" in r else ""
        lines.append(
            f"| {r['world']} | {'moving' if r['moving'] else 'static'} | {r['mode']} | {r['method']} | {r['successes']}/{r['episodes']} ({lo:.2f}-{hi:.2f}) | "
            f"{r['collisions']} ({clo:.2f}-{chi:.2f}) | {r['timeouts']} | {r['min_clearance_m']:.3f} | {r['mean_path_ratio'] or float('nan'):.3f} | "
            f"{r['mean_fixations']:.1f} | {r['timing']['steps_per_s']:.0f} | {tgt} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
