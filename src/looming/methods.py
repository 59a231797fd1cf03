"""Registry of looming methods.

A method is a class constructed as ``cls(camera, window_px, **options)`` with

* ``name: str``
* ``reset() -> None``
* ``update(gray, t_s, fixation_xy, slant_rate_rad_s) -> LoomingEstimate`` where
  ``gray`` is the whole frame as float32 on the scale 0..1 (already validated by
  :class:`looming.estimator.LoomingEstimator`), ``fixation_xy`` a pixel position
  and ``slant_rate_rad_s`` an external slant rate (gyro/encoder) or None.

Built-in methods are imported lazily so that heavy optional parts load only
when used.
"""

from __future__ import annotations

import importlib
import json
from typing import Any

from .types import LoomingError

__all__ = ["METHODS", "register_method", "make_method", "available_methods", "method_class", "parse_method_spec"]

# name -> "module:Class"
METHODS: dict[str, str] = {
    "paper": "looming.estimator:PaperMethod",
    "robust": "looming.robust:RobustMethod",
    "horn": "looming.baselines.horn:HornMethod",
    "flow_divergence": "looming.baselines.flow_divergence:FlowDivergenceMethod",
    "keypoint_scale": "looming.baselines.keypoint_scale:KeypointScaleMethod",
    "ecc_affine": "looming.baselines.ecc_affine:EccAffineMethod",
}
_REGISTERED: dict[str, type] = {}


def register_method(name: str, cls: type) -> None:
    """Register a method class under ``name`` (overrides a built-in of that name)."""
    _REGISTERED[name] = cls


def method_class(name: str) -> type:
    if name in _REGISTERED:
        return _REGISTERED[name]
    if name not in METHODS:
        raise LoomingError(f"unknown method {name!r}; choose from {', '.join(available_methods())}")
    mod, _, attr = METHODS[name].partition(":")
    try:
        return getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as exc:
        raise LoomingError(f"method {name!r} is not available: {exc}") from exc


def available_methods() -> list[str]:
    """Names of the methods whose code is present and imports."""
    names = []
    for name in list(METHODS) + [n for n in _REGISTERED if n not in METHODS]:
        try:
            method_class(name)
        except LoomingError:
            continue
        names.append(name)
    return names


def make_method(name: str, camera: Any, window_px: int, **options: Any) -> Any:
    cls = method_class(name)
    return cls(camera, window_px, **options)


def parse_method_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """``"horn:model=planar_roll:levels=4"`` -> ``("horn", {"model": "planar_roll", "levels": 4})``.

    A method name, then options as ``key=value`` after colons; a value is read
    as JSON when it parses (numbers, ``true``, lists), else kept as a string.
    """
    name, *parts = spec.split(":")
    options: dict[str, Any] = {}
    for part in parts:
        key, eq, value = part.partition("=")
        if not eq or not key:
            raise LoomingError(f"method option {part!r} in {spec!r} must read key=value")
        try:
            options[key] = json.loads(value)
        except ValueError:
            options[key] = value
    return name, options
