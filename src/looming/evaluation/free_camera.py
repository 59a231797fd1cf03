"""The video path on a rendered free camera: software fixation with and without virtual rotation.

A camera without a fixating head approaches a textured plane from 1000 to
400 mm in 20 mm steps (1 s per frame; Camera(512, 512, 800), 200 px window)
while the surface point it started on drifts up to ~150 px from the image
centre and the camera yaws up to 10 degrees (:data:`MOTIONS`).  For each
sequence three runs (:func:`run_free_camera`):

* ``virtual``: :class:`looming.video.VideoLoomingEstimator` tracks the point
  and warps each frame by ``K R K^-1`` so that it sits on the optical axis;
* ``plain``: the same tracker, the window cut at the tracked point in the
  original frame (no virtual rotation);
* ``centred``: the perfect gimbal, a camera turned each frame so the point is
  exactly at the principal point (rendered so; no tracking, no warp).

Ground truth: the instantaneous looming ``-(dR/dt)/R`` (eq. 1) of the range
along the ray through the point's true projection
(:class:`looming.synthetic.scenes.FreeCameraScene`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..core.estimator import LoomingEstimator
from ..core.geometry import Camera
from ..synthetic.render import CameraEffects
from ..synthetic.scenes import FreeCameraScene
from ..video.estimator import VideoLoomingEstimator
from .metrics import median_or_none, relative_error

__all__ = ["MOTIONS", "HARD_MOTION", "ROI_PX", "free_camera_frames", "run_free_camera", "focal_sensitivity"]

#: (label, scene keywords): drift up to ~150 px, yaw up to 10 degrees
MOTIONS: list[tuple[str, dict[str, Any]]] = [
    ("yaw10", dict(yaw_deg=10.0)),
    ("heading7", dict(heading_deg=7.0)),
    ("heading3.5 left+yaw5 slant30", dict(heading_deg=3.5, drift_dir_deg=180.0, yaw_deg=5.0, slant_deg=30.0, tilt_deg=90.0)),
    ("heading6 down, yaw-5 slant45", dict(heading_deg=6.0, drift_dir_deg=90.0, yaw_deg=-5.0, slant_deg=45.0, tilt_deg=0.0)),
]
#: beyond the target: the same yaw with a 30 degree roll, exposure flicker of +-20 %, blur and noise
HARD_MOTION = ("yaw10 roll30 flicker noise", dict(yaw_deg=10.0, roll_deg=30.0, gain_flicker=0.2,
                                                  effects=CameraEffects(blur_sigma_px=0.7, noise_sigma=2.0 / 255.0)))
#: render only this square around the point (the tracker and the window stay inside)
ROI_PX = 440


def free_camera_frames(texture: str, motion: dict[str, Any], fixate: bool = False) -> list:
    """The rendered frames of one motion (``fixate``: the perfect gimbal's)."""
    return list(FreeCameraScene(texture=texture, roi_px=ROI_PX, fixate=fixate, **motion).frames())


def run_free_camera(frames: list, centred: list, camera: Camera, method: str, window_px: int = 200) -> dict[str, Any]:
    """The three runs over one sequence: errors per run, the series, validity, drift and tracking error."""
    x0 = frames[0].point_xy
    runs = {
        "virtual": VideoLoomingEstimator(camera, window_px, method, fixation=x0, virtual_fixation=True),
        "plain": VideoLoomingEstimator(camera, window_px, method, fixation=x0, virtual_fixation=False),
    }
    errs: dict[str, list[float]] = {k: [] for k in ("virtual", "plain", "centred")}
    n_valid = {k: 0 for k in errs}
    series: dict[str, list[float]] = {k: [] for k in errs}  # estimates per frame (NaN when invalid)
    track_err = []
    for f in frames:
        for name, est in runs.items():
            e = est.update(f.image, f.t_s)
            series[name].append(e.looming_per_s if e.valid else math.nan)
            if name == "virtual":
                xy = est.fixation_xy
                track_err.append(math.hypot(xy[0] - f.point_xy[0], xy[1] - f.point_xy[1]) if xy else math.nan)
            if e.valid:
                n_valid[name] += 1
                errs[name].append(relative_error(e.looming_per_s, f.looming_true_per_s))
    c = LoomingEstimator(camera, window_px, method)
    for f in centred:
        e = c.update(f.image, f.t_s)
        series["centred"].append(e.looming_per_s if e.valid else math.nan)
        if e.valid:
            n_valid["centred"] += 1
            errs["centred"].append(relative_error(e.looming_per_s, f.looming_true_per_s))
    drift = max(math.hypot(f.point_xy[0] - camera.cx, f.point_xy[1] - camera.cy) for f in frames)
    return {
        "errors": errs,
        "median_rel_err": {k: median_or_none(v) for k, v in errs.items()},
        "series": {"t_s": [f.t_s for f in frames], "truth": [f.looming_true_per_s for f in frames], **series},
        "valid_fraction": {k: v / (len(frames) - 1) for k, v in n_valid.items()},
        "max_drift_px": drift,
        "max_track_err_px": float(np.nanmax(track_err)),
        "lost_frames": int(np.sum(np.isnan(track_err))),
    }


def focal_sensitivity(scales: list[float], texture: str, method: str, window_px: int = 200) -> list[dict[str, Any]]:
    """Median relative error with virtual fixation when the estimator's focal length is wrong by a factor."""
    frames = free_camera_frames(texture, dict(MOTIONS)["yaw10"])
    cam = FreeCameraScene().camera
    out = []
    for s in scales:
        est = VideoLoomingEstimator(Camera(cam.width, cam.height, cam.focal_px * s), window_px, method, fixation=frames[0].point_xy)
        errs = []
        for f in frames:
            e = est.update(f.image, f.t_s)
            if e.valid:
                errs.append(relative_error(e.looming_per_s, f.looming_true_per_s))
        out.append({"focal_scale": s, "median_rel_err": median_or_none(errs), "valid_frames": len(errs)})
    return out
