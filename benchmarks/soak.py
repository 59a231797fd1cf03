"""Soak: 100,000 frames through one estimator, memory and time per frame sampled as it goes.

Usage::

    .venv/bin/python benchmarks/soak.py [--frames 100000] [--method robust] [--window-px 200] [--every 10000]

The frames are a rendered approach (1000 -> 400 mm), fed again and again with
the time running on, so the estimator sees a long run of approaches (and the
jump back at each restart).  Prints the resident memory (``VmRSS``) and the
mean time per frame at every sample, and whether the memory stays within 5 %
of its first sample after warm-up; exits 1 if it does not.
"""

from __future__ import annotations

import argparse
import sys
import time

from looming import LoomingEstimator
from looming.synthetic.render import to_uint8
from looming.synthetic.scenes import ApproachScene


def rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--method", default="robust")
    ap.add_argument("--window-px", type=int, default=200)
    ap.add_argument("--every", type=int, default=10_000)
    args = ap.parse_args(argv)
    scene = ApproachScene("gravel", slant_deg=30.0, window_px=args.window_px)
    frames = [to_uint8(f.image) for f in scene.frames()]
    est = LoomingEstimator(scene.camera, args.window_px, method=args.method)
    samples = []
    valid = 0
    t0 = time.perf_counter()
    t_last = t0
    for i in range(args.frames):
        e = est.update(frames[i % len(frames)], float(i), slant_rate_rad_s=0.0)
        valid += e.valid
        if (i + 1) % args.every == 0:
            now = time.perf_counter()
            samples.append((i + 1, rss_mb(), (now - t_last) / args.every * 1e3))
            t_last = now
            print(f"  {i + 1:7d} frames: RSS {samples[-1][1]:.1f} MB, {samples[-1][2]:.3f} ms per frame", flush=True)
    ref = samples[1][1] if len(samples) > 1 else samples[0][1]  # after warm-up
    drift = max(abs(s[1] / ref - 1) for s in samples[1:]) if len(samples) > 1 else 0.0
    print(f"{args.frames} frames of {args.method} ({time.perf_counter() - t0:.0f} s), {valid} valid; memory within "
          f"{100 * drift:.1f} % of {ref:.1f} MB after warm-up (target 5 %)")
    return 0 if drift <= 0.05 else 1


if __name__ == "__main__":
    sys.exit(main())
