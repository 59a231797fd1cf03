"""Streaming looming estimation: frames in, :class:`LoomingEstimate` out, for any method.

:class:`LoomingEstimator` is the one front end: it checks every argument,
converts the frame to grey (never keeping the caller's buffer), hands it to a
method of :mod:`looming.core.methods`, and finishes the estimate the same way
for every method: ``log_scale_step`` from the looming (one formula,
:func:`looming.core.kinematics.log_scale_from_looming`), and a *valid*
estimate that is not finite or not physically sane becomes invalid with the
reason.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import replace
from typing import Any

import numpy as np

from .geometry import Camera
from .image import gray_frame
from .kinematics import log_scale_from_looming
from .methods import DEFAULT_METHOD, make_method, parse_method_spec
from .results import LoomingError, LoomingEstimate
from .validate import check_int, check_optional_angular_velocity, check_optional_rate, check_time, check_xy

__all__ = ["LoomingEstimator", "finish_estimate", "MIN_FRAME_INTERVAL_S", "MAX_ABS_LOOMING_PER_S"]

#: Frames closer in time than this are too close to difference (a clock glitch, not a camera).
MIN_FRAME_INTERVAL_S = 1e-6
#: A looming beyond this (a time to contact under a millisecond) is no measurement.
MAX_ABS_LOOMING_PER_S = 1e3


def finish_estimate(est: LoomingEstimate, dt_s: float | None) -> LoomingEstimate:
    """The estimate with ``log_scale_step`` filled in, or made invalid when not finite or insane.

    ``dt_s`` is the interval from the previous frame (None at the first frame).
    """
    if not est.valid:
        return replace(est, looming_per_s=math.nan, log_scale_step=math.nan, confidence=0.0)
    L = est.looming_per_s
    if not isinstance(L, (float, int, np.floating)) or not math.isfinite(L):
        return replace(est, valid=False, reason=f"the method gave a non-finite looming ({L!r})", looming_per_s=math.nan,
                       log_scale_step=math.nan, confidence=0.0)
    if abs(L) > MAX_ABS_LOOMING_PER_S:
        return replace(est, valid=False, reason=f"looming {L:.3g}/s is beyond any camera's (|L| > {MAX_ABS_LOOMING_PER_S:g}/s)",
                       looming_per_s=math.nan, log_scale_step=math.nan, confidence=0.0)
    step = log_scale_from_looming(float(L), dt_s) if dt_s is not None else math.nan
    conf = float(np.clip(est.confidence, 0.0, 1.0)) if math.isfinite(est.confidence) else 0.0
    return replace(est, looming_per_s=float(L), log_scale_step=step, confidence=conf)


class LoomingEstimator:
    """Frames in, :class:`LoomingEstimate` out.

    Parameters
    ----------
    camera : Camera
        Intrinsics; every frame must be ``camera.height x camera.width``.
    window_px : int
        Side of the square measuring window around the fixation point (>= 16,
        and it must fit in the image).
    method : str
        ``"robust"`` (the default, :data:`looming.core.methods.DEFAULT_METHOD`),
        ``"paper"`` or any name of :func:`looming.available_methods`, optionally
        with options as ``"name:key=value"``.
    **options
        Passed to the method (e.g. ``threshold=0.2`` for ``"paper"``); unknown
        names and wrong types raise :class:`LoomingError` listing the known ones.

    Examples
    --------
    >>> import numpy as np
    >>> from looming import Camera, LoomingEstimator
    >>> est = LoomingEstimator(Camera(width=256, height=256, focal_px=400.0), window_px=96)
    >>> e = est.update(np.zeros((256, 256), np.uint8), t_s=0.0)
    >>> e.valid, e.reason[:20]
    (False, 'window is black (mea')
    """

    def __init__(self, camera: Camera, window_px: int = 200, method: str = DEFAULT_METHOD, **options: Any) -> None:
        if not isinstance(camera, Camera):
            raise LoomingError(f"camera must be a looming.Camera, got {type(camera).__name__}")
        window_px = check_int("window_px", window_px, 16)
        if window_px > min(camera.width, camera.height):
            raise LoomingError(
                f"window_px={window_px} does not fit in a {camera.width} x {camera.height} image "
                f"(the largest that fits is {min(camera.width, camera.height)})"
            )
        name, spec_options = parse_method_spec(method)
        self.camera = camera
        self.window_px = window_px
        self.method_name = name
        self.method = make_method(name, camera, window_px, **{**spec_options, **options})
        self._last_t: float | None = None
        # whether the method reads a gyro (its update takes angular_velocity_rad_s)
        self.uses_gyro = "angular_velocity_rad_s" in inspect.signature(self.method.update).parameters

    def reset(self) -> None:
        """Forget every frame (the next one starts a new run)."""
        self.method.reset()
        self._last_t = None

    def update(
        self,
        frame: np.ndarray,
        t_s: float,
        fixation_xy: tuple[float, float] | None = None,
        slant_rate_rad_s: float | None = None,
        angular_velocity_rad_s: tuple[float, float, float] | None = None,
    ) -> LoomingEstimate:
        """Process one frame taken at ``t_s`` seconds (strictly increasing).

        Parameters
        ----------
        frame : ndarray
            2-D grey (uint8, uint16 or float) or (H, W, 3/4) RGB(A), the camera's size.
        t_s : float
            Time of the frame; later than the previous frame's.
        fixation_xy : (float, float), optional
            The fixated pixel; the principal point when None.
        slant_rate_rad_s : float, optional
            An external slant rate (gyro/encoder, rad/s) for eq. (13) instead of
            the image's.
        angular_velocity_rad_s : (float, float, float), optional
            The camera's angular velocity at this frame, in its own frame (x
            right, y down, z along the optical axis), rad/s: what a gyro fixed to
            the camera reads.  Methods that read it (:attr:`uses_gyro`) use it;
            the others ignore it.
        """
        t_s = check_time(t_s, self._last_t)
        rate = check_optional_rate("slant_rate_rad_s", slant_rate_rad_s)
        gyro = check_optional_angular_velocity("angular_velocity_rad_s", angular_velocity_rad_s)
        if rate is not None and abs(rate) > 1e3:
            raise LoomingError(f"slant_rate_rad_s must be a physical rate (|rate| <= 1000 rad/s), got {rate!r}")
        fix = self.camera.principal_point if fixation_xy is None else check_xy("fixation_xy", fixation_xy)
        if not self.camera.contains(fix):
            raise LoomingError(f"fixation point {fix} lies outside the {self.camera.width} x {self.camera.height} image")
        gray = gray_frame(frame, self.camera.shape)
        last, self._last_t = self._last_t, t_s
        dt = None if last is None else t_s - last
        if dt is not None and dt < MIN_FRAME_INTERVAL_S:
            self.method.reset()
            return LoomingEstimate.invalid(t_s, f"frames {dt:.3g} s apart are too close to difference (< {MIN_FRAME_INTERVAL_S:g} s)", self.method_name)
        if self.uses_gyro:
            return finish_estimate(self.method.update(gray, t_s, fix, rate, angular_velocity_rad_s=gyro), dt)
        return finish_estimate(self.method.update(gray, t_s, fix, rate), dt)
