"""Looming from an ordinary video: track a surface point, fixate it virtually, measure with any method."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..core.estimator import LoomingEstimator
from ..core.geometry import Camera
from ..core.image import gray_frame
from ..core.methods import DEFAULT_METHOD
from ..core.results import LoomingError, LoomingEstimate
from ..core.validate import check_time, check_xy
from .tracking import FixationTracker, TrackerConfig, choose_fixation
from .virtual import virtual_fixation_frame, virtual_window_inside

__all__ = ["VideoLoomingEstimator"]


_FIXATION_AUTO = "auto"


class VideoLoomingEstimator:
    """Looming from an ordinary video: software fixation, virtual rotation, any method.

    Parameters
    ----------
    camera : Camera
        Intrinsics of the video (focal length in pixels matters for the
        virtual rotation).
    window_px : int
        Side of the measuring window.
    method : str
        Looming method (:func:`looming.available_methods`; ``"robust"`` by default),
        optionally with options as ``"name:key=value"``.
    fixation : "auto" or (x, y)
        The surface point to fixate: pixels in the first frame, or
        ``"auto"`` for the most textured window near the centre
        (:func:`choose_fixation`).
    virtual_fixation : bool
        Warp each frame by ``K R K^-1`` so that the tracked point sits at the
        principal point (True, the point of this class); False measures at the
        tracked point in the original frame (the density law then holds only
        approximately, ``NOTES.md``).
    tracker : TrackerConfig, optional
    window_margin_px : int
        The virtual window plus this margin on each side must come from inside
        the source image, else the frame is invalid.
    **options
        Passed to the method.

    Notes
    -----
    Each estimate's ``extras`` holds ``fixation_xy`` (the tracked point in the
    source frame, or None while lost) and ``tracking`` (the
    :class:`TrackStep` as a dict).  While the point is lost the estimate is
    invalid with the reason; after re-acquisition the method restarts (it
    needs a second frame again).
    """

    def __init__(
        self,
        camera: Camera,
        window_px: int = 200,
        method: str = DEFAULT_METHOD,
        fixation: str | tuple[float, float] = _FIXATION_AUTO,
        virtual_fixation: bool = True,
        tracker: TrackerConfig | None = None,
        window_margin_px: int = 0,
        **options: Any,
    ) -> None:
        self.estimator = LoomingEstimator(camera, window_px, method, **options)
        self.camera, self.window_px = camera, int(window_px)
        if isinstance(fixation, str):
            if fixation != _FIXATION_AUTO:
                raise LoomingError(f"fixation must be 'auto' or (x, y), got {fixation!r}")
            self._fixation_spec: str | tuple[float, float] = fixation
        else:
            fx, fy = check_xy("fixation", fixation)
            if not camera.contains((fx, fy)):
                raise LoomingError(f"fixation point ({fx:g}, {fy:g}) lies outside the {camera.width} x {camera.height} image")
            self._fixation_spec = (fx, fy)
        self.virtual_fixation = bool(virtual_fixation)
        self.tracker_config = tracker or TrackerConfig()
        self.window_margin_px = int(window_margin_px)
        self.reset()

    @property
    def method_name(self) -> str:
        return self.estimator.method_name

    def reset(self) -> None:
        self.estimator.reset()
        self._tracker: FixationTracker | None = None
        self._last_t: float | None = None
        self._method_live = False
        self.last_virtual_frame: np.ndarray | None = None

    @property
    def fixation_xy(self) -> tuple[float, float] | None:
        """The tracked point in the last frame (None while lost or before the first frame)."""
        return None if self._tracker is None else self._tracker.xy

    def update(self, frame: np.ndarray, t_s: float, slant_rate_rad_s: float | None = None) -> LoomingEstimate:
        """Track, rotate, measure one frame taken at ``t_s`` seconds (strictly increasing)."""
        cam = self.camera
        t_s = check_time(t_s, self._last_t)
        gray = gray_frame(frame, cam.shape)  # a copy: the tracker keeps it as the previous frame
        self._last_t = t_s
        if self._tracker is None:
            start = choose_fixation(gray, self.window_px, camera=cam) if self._fixation_spec == _FIXATION_AUTO else self._fixation_spec
            self._tracker = FixationTracker(start, self.tracker_config)
        step = self._tracker.update(gray)
        track = step.to_dict()
        if not step.valid:
            self._restart_method()
            return LoomingEstimate.invalid(t_s, step.reason, self.method_name, extras={"fixation_xy": None, "tracking": track})
        extras = {"fixation_xy": [step.xy[0], step.xy[1]], "tracking": track}
        if self.virtual_fixation:
            virtual, H = virtual_fixation_frame(gray, cam, step.xy)
            self.last_virtual_frame = virtual
            if not virtual_window_inside(cam, H, self.window_px + 2 * self.window_margin_px):
                self._restart_method()
                return LoomingEstimate.invalid(t_s, "the virtually fixated window leaves the image", self.method_name, extras=extras)
            est = self.estimator.update(virtual, t_s, None, slant_rate_rad_s)
        else:
            est = self.estimator.update(gray, t_s, step.xy, slant_rate_rad_s)
        self._method_live = True
        return replace(est, extras={**est.extras, **extras})

    def _restart_method(self) -> None:
        if self._method_live:
            self.estimator.reset()
            self._method_live = False

