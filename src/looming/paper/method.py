"""The paper's method (``method="paper"``): Sobel, a fixed threshold, counts, slant by eq. (17), looming by eq. (13).

:class:`PaperMethod` is a thin stateful shell around the pure functions of
:mod:`looming.paper.density` and :mod:`looming.paper.slant` and
:func:`looming_eq13`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.geometry import Camera
from ..core.image import extract_window
from ..core.options import config_from_options
from ..core.results import LoomingError, LoomingEstimate
from .density import PaperDensityConfig, paper_density
from .slant import paper_slant_from_directional

__all__ = ["PaperMethod", "PaperConfig", "looming_eq13"]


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
    dslant_rad : float, optional
        Change of the image's slant over the interval.
    slant_rate_rad_s : float, optional
        External slant rate (takes precedence over ``dslant_rad``).
    """
    if not dt_s > 0:
        raise LoomingError(f"dt_s must be positive, got {dt_s!r}")
    if slant_rate_rad_s is not None:
        rate = float(slant_rate_rad_s)
    elif dslant_rad is not None:
        rate = float(dslant_rad) / dt_s
    else:
        rate = 0.0
    tan_t = math.tan(slant_rad) if math.isfinite(slant_rad) else 0.0
    return -0.5 * dln_gamma / dt_s + 0.5 * tan_t * rate  # eq. 13 (corrected eq. 11)


@dataclass(frozen=True)
class PaperConfig:
    """Configuration of :class:`PaperMethod`.

    Attributes
    ----------
    density : PaperDensityConfig
        Sobel threshold, number of radial lines, labelling margin (its fields
        are options of the method by their own names: ``threshold=0.2``).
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

    def __post_init__(self) -> None:
        if self.average < 1:
            raise LoomingError(f"average must be >= 1, got {self.average}")
        if self.min_count < 1:
            raise LoomingError(f"min_count must be >= 1, got {self.min_count}")


class PaperMethod:
    """The paper's method: Sobel, fixed threshold, counts, eq. (17) slant, eq. (13) looming.

    Parameters
    ----------
    camera : Camera
    window_px : int
        The measuring window (the paper's is 200 x 200).
    config : PaperConfig, optional
    **options
        :class:`PaperConfig` and :class:`PaperDensityConfig` fields, when
        ``config`` is not given.

    Notes
    -----
    ``density`` of each estimate is ``sqrt(gamma / gamma_first)`` over the
    run; the paper's own regional density ``gamma`` (primitives per pixel)
    and the count are in ``extras`` (``gamma_per_px``, ``count``).
    """

    name = "paper"

    def __init__(self, camera: Camera, window_px: int, config: PaperConfig | None = None, **options: Any) -> None:
        self.config = config_from_options(PaperConfig, self.name, config, options)
        self.camera, self.window_px = camera, int(window_px)
        self.reset()

    def reset(self) -> None:
        self._prev: tuple[float, float, float] | None = None  # (t, ln gamma, slant)
        self._ln_gamma_first = math.nan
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
        extras = {"count": d.count, "gamma_per_px": d.gamma, "edge_fraction": d.edge_fraction}
        if d.count < cfg.min_count:
            self.reset()
            return LoomingEstimate.invalid(
                t_s, f"too little texture in the window ({d.count} primitives < {cfg.min_count})", self.name, extras=extras,
            )
        slant = min(sl.slant_rad, math.radians(cfg.density.max_slant_deg)) if sl.valid else 0.0
        tilt = sl.tilt_rad if sl.valid else math.nan
        ln_g = math.log(d.gamma)
        if not math.isfinite(self._ln_gamma_first):
            self._ln_gamma_first = ln_g
        density = math.exp(0.5 * (ln_g - self._ln_gamma_first))
        prev, self._prev = self._prev, (t_s, ln_g, slant)
        if prev is None:
            return LoomingEstimate.invalid(t_s, "need a second frame", self.name, slant_rad=slant, tilt_rad=tilt, density=density, extras=extras)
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
            density=density, method=self.name, extras={**extras, "looming_raw_per_s": raw},
        )
