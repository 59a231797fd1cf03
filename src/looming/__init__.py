"""looming: visual looming (time to contact) from texture density around a fixated point.

The core (geometry, density, slant, estimator, rendering) imports neither
matplotlib nor typer; plots and the command line live in
:mod:`looming.experiments` and :mod:`looming.cli`.
"""

from .estimator import LoomingEstimator, PaperMethod, looming_eq13
from .geometry import Camera, CameraPose, Plane, plane_from_slant_tilt
from .methods import available_methods, register_method
from .types import LoomingError, LoomingEstimate, ScaleEstimate

__version__ = "0.1.0"

__all__ = [
    "Camera",
    "CameraPose",
    "Plane",
    "plane_from_slant_tilt",
    "LoomingEstimator",
    "LoomingEstimate",
    "ScaleEstimate",
    "LoomingError",
    "PaperMethod",
    "looming_eq13",
    "available_methods",
    "register_method",
    "relative_scale",
]


def relative_scale(*args, **kwargs):  # noqa: D401
    """Linear magnification of the fixated patch from frame a to frame b (see :func:`looming.robust.relative_scale`)."""
    from .robust import relative_scale as _rs

    return _rs(*args, **kwargs)
