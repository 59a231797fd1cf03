"""Closed-loop benchmark: 100 seeded episodes per perception mode, static and moving cylinders.

Usage::

    MUJOCO_GL=egl .venv/bin/python benchmarks/sim_benchmark.py [--episodes 100] [--seed 0]
        [--modes none,oracle,measured] [--method NAME] [--moving-too] [--out results/sim_benchmark.json]
        [--figures docs/img]

Episode ``i`` uses seed ``seed + i`` and ``3 + i mod 5`` cylinders (3 to 7, each
count equally often).  Targets (static cylinders): ``none`` collides in at least
60 % (the course is a real test), ``oracle`` succeeds in at least 98 %,
``measured`` in at least 95 %; at least 30 simulation steps per second with
measured perception at 320 x 240.  With moving cylinders the figures are
reported only.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from looming.sim import PerceptionConfig, SimConfig  # noqa: E402
from looming.sim.runs import batch_summary, run_episodes  # noqa: E402

TARGETS = {"none": ("collision_rate", 0.60), "oracle": ("success_rate", 0.98), "measured": ("success_rate", 0.95)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--modes", default="none,oracle,measured")
    ap.add_argument("--method", default=None, help="looming method for measured perception (default: robust if available, else paper)")
    ap.add_argument("--moving-too", action="store_true", help="also run every mode with moving cylinders")
    ap.add_argument("--out", default="results/sim_benchmark.json")
    ap.add_argument("--figures", default=None, help="also write sim_topview.png and sim_camera.png into this folder (e.g. docs/img)")
    a = ap.parse_args(argv)
    if a.figures:
        from looming.sim.runs import make_figures

        print(json.dumps(make_figures(a.figures, seed=2, n_obstacles=5, method=a.method)), flush=True)
    rows = []
    for moving in ([False, True] if a.moving_too else [False]):
        for mode in a.modes.split(","):
            base = SimConfig(perception=PerceptionConfig(mode=mode, method=a.method))
            base = dataclasses.replace(base, world=dataclasses.replace(base.world, moving=moving))
            t0 = time.perf_counter()
            results, _ = run_episodes(base, a.episodes, a.seed, (3, 7))
            summary = batch_summary(results)
            summary.update(mode=mode, moving=moving, wall_s=time.perf_counter() - t0)
            if not moving and mode in TARGETS:
                key, target = TARGETS[mode]
                summary["target"] = f"{key} >= {target}"
                summary["meets_target"] = bool(summary[key] >= target)
            rows.append(summary)
            print(json.dumps(summary), flush=True)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=2))
    print(f"{'mode':9s} {'moving':6s} {'method':8s} {'success':>8s} {'collide':>8s} {'timeout':>8s} {'min clr m':>9s} {'path':>6s} {'steps/s':>8s}")
    for r in rows:
        print(
            f"{r['mode']:9s} {str(r['moving']):6s} {r['method']:8s} {r['success_rate']:8.2f} {r['collision_rate']:8.2f} "
            f"{r['timeouts']:8d} {r['min_clearance_m']:9.3f} {r['mean_path_ratio'] or float('nan'):6.3f} {r['steps_per_s']:8.1f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
