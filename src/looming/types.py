"""Result values: what an estimator returns for one frame."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = ["LoomingEstimate", "ScaleEstimate", "LoomingError"]


class LoomingError(ValueError):
    """A user-facing error: bad arguments or input (the CLI prints it as one line)."""


@dataclass(frozen=True)
class LoomingEstimate:
    """Looming measured at one frame.

    Attributes
    ----------
    t_s : float
        Time of the frame in seconds.
    looming_per_s : float
        ``L = -(dR/dt)/R`` in 1/s (positive when approaching); NaN when invalid.
    slant_rad, tilt_rad : float
        Estimated slant and tilt of the fixated surface (NaN when not measured).
    valid : bool
        False when no looming could be measured; ``reason`` then says why.
    reason : str
        Empty when valid.
    confidence : float
        In [0, 1]; 0 when invalid.
    density : float
        The method's regional texture-density measure at this frame (NaN if none).
    log_scale_step : float
        Estimated ``ln`` of the linear magnification of the fixated patch from the
        previous frame to this one (NaN if not measured).
    method : str
        Name of the method that produced the estimate.
    extras : dict
        Method-specific diagnostics (JSON-serialisable values).
    """

    t_s: float
    looming_per_s: float = math.nan
    slant_rad: float = math.nan
    tilt_rad: float = math.nan
    valid: bool = False
    reason: str = ""
    confidence: float = 0.0
    density: float = math.nan
    log_scale_step: float = math.nan
    method: str = ""
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def ttc_s(self) -> float:
        """Time to contact ``1/L`` in seconds (``inf`` when not approaching or invalid)."""
        if not self.valid or not math.isfinite(self.looming_per_s) or self.looming_per_s <= 0:
            return math.inf
        return 1.0 / self.looming_per_s

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["ttc_s"] = self.ttc_s
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}

    @staticmethod
    def invalid(t_s: float, reason: str, method: str = "", **kw: Any) -> "LoomingEstimate":
        return LoomingEstimate(t_s=t_s, valid=False, reason=reason, method=method, **kw)


@dataclass(frozen=True)
class ScaleEstimate:
    """Linear magnification of the fixated surface patch from frame a to frame b."""

    scale: float
    valid: bool
    reason: str = ""
    confidence: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
