"""One validation path for the arguments of every public entry point.

Each check takes the argument's name and value, returns the value in its
canonical type (``float``, ``int``, a tuple) and raises
:class:`~looming.core.results.LoomingError` with one line naming the
argument otherwise, before any allocation or work is done.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from .results import LoomingError

__all__ = [
    "check_real",
    "check_int",
    "check_bool",
    "check_xy",
    "check_time",
    "check_optional_rate",
    "check_choice",
    "check_ranges",
]


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def check_real(
    name: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """``value`` as a finite ``float`` within ``[lo, hi]`` (ends open when asked)."""
    if not _is_real(value):
        raise LoomingError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except OverflowError:  # an integer beyond any float
        v = math.inf
    if not math.isfinite(v):
        raise LoomingError(f"{name} must be finite, got {value!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise LoomingError(f"{name} must be {'>' if lo_open else '>='} {lo:g}, got {value!r}")
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise LoomingError(f"{name} must be {'<' if hi_open else '<='} {hi:g}, got {value!r}")
    return v


def check_int(name: str, value: Any, lo: int | None = None, hi: int | None = None) -> int:
    """``value`` as an ``int`` within ``[lo, hi]`` (integral floats are refused: a count is a count)."""
    if not isinstance(value, (numbers.Integral, np.integer)) or isinstance(value, (bool, np.bool_)):
        raise LoomingError(f"{name} must be an integer, got {value!r}")
    v = int(value)
    if lo is not None and v < lo:
        raise LoomingError(f"{name} must be >= {lo}, got {v}")
    if hi is not None and v > hi:
        raise LoomingError(f"{name} must be <= {hi}, got {v}")
    return v


def check_bool(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise LoomingError(f"{name} must be true or false, got {value!r}")
    return bool(value)


def check_xy(name: str, value: Any) -> tuple[float, float]:
    """A pixel position: two finite numbers."""
    try:
        n = len(value)
    except TypeError:
        raise LoomingError(f"{name} must be a pair (x, y) of numbers, got {value!r}") from None
    if isinstance(value, (str, bytes)) or n != 2:
        raise LoomingError(f"{name} must be a pair (x, y) of numbers, got {value!r}")
    return (check_real(f"{name}[0]", value[0]), check_real(f"{name}[1]", value[1]))


def check_time(t_s: Any, last_t_s: float | None, name: str = "t_s") -> float:
    """A frame time: finite, and later than the previous frame's."""
    t = check_real(name, t_s)
    if last_t_s is not None and not t > last_t_s:
        raise LoomingError(f"{name} must increase from frame to frame ({t!r} after {last_t_s!r})")
    return t


def check_optional_rate(name: str, value: Any) -> float | None:
    """An optional rate (e.g. a gyro's slant rate in rad/s): None or a finite number."""
    return None if value is None else check_real(name, value)


def check_optional_angular_velocity(name: str, value: Any, limit_rad_s: float = 100.0) -> tuple[float, float, float] | None:
    """An optional angular velocity (a gyro's reading, rad/s): None or three finite numbers, each
    of magnitude at most ``limit_rad_s`` (100 rad/s: beyond any hand or vehicle)."""
    if value is None:
        return None
    try:
        n = len(value)
    except TypeError:
        raise LoomingError(f"{name} must be three numbers (wx, wy, wz) in rad/s, got {value!r}") from None
    if isinstance(value, (str, bytes)) or n != 3:
        raise LoomingError(f"{name} must be three numbers (wx, wy, wz) in rad/s, got {value!r}")
    w = tuple(check_real(f"{name}[{i}]", value[i]) for i in range(3))
    if max(abs(v) for v in w) > limit_rad_s:
        raise LoomingError(f"{name} must be a physical rate (each |w| <= {limit_rad_s:g} rad/s), got {w!r}")
    return w  # type: ignore[return-value]


def check_choice(name: str, value: Any, choices: tuple[str, ...] | list[str]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise LoomingError(f"{name} must be one of {', '.join(map(str, choices))}, got {value!r}")
    return value


def check_ranges(obj: Any, ranges: dict[str, tuple[float | None, float | None]]) -> None:
    """Check numeric fields of a config: ``{name: (lo, hi)}`` (None: open); ints stay ints.

    Tuples of numbers are checked element by element.
    """
    for name, (lo, hi) in ranges.items():
        v = getattr(obj, name)
        if v is None:
            continue
        vals = v if isinstance(v, tuple) else (v,)
        if isinstance(v, tuple) and not v:
            raise LoomingError(f"{name} must not be empty")
        for x in vals:
            if isinstance(x, (numbers.Integral, np.integer)) and not isinstance(x, (bool, np.bool_)):
                check_int(name, x, None if lo is None else math.ceil(lo), None if hi is None else math.floor(hi))
            else:
                check_real(name, x, lo, hi)
