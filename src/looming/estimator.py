"""Streaming looming estimation: frames in, :class:`LoomingEstimate` out.

:class:`LoomingEstimator` validates each frame, converts it to grey and hands
it to a method (``method="paper"`` is the paper's; others are listed by
:func:`looming.methods.available_methods`).  :class:`PaperMethod` is a thin
stateful shell around the pure functions of :mod:`looming.density` and
:mod:`looming.slant`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from .density import PaperDensityConfig, paper_density
from .geometry import Camera
from .image import extract_window, to_gray_float
from .methods import make_method
from .slant import paper_slant_from_directional
from .types import LoomingError, LoomingEstimate

__all__ = ["LoomingEstimator", "PaperMethod", "PaperConfig", "looming_eq13"]


def looming_eq13(
    dln_gamma: float, dt_s: float, slant_rad: float, dslant_rad: float | None = None, slant_rate_rad_s: float | None = None
) -> float:
    """Looming from the relative change of the regional density and the slant, eq. (13).

    .. math:: L = -\\frac{1}{2} \\frac{d\\gamma/dt}{\\gamma} + \\frac{1}{2} \\tan\\theta \\, \\frac{d\\theta}{dt}

    This follows from the *corrected* eq. (11), ``R^2 = gamma f^2 cos(theta) / k``
    (the paper's eq. (10) and (11) lose ``gamma``; ``NOTES.md``), and holds for a
    density that scales as ``R^2`` (a count of primitives per unit area).  The
    slant rate is ``dslant_rad / dt_s`` from the image, or ``slant_rate_rad_s``
    from an external gyro or encoder when given.

    Parameters
    ----------
    dln_gamma : float
        ``ln(gamma_k) - ln(gamma_{k-1})``.
    dt_s : float
        Frame interval in seconds (> 0).
    slant_rad : float
        Slant at which ``tan(theta)`` is evaluated.
    """
    if slant_rate_rad_s is not None:
        rate = float(slant_rate_rad_s)
    elif dslant_rad is not None:
        rate = float(dslant_rad) / dt_s
    else:
        rate = 0.0
    tan_t = math.tan(slant_rad) if math.isfinite(slant_rad) else 0.0
    return -0.5 * dln_gamma / dt_s + 0.5 * tan_t * rate


@dataclass(frozen=True)
class PaperConfig:
    """Configuration of :class:`PaperMethod`.

    Attributes
    ----------
    density : PaperDensityConfig
        Sobel threshold, number of radial lines, labelling margin.
    average : int
        Causal moving average over this many raw looming values (1: none; the
        paper averages every three points for its fig. 14).
    min_count : int
        Fewer primitives than this in the window marks the frame invalid.
    use_image_slant_rate : bool
        Use ``d(theta)/dt`` from the image when no external rate is passed
        (the paper's eq. 13 as written); False takes ``d(theta)/dt = 0``.
    """

    density: PaperDensityConfig = PaperDensityConfig()
    average: int = 1
    min_count: int = 8
    use_image_slant_rate: bool = True


class PaperMethod:
    """The paper's method: Sobel, fixed threshold, counts, eq. (17) slant, eq. (13) looming."""

    name = "paper"

    def __init__(self, camera: Camera, window_px: int, config: PaperConfig | None = None, **options: Any) -> None:
        if config is None:
            dens_keys = {f for f in PaperDensityConfig.__dataclass_fields__}
            dens = PaperDensityConfig(**{k: v for k, v in options.items() if k in dens_keys})
            rest = {k: v for k, v in options.items() if k not in dens_keys}
            try:
                config = PaperConfig(density=dens, **rest)
            except TypeError as exc:
                raise LoomingError(f"bad option for method 'paper': {exc}") from exc
        if config.average < 1:
            raise LoomingError(f"average must be >= 1, got {config.average}")
        self.camera, self.window_px, self.config = camera, window_px, config
        self.reset()

    def reset(self) -> None:
        self._prev: tuple[float, float, float] | None = None  # (t, ln gamma, slant)
        self._raw: deque[float] = deque(maxlen=self.config.average)

    def update(self, gray: np.ndarray, t_s: float, fixation_xy: tuple[float, float], slant_rate_rad_s: float | None) -> LoomingEstimate:
        cfg = self.config
        win = extract_window(gray, fixation_xy, self.window_px, cfg.density.margin_px)
        if win is None:
            self.reset()  # the run of densities is broken: start again
            return LoomingEstimate.invalid(t_s, "window leaves the image", self.name)
        if not np.all(np.isfinite(win)):
            self.reset()
            return LoomingEstimate.invalid(t_s, "window holds NaN or infinite pixels", self.name)
        d = paper_density(win, cfg.density)
        sl = paper_slant_from_directional(d.angles_rad, d.directional)
        extras = {"count": d.count, "edge_fraction": d.edge_fraction}
        if d.count < cfg.min_count:
            self.reset()
            return LoomingEstimate.invalid(
                t_s, f"too little texture in the window ({d.count} primitives < {cfg.min_count})", self.name,
                density=d.gamma, extras=extras,
            )
        slant = min(sl.slant_rad, math.radians(cfg.density.max_slant_deg)) if sl.valid else 0.0
        tilt = sl.tilt_rad if sl.valid else math.nan
        ln_g = math.log(d.gamma)
        prev, self._prev = self._prev, (t_s, ln_g, slant)
        if prev is None:
            return LoomingEstimate.invalid(t_s, "need a second frame", self.name, slant_rad=slant, tilt_rad=tilt, density=d.gamma, extras=extras)
        dt = t_s - prev[0]
        rate = slant_rate_rad_s
        dslant = (slant - prev[2]) if (cfg.use_image_slant_rate and rate is None) else None
        mid_slant = 0.5 * (slant + prev[2]) if rate is None else slant
        raw = looming_eq13(ln_g - prev[1], dt, mid_slant, dslant, rate)
        self._raw.append(raw)
        L = float(np.mean(self._raw))
        conf = float(min(1.0, d.count / (4.0 * cfg.min_count)))
        return LoomingEstimate(
            t_s=t_s, looming_per_s=L, slant_rad=slant, tilt_rad=tilt, valid=True, confidence=conf,
            density=d.gamma, log_scale_step=float(L * dt), method=self.name, extras=extras,
        )


class LoomingEstimator:
    """Frames in, :class:`LoomingEstimate` out.

    Parameters
    ----------
    camera : Camera
        Intrinsics; every frame must be ``camera.height x camera.width``.
    window_px : int
        Side of the square measuring window around the fixation point (>= 16).
    method : str
        ``"paper"`` (default) or any name in :func:`looming.methods.available_methods`.
    **options
        Passed to the method (e.g. ``threshold=0.2`` for ``"paper"``).

    Examples
    --------
    >>> est = LoomingEstimator(camera=Camera(width=512, height=512, focal_px=800.0), window_px=200)
    >>> e = est.update(frame, t_s=0.0)          # doctest: +SKIP
    >>> e.looming_per_s, e.ttc_s, e.valid        # doctest: +SKIP
    """

    def __init__(self, camera: Camera, window_px: int = 200, method: str = "paper", **options: Any) -> None:
        if not isinstance(camera, Camera):
            raise LoomingError(f"camera must be a looming.Camera, got {type(camera).__name__}")
        if not isinstance(window_px, (int, np.integer)) or window_px < 16:
            raise LoomingError(f"window_px must be an integer >= 16, got {window_px!r}")
        if window_px > min(camera.width, camera.height):
            raise LoomingError(f"window_px={window_px} does not fit in a {camera.width} x {camera.height} image")
        self.camera = camera
        self.window_px = int(window_px)
        self.method_name = method
        self.method = make_method(method, camera, self.window_px, **options)
        self._last_t: float | None = None

    def reset(self) -> None:
        self.method.reset()
        self._last_t = None

    def update(
        self,
        frame: np.ndarray,
        t_s: float,
        fixation_xy: tuple[float, float] | None = None,
        slant_rate_rad_s: float | None = None,
    ) -> LoomingEstimate:
        """Process one frame taken at ``t_s`` seconds (strictly increasing).

        ``fixation_xy=None`` fixates the principal point; ``slant_rate_rad_s``
        is an external slant rate (gyro/encoder) used in eq. (13) instead of the
        image's.
        """
        gray = to_gray_float(frame)
        if gray.shape != self.camera.shape:
            raise LoomingError(
                f"frame is {gray.shape[1]} x {gray.shape[0]} but the camera is {self.camera.width} x {self.camera.height}"
            )
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise LoomingError(f"t_s must be finite, got {t_s!r}")
        if self._last_t is not None and t_s <= self._last_t:
            raise LoomingError(f"t_s must increase from frame to frame ({t_s} after {self._last_t})")
        if slant_rate_rad_s is not None and not math.isfinite(float(slant_rate_rad_s)):
            raise LoomingError(f"slant_rate_rad_s must be finite, got {slant_rate_rad_s!r}")
        fix = self.camera.principal_point if fixation_xy is None else (float(fixation_xy[0]), float(fixation_xy[1]))
        if not self.camera.contains(fix):
            raise LoomingError(f"fixation point {fix} lies outside the {self.camera.width} x {self.camera.height} image")
        self._last_t = t_s
        return self.method.update(gray, t_s, fix, slant_rate_rad_s)
