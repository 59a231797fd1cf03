"""looming: visual looming (time to contact) from texture density around a fixated point.

The package is one folder per layer (``docs/architecture.md``):

* :mod:`looming.core`: results, errors, camera geometry, frames, the method
  registry and the streaming front end :class:`LoomingEstimator`;
* :mod:`looming.paper`: the paper's method (Sobel, threshold, counts; eq. 13-17);
* :mod:`looming.robust`: the multi-scale spectral method (the default);
* :mod:`looming.baselines`: the methods people use instead;
* :mod:`looming.synthetic`: textures, the exact renderer, scenes with ground truth;
* :mod:`looming.video`: ordinary video (tracking, virtual fixation, writers);
* :mod:`looming.evaluation`: experiments, suite, bench, reports, figures;
* :mod:`looming.sim`: the closed loop in MuJoCo;
* :mod:`looming.cli`: the command line.

Importing ``looming`` loads neither matplotlib, typer nor MuJoCo.
"""

from .core.estimator import LoomingEstimator
from .core.geometry import Camera, CameraPose, Plane, plane_from_slant_tilt
from .core.methods import DEFAULT_METHOD, available_methods, register_method
from .core.results import LoomingError, LoomingEstimate, ScaleEstimate, SlantEstimate
from .paper.method import PaperMethod, looming_eq13
from .robust.scale import relative_scale

__version__ = "0.1.0"

__all__ = [
    "Camera",
    "CameraPose",
    "Plane",
    "plane_from_slant_tilt",
    "LoomingEstimator",
    "LoomingEstimate",
    "ScaleEstimate",
    "SlantEstimate",
    "LoomingError",
    "PaperMethod",
    "looming_eq13",
    "DEFAULT_METHOD",
    "available_methods",
    "register_method",
    "relative_scale",
    "VideoLoomingEstimator",
]


def __getattr__(name: str):
    if name == "VideoLoomingEstimator":  # the video layer, loaded when asked for
        from .video.estimator import VideoLoomingEstimator

        return VideoLoomingEstimator
    raise AttributeError(f"module 'looming' has no attribute {name!r}")
