"""The paper's method, as written (with its misprints corrected; ``NOTES.md``).

* :mod:`.density`: texture density in a window and along radial lines
  (Sobel, a fixed threshold, counts; section 4);
* :mod:`.slant`: slant and tilt from the directional densities (eq. 15-17);
* :mod:`.method`: looming from the density's relative change and the slant
  (eq. 13), the streaming :class:`PaperMethod` (``method="paper"``).
"""

from .density import (
    PaperDensity,
    PaperDensityConfig,
    count_primitives,
    edge_map,
    paper_density,
    radial_line_crossings,
    sobel_magnitude,
)
from .method import PaperConfig, PaperMethod, looming_eq13
from .slant import ellipse_fit_slant, paper_slant_from_directional

__all__ = [
    "PaperDensity",
    "PaperDensityConfig",
    "count_primitives",
    "edge_map",
    "paper_density",
    "radial_line_crossings",
    "sobel_magnitude",
    "PaperConfig",
    "PaperMethod",
    "looming_eq13",
    "ellipse_fit_slant",
    "paper_slant_from_directional",
]
