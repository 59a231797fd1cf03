"""Per-frame cost of ``method="robust"`` beside the paper's method, one thread.

Usage::

    .venv/bin/python benchmarks/bench_speed.py [--window-px 200] [--frames 16] [--repeats 7]
        [--texture gravel] [--methods paper,robust]

Renders a short approach once, then feeds it ``--repeats`` times through
``LoomingEstimator.update`` (the public path: frame validation, grey
conversion, the method).  Each frame's cost is the minimum over the repeats
(the least disturbed by other processes on the machine); the table gives the
median and the mean over the frames of that (the robust method's perspective
slant runs every 4th frame, so its mean is higher than its median), and the
median over all frames and repeats.
The first frame of a sequence (nothing to match yet) is left out.  Target
for ``robust``: at most 1 ms per frame for a 200 x 200 window.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from looming import LoomingEstimator  # noqa: E402
from looming.synthetic.scenes import ApproachScene  # noqa: E402


def _parse(spec: str) -> tuple[str, dict]:
    """``name`` or ``name:key=value:key=value`` (values parsed as int, float or bool)."""
    name, *kvs = spec.split(":")
    opts = {}
    for kv in kvs:
        k, _, v = kv.partition("=")
        for conv in (int, float):
            try:
                opts[k] = conv(v)
                break
            except ValueError:
                continue
        else:
            opts[k] = {"true": True, "false": False}.get(v.lower(), v)
    return name, opts


def bench(frames, camera, window_px: int, method: str, repeats: int) -> tuple[float, float, float]:
    name, opts = _parse(method)
    est = LoomingEstimator(camera, window_px, method=name, **opts)
    times = np.empty((repeats, len(frames)))
    for r in range(repeats):
        est.reset()
        for i, f in enumerate(frames):
            t0 = time.perf_counter()
            est.update(f.image, f.t_s, slant_rate_rad_s=f.slant_rate_rad_s)
            times[r, i] = time.perf_counter() - t0
    times = times[:, 1:]
    best = times.min(axis=0)
    return float(np.median(best)) * 1e3, float(np.mean(best)) * 1e3, float(np.median(times)) * 1e3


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
            best, mean, med = bench(frames, scene.camera, w, m, args.repeats)
            print(f"| {w} | {m} | {best:.3f} | {mean:.3f} | {med:.3f} |", flush=True)
    print()
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
