"""Per-frame cost of the looming methods through the public path, one thread.

Usage::

    .venv/bin/python benchmarks/bench_speed.py [--window-px 200 100 64] [--frames 16] [--repeats 7]
        [--texture gravel] [--methods paper,robust,robust:perspective_slant_every=0]

Renders a short approach once, then feeds it ``--repeats`` times through
``LoomingEstimator.update`` (:func:`looming.evaluation.speed.time_method`).
Each frame's cost is the minimum over the repeats (the least disturbed by
other processes on the machine); the table gives the median and the mean over
the frames of that (the robust method's perspective slant runs every 4th
frame, so its mean is higher than its median), and the median over all
frames and repeats.  The first frame of a sequence (nothing to match yet) is
left out.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402

import cv2  # noqa: E402

from looming.evaluation.speed import time_method  # noqa: E402
from looming.synthetic.scenes import ApproachScene  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window-px", type=int, nargs="+", default=[200])
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--texture", default="gravel")
    ap.add_argument("--methods", default="paper,robust,robust:perspective_slant_every=0",
                    help="comma-separated; name:key=value adds a method option")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    methods = [m for m in args.methods.split(",") if m]
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} ({os.cpu_count()} cores)")
    print()
    print("| window (px) | method | ms per frame, median of per-frame best | mean of per-frame best | median of all |")
    print("| ---: | --- | ---: | ---: | ---: |")
    for w in args.window_px:
        scene = ApproachScene(args.texture, slant_deg=30.0, window_px=w, end_mm=1000.0 - 20.0 * (args.frames - 1))
        frames = list(scene.frames())
        for m in methods:
            t = time_method(frames, scene.camera, w, m, args.repeats)
            print(f"| {w} | {m} | {t['median_ms']:.3f} | {t['mean_ms']:.3f} | {t['median_all_ms']:.3f} |", flush=True)
    print()
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
