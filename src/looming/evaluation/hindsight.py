"""The best fixed threshold in hindsight for the paper's method: an upper bound, never a method.

The paper sets its Sobel threshold by hand ("weak and spurious texture lines
are removed by a threshold").  :func:`best_fixed_threshold` tries every
threshold of a grid on one rendered approach and keeps the one whose median
relative error *against the ground truth* is lowest.  Because it reads the
truth it is not something a camera could do: it bounds from above what any
fixed threshold could give on that approach (texture, slant, camera), and its
rows are labelled ``(hindsight)``.  The experimenter's rules that read only
the first frame are options of the method (``threshold_rule``;
:mod:`looming.paper.density`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from typing import Any, Sequence

from ..core.methods import parse_method_spec
from ..core.results import LoomingError
from .approach import ApproachResult, run_approach

__all__ = ["HINDSIGHT_THRESHOLDS", "HINDSIGHT_LABEL", "HindsightResult", "fixed_threshold_spec", "best_fixed_threshold"]

#: The grid of fixed thresholds tried (Sobel magnitude on the 0..1 grey scale; 0.15 is the paper's default).
HINDSIGHT_THRESHOLDS = (0.04, 0.06, 0.08, 0.1, 0.125, 0.15, 0.175, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5)
#: Appended to the method label of a hindsight row.
HINDSIGHT_LABEL = "(hindsight)"

_RULE_OPTIONS = ("threshold", "threshold_rule", "threshold_percentile")


def _format_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return v
    if isinstance(v, float):
        return f"{v:g}"
    return json.dumps(v)


def fixed_threshold_spec(method: str, threshold: float) -> str:
    """The paper method ``method`` (a spec with options) with its threshold fixed at ``threshold``.

    Every option but the threshold's is kept: ``fixed_threshold_spec("paper:count=transitions:threshold_rule=otsu", 0.2)``
    is ``"paper:count=transitions:threshold=0.2"``.
    """
    name, options = parse_method_spec(method)
    if name != "paper":
        raise LoomingError(f"a hindsight threshold needs the paper's method, got {method!r}")
    if not (isinstance(threshold, (int, float)) and math.isfinite(threshold) and threshold > 0):
        raise LoomingError(f"threshold must be positive, got {threshold!r}")
    kept = {k: v for k, v in options.items() if k not in _RULE_OPTIONS}
    return ":".join([name, *(f"{k}={_format_value(v)}" for k, v in kept.items()), f"threshold={float(threshold):g}"])


@dataclass(frozen=True)
class HindsightResult:
    """The best threshold of the grid, its approach (method labelled ``... (hindsight)``),
    and ``(threshold, median relative error or None)`` for every threshold tried."""

    threshold: float
    result: ApproachResult
    tried: list[tuple[float, float | None]]


def best_fixed_threshold(
    scene: Any,
    method: str = "paper",
    thresholds: Sequence[float] = HINDSIGHT_THRESHOLDS,
    slant_rate: str = "external",
) -> HindsightResult:
    """The fixed threshold of ``thresholds`` with the lowest median relative error on ``scene``.

    Parameters
    ----------
    scene : ApproachScene or RenderedScene
        The approach (render it once, :meth:`ApproachScene.rendered`, when it is reused).
    method : str
        A spec of the paper's method; its other options (count reading,
        averaging, ...) are kept and its threshold rule is replaced by each
        fixed threshold in turn (:func:`fixed_threshold_spec`).
    thresholds : sequence of float
        The grid (at least one, each positive).
    slant_rate : {"external", "image"}
        As :func:`looming.evaluation.run_approach`.

    Notes
    -----
    This reads the ground truth to choose: an upper bound, not a method.  A
    threshold with no valid estimate ranks last; ties go to the first in the grid.
    """
    grid = [float(t) for t in thresholds]
    if not grid:
        raise LoomingError("need at least one threshold to choose from")
    best: tuple[float, float, ApproachResult] | None = None
    tried: list[tuple[float, float | None]] = []
    for t in grid:
        res = run_approach(scene, fixed_threshold_spec(method, t), slant_rate=slant_rate)
        med = res.summary["median_rel_err"]
        tried.append((t, med))
        key = math.inf if med is None else float(med)
        if best is None or key < best[0]:
            best = (key, t, res)
    assert best is not None
    _, t, res = best
    return HindsightResult(t, replace(res, method=f"{fixed_threshold_spec(method, t)} {HINDSIGHT_LABEL}"), tried)
