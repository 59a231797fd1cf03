"""What the baselines share: looming from a per-frame log scale, and a streaming shell.

Every baseline measures one number per frame pair: the log of the linear
magnification ``s_k = ln m_k`` of the fixated patch from frame ``k-1`` to frame
``k`` (``m_k = R_{k-1} / R_k`` for a camera closing on a surface).  Turning
``s_k`` into looming at the newest frame is the same step for all four, done
here by :func:`looming_from_log_scale`.

Choice of difference (the same for every baseline)
---------------------------------------------------
Ground truth is the *instantaneous* looming ``L_k = -(dR/dt)/R`` at frame
``k``.  The plain backward difference ``s_k / dt`` is the mean of ``L`` over the
interval, i.e. its value near the middle: for the experiments' 20 mm steps it
is ``ln(420/400) / (20/400) = 0.976`` of the truth at 400 mm (2.4 % low), and
with every fifth frame (100 mm steps) 11 % low at 400 mm.  The default here,
``scheme="constant_speed"``, is exact when the closing speed is constant (the
assumption under which ``1 / L`` is a time to contact at all):

.. math:: R_{k-1} = R_k + v\\,\\Delta t \\;\\Rightarrow\\;
          e^{s_k} - 1 = \\frac{v\\,\\Delta t}{R_k} = L_k\\,\\Delta t,
          \\qquad L_k = \\frac{e^{s_k} - 1}{\\Delta t}.

It uses one step only, so it adds no noise, unlike the second-order backward
difference ``(3 s_k - s_{k-1}) / (2 dt)`` (offered as
``scheme="second_order"``; it multiplies the variance of independent step
errors by 2.5 and is exact only to second order).  ``scheme="backward"`` is
``s_k / dt``.  ``log_scale_step`` in the estimate is always the raw ``s_k``,
whatever the scheme.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from ..geometry import Camera
from ..image import extract_window
from ..types import LoomingError, LoomingEstimate

__all__ = [
    "SCHEMES",
    "ScaleStep",
    "looming_from_log_scale",
    "config_from_options",
    "ScaleStepMethod",
    "central_window",
    "pyramid",
]

SCHEMES = ("constant_speed", "second_order", "backward")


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


def looming_from_log_scale(
    log_scale: float, dt_s: float, scheme: str = "constant_speed", prev_log_scale: float | None = None, prev_dt_s: float | None = None
) -> float:
    """Looming at the newer frame from the log magnification over the last step.

    .. math::
        L_k = \\frac{e^{s_k} - 1}{\\Delta t} \\;(\\text{constant\\_speed}), \\quad
        \\frac{s_k}{\\Delta t} \\;(\\text{backward}), \\quad
        \\frac{3 s_k - s_{k-1}}{2 \\Delta t} \\;(\\text{second\\_order})

    ``s = ln(R_{k-1}/R_k)`` is the increment of ``-ln R`` over the step; looming
    is ``L = -d(ln R)/dt`` (eq. 1 of the paper).  The second-order form needs the
    previous step with the same ``dt``; without it (first pair, or unequal
    intervals) it falls back to ``backward``.

    Parameters
    ----------
    log_scale : float
        ``s_k = ln m_k`` (dimensionless).
    dt_s : float
        Interval between the two frames in seconds (> 0).
    scheme : {"constant_speed", "second_order", "backward"}
    prev_log_scale, prev_dt_s : float, optional
        The previous step, for ``second_order``.

    Returns
    -------
    float
        Looming in 1/s.
    """
    if not dt_s > 0:
        raise LoomingError(f"dt_s must be positive, got {dt_s!r}")
    if scheme == "constant_speed":
        return math.expm1(log_scale) / dt_s
    if scheme == "backward":
        return log_scale / dt_s
    if scheme == "second_order":
        if prev_log_scale is None or prev_dt_s is None or not math.isfinite(prev_log_scale) or abs(prev_dt_s - dt_s) > 1e-9 * dt_s:
            return log_scale / dt_s
        return (3.0 * log_scale - prev_log_scale) / (2.0 * dt_s)
    raise LoomingError(f"scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")


def config_from_options(config_cls: type, method: str, config: Any = None, options: dict[str, Any] | None = None) -> Any:
    """Build a frozen config from keyword options, with a one-line error naming the bad option."""
    if config is not None:
        if options:
            raise LoomingError(f"method {method!r}: give either config= or options, not both")
        if not isinstance(config, config_cls):
            raise LoomingError(f"method {method!r}: config must be a {config_cls.__name__}, got {type(config).__name__}")
        return config
    names = {f.name for f in fields(config_cls)}
    unknown = sorted(set(options or {}) - names)
    if unknown:
        raise LoomingError(f"unknown option {unknown[0]!r} for method {method!r}; known: {', '.join(sorted(names))}")
    cfg = config_cls(**(options or {}))
    scheme = getattr(cfg, "scheme", "constant_speed")
    if scheme not in SCHEMES:
        raise LoomingError(f"method {method!r}: scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    return cfg


def central_window(patch: np.ndarray, window_px: int) -> np.ndarray:
    """The central ``window_px`` square of a patch cut with a margin."""
    m = (patch.shape[0] - window_px) // 2
    return patch[m : m + window_px, m : m + window_px]


class ScaleStepMethod:
    """Streaming shell shared by the baselines (see :mod:`looming.methods`).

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
        self.config = config_from_options(self.config_cls, self.name, config, options)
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
            confidence=float(np.clip(step.confidence, 0.0, 1.0)), log_scale_step=float(step.log_scale),
            method=self.name, extras=step.extras,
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
