"""The paper's method, as written (with its misprints corrected; ``NOTES.md``).

* :mod:`.density`: texture density in a window and along radial lines
  (Sobel, a fixed threshold or a rule on the first frame, counts of components
  or of transitions; section 4);
* :mod:`.slant`: slant and tilt from the directional densities (eq. 15-17);
* :mod:`.method`: looming from the density's relative change and the slant
  (eq. 13, or its form for transitions), the streaming :class:`PaperMethod`
  (``method="paper"``).
"""

from .density import (
    COUNT_READINGS,
    THRESHOLD_RULES,
    PaperDensity,
    PaperDensityConfig,
    count_primitives,
    edge_map,
    otsu_threshold,
    paper_density,
    radial_line_crossings,
    row_column_transitions,
    sobel_magnitude,
    threshold_from_window,
)
from .method import PaperConfig, PaperMethod, looming_eq13, looming_transitions, transition_slant_gain
from .slant import ellipse_fit_slant, paper_slant_from_directional

__all__ = [
    "COUNT_READINGS",
    "THRESHOLD_RULES",
    "PaperDensity",
    "PaperDensityConfig",
    "count_primitives",
    "edge_map",
    "otsu_threshold",
    "paper_density",
    "radial_line_crossings",
    "row_column_transitions",
    "sobel_magnitude",
    "threshold_from_window",
    "PaperConfig",
    "PaperMethod",
    "looming_eq13",
    "looming_transitions",
    "transition_slant_gain",
    "ellipse_fit_slant",
    "paper_slant_from_directional",
]
