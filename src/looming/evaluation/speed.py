"""Cost per frame of a method through the public path, the least disturbed of several repeats."""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np

from ..core.estimator import LoomingEstimator
from ..core.geometry import Camera

__all__ = ["time_method"]


def time_method(frames: Sequence[Any], camera: Camera, window_px: int, method: str, repeats: int = 7) -> dict[str, float]:
    """Feed ``frames`` (with ``image``, ``t_s``, ``slant_rate_rad_s``) ``repeats`` times through
    :meth:`LoomingEstimator.update` (frame validation, grey conversion, the method).

    Each frame's cost is the minimum over the repeats (the least disturbed by
    other processes); returns ``median_ms`` and ``mean_ms`` over the frames of
    that, and ``median_all_ms`` over every frame and repeat.  The first frame
    (nothing to match yet) is left out.
    """
    est = LoomingEstimator(camera, window_px, method=method)
    times = np.empty((repeats, len(frames)))
    for r in range(repeats):
        est.reset()
        for i, f in enumerate(frames):
            t0 = time.perf_counter()
            est.update(f.image, f.t_s, slant_rate_rad_s=getattr(f, "slant_rate_rad_s", None))
            times[r, i] = time.perf_counter() - t0
    times = times[:, 1:]
    best = times.min(axis=0)
    return {"median_ms": float(np.median(best)) * 1e3, "mean_ms": float(np.mean(best)) * 1e3, "median_all_ms": float(np.median(times)) * 1e3}
