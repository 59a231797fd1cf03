"""Speed: the cost per frame of a method through the public path (the least disturbed of several
repeats), and the frame rate of ``looming estimate``'s loop on a video against decoding alone."""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np

from ..core.estimator import LoomingEstimator
from ..core.geometry import Camera

__all__ = ["time_method", "render_clip", "time_decode", "time_pipeline"]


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


def render_clip(path: str, camera: Camera, n_frames: int, fps: float = 30.0, texture: str = "gravel") -> str:
    """Write an MP4 (``mp4v``) of a rendered free camera: approaching a textured wall from 1000 mm at
    ``600 / n_frames`` mm a frame while yawing 6 degrees and heading 3 degrees off the point (a drifting,
    expanding view: every point of it is tracked and measured as in a real video)."""
    import cv2

    from ..core.io import writable_path
    from ..synthetic.render import to_uint8
    from ..synthetic.scenes import FreeCameraScene

    step = 600.0 / max(n_frames - 1, 1)
    scene = FreeCameraScene(texture=texture, camera=camera, yaw_deg=6.0, heading_deg=3.0, start_mm=1000.0, step_mm=step,
                            end_mm=1000.0 - step * (n_frames - 1), supersample=1)
    p = writable_path(path, "video")
    vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (camera.width, camera.height))
    try:
        for f in scene.frames():
            g = to_uint8(f.image)
            vw.write(cv2.merge([g, g, g]))
    finally:
        vw.release()
    return str(p)


def time_decode(path: str, repeats: int = 3) -> dict[str, float]:
    """Frames per second of reading the video alone (:func:`looming.video.open_source`, colour to RGB
    included): the floor under any pipeline.  Best and median over the repeats."""
    from ..video.sources import open_source

    fps, cpu_fps = [], []
    for _ in range(repeats):
        src = open_source(path)
        t0, c0 = time.perf_counter(), time.process_time()
        n = sum(1 for _ in src)
        fps.append(n / (time.perf_counter() - t0))
        cpu_fps.append(n / max(time.process_time() - c0, 1e-9))
        src.close()
    return {"frames": n, "best_fps": float(max(fps)), "median_fps": float(np.median(fps)), "cpu_fps": float(max(cpu_fps))}


def time_pipeline(path: str, camera: Camera, repeats: int = 3, **estimator_options: Any) -> dict[str, Any]:
    """Frames per second of :func:`looming.video.process_stream` over the video with a
    :class:`looming.video.VideoLoomingEstimator` (decoding, tracking, virtual fixation, the method,
    records; no output files), and the cost of the method itself in it.

    The method's share is the mean time of one of the points' :class:`~looming.core.estimator.LoomingEstimator`
    calls (the method on one crop, through the public path; the probe's candidates included).  Best and median over the repeats;
    the estimator is built before the clock starts (its start-up is reported on its own).  ``cpu_fps`` counts the
    process's CPU time instead of the wall clock (all its threads): what other processes on a busy machine take
    away from the wall clock it does not count, so it estimates the rate on a quiet machine (from below: the
    threads' time adds up).
    """
    from ..core import estimator as core_estimator
    from ..video.estimator import VideoLoomingEstimator
    from ..video.pipeline import process_stream
    from ..video.sources import open_source

    method_s, method_calls = [0.0], [0]
    real_update = core_estimator.LoomingEstimator.update

    def timed_update(self, *a, **kw):  # noqa: ANN001 - a measuring shim around the public method, removed after
        t = time.perf_counter()
        try:
            return real_update(self, *a, **kw)
        finally:
            method_s[0] += time.perf_counter() - t
            method_calls[0] += 1

    fps, cpu_fps, method_ms, start_s, valid = [], [], [], [], []
    core_estimator.LoomingEstimator.update = timed_update
    try:
        for _ in range(repeats):
            t0 = time.perf_counter()
            est = VideoLoomingEstimator(camera, **estimator_options)
            start_s.append(time.perf_counter() - t0)
            src = open_source(path)
            method_s[0], method_calls[0] = 0.0, 0
            t0, c0 = time.perf_counter(), time.process_time()
            recs = process_stream(src, est)
            dt, cpu = time.perf_counter() - t0, time.process_time() - c0
            src.close()
            fps.append(len(recs) / dt)
            cpu_fps.append(len(recs) / max(cpu, 1e-9))
            method_ms.append(1e3 * method_s[0] / max(method_calls[0], 1))
            valid.append(float(np.mean([r["valid"] for r in recs])))
    finally:
        core_estimator.LoomingEstimator.update = real_update
    return {
        "frames": len(recs), "best_fps": float(max(fps)), "median_fps": float(np.median(fps)), "cpu_fps": float(max(cpu_fps)),
        "ms_per_frame": 1e3 / float(max(fps)), "method_ms_per_point_frame": float(min(method_ms)),
        "startup_s": float(min(start_s)), "valid_fraction": float(np.median(valid)),
        "window_px": est.window_px, "map_window_px": est.map_window_px, "points": len(recs[-1].get("points") or []),
    }
