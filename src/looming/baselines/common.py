"""What the baselines share: looming from a per-frame log scale, and a streaming shell.

Every baseline measures one number per frame pair: the log of the linear
magnification ``s_k = ln m_k`` of the fixated patch from frame ``k-1`` to frame
``k`` (``m_k = R_{k-1} / R_k`` for a camera closing on a surface).  Turning
``s_k`` into looming at the newest frame is the same step for all four, done
here by :func:`looming_from_log_scale`.

The difference is the constant-speed step of :mod:`looming.core.kinematics`
(``scheme="constant_speed"``, exact at constant closing speed), or the
``backward`` / ``second_order`` differences when asked for; options are
checked by :func:`looming.core.options.config_from_options`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.geometry import Camera
from ..core.image import extract_window
from ..core.kinematics import SCHEMES, looming_from_log_scale
from ..core.options import config_from_options
from ..core.results import LoomingError, LoomingEstimate

__all__ = [
    "SCHEMES",
    "ScaleStep",
    "looming_from_log_scale",
    "scale_step_config",
    "ScaleStepMethod",
    "central_window",
    "pyramid",
]


@dataclass(frozen=True)
class ScaleStep:
    """The log magnification of the fixated patch between two frames.

    Attributes
    ----------
    log_scale : float
        ``ln m``, ``m`` the linear magnification from the earlier frame to the
        later (> 0 when the patch grows); NaN when invalid.
    valid : bool
    reason : str
        Why not, when invalid.
    confidence : float
        In [0, 1].
    slant_rad, tilt_rad : float
        Surface orientation when the method measures it (NaN otherwise).
    extras : dict
        JSON-serialisable diagnostics.
    """

    log_scale: float
    valid: bool = True
    reason: str = ""
    confidence: float = 1.0
    slant_rad: float = math.nan
    tilt_rad: float = math.nan
    extras: dict[str, Any] = field(default_factory=dict)

    @staticmethod
    def invalid(reason: str, **extras: Any) -> "ScaleStep":
        return ScaleStep(math.nan, valid=False, reason=reason, confidence=0.0, extras=dict(extras))


def scale_step_config(config_cls: type, method: str, config: Any = None, options: dict[str, Any] | None = None) -> Any:
    """:func:`looming.core.options.config_from_options`, and the ``scheme`` checked."""
    cfg = config_from_options(config_cls, method, config, options)
    scheme = getattr(cfg, "scheme", "constant_speed")
    if scheme not in SCHEMES:
        raise LoomingError(f"method {method!r}: scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    return cfg


def central_window(patch: np.ndarray, window_px: int) -> np.ndarray:
    """The central ``window_px`` square of a patch cut with a margin."""
    m = (patch.shape[0] - window_px) // 2
    return patch[m : m + window_px, m : m + window_px]


class ScaleStepMethod:
    """Streaming shell shared by the baselines (see :mod:`looming.core.methods`).

    A subclass sets ``name`` and ``config_cls`` (a frozen dataclass with at least
    ``margin_px`` and ``scheme``) and implements :meth:`prepare` (frame ->
    per-frame state, e.g. the window and its pyramid) and :meth:`measure`
    (two states -> :class:`ScaleStep`), the latter a call of the module's pure
    function.  This class keeps the previous frame, turns the log scale into
    looming with :func:`looming_from_log_scale`, and reports failures as invalid
    estimates.
    """

    name = ""
    config_cls: type = object

    def __init__(self, camera: Camera, window_px: int, config: Any = None, **options: Any) -> None:
        self.camera = camera
        self.window_px = int(window_px)
        self.config = scale_step_config(self.config_cls, self.name, config, options)
        self.reset()

    def reset(self) -> None:
        self._prev: tuple[float, Any] | None = None
        self._prev_step: tuple[float, float] | None = None  # (log scale, dt)

    # -- to override -------------------------------------------------------
    def prepare(self, patch: np.ndarray) -> Any:
        """Per-frame state from the patch (window plus ``margin_px`` each side)."""
        return patch

    def measure(self, prev_state: Any, cur_state: Any) -> ScaleStep:
        raise NotImplementedError

    # -- the stream --------------------------------------------------------
    def update(self, gray: np.ndarray, t_s: float, fixation_xy: tuple[float, float], slant_rate_rad_s: float | None) -> LoomingEstimate:
        patch = extract_window(gray, fixation_xy, self.window_px, int(self.config.margin_px))
        if patch is None:
            self.reset()
            return LoomingEstimate.invalid(t_s, f"window (with its {self.config.margin_px} px margin) leaves the image", self.name)
        if not np.all(np.isfinite(patch)):
            self.reset()
            return LoomingEstimate.invalid(t_s, "window holds NaN or infinite pixels", self.name)
        state = self.prepare(np.ascontiguousarray(patch, dtype=np.float32))
        prev, self._prev = self._prev, (t_s, state)
        if prev is None:
            return LoomingEstimate.invalid(t_s, "need a second frame", self.name)
        step = self.measure(prev[1], state)
        if not step.valid or not math.isfinite(step.log_scale):
            self._prev_step = None
            return LoomingEstimate.invalid(t_s, step.reason or "no scale measured", self.name, extras=step.extras)
        dt = t_s - prev[0]
        ps = self._prev_step
        L = looming_from_log_scale(step.log_scale, dt, self.config.scheme, *(ps if ps else (None, None)))
        self._prev_step = (step.log_scale, dt)
        return LoomingEstimate(
            t_s=t_s, looming_per_s=float(L), slant_rad=step.slant_rad, tilt_rad=step.tilt_rad, valid=True,
            confidence=float(np.clip(step.confidence, 0.0, 1.0)), method=self.name,
            extras={**step.extras, "log_scale_measured": float(step.log_scale)},
        )


def pyramid(img: np.ndarray, levels: int) -> list[np.ndarray]:
    """Gaussian pyramid by ``cv2.pyrDown`` (level 0 is ``img``); pixel ``i`` of level ``l+1`` sits on pixel ``2i`` of level ``l``."""
    import cv2

    out = [img]
    for _ in range(levels - 1):
        if min(out[-1].shape) < 16:
            break
        out.append(cv2.pyrDown(out[-1]))
    return out
