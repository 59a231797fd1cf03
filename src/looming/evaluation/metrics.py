"""Scores of estimated against true looming: one implementation for the experiments, the bench and real footage.

* relative error ``|L_est - L_true| / |L_true|`` of the looming at a frame;
* the motion-in-depth error of the TSTTC benchmark, ``|ln m_est - ln m_true|``
  (x 1e4), ``m`` the per-frame linear magnification: independent of how a
  method turns scale into looming;
* medians and percentiles over the valid frames, and the valid fraction;
* the paper's presentation, "every three data points have been averaged into
  one" (section 4): :func:`block_average_frames`.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..core.results import finite_or_none

__all__ = [
    "relative_error",
    "mid_error_1e4",
    "median_or_none",
    "percentile_or_none",
    "summarize_approach_frames",
    "block_average_frames",
    "summarize_bench_records",
]


def relative_error(estimate: float, truth: float) -> float:
    """``|estimate - truth| / |truth|`` (NaN when either is not finite or the truth is 0)."""
    if not (math.isfinite(estimate) and math.isfinite(truth)) or truth == 0:
        return math.nan
    return abs(estimate - truth) / abs(truth)


def mid_error_1e4(log_scale_est: float, log_scale_true: float) -> float:
    """Motion-in-depth error ``|ln m_est - ln m_true| x 1e4`` (NaN when either is not finite)."""
    if not (math.isfinite(log_scale_est) and math.isfinite(log_scale_true)):
        return math.nan
    return abs(log_scale_est - log_scale_true) * 1e4


def _finite(values: Sequence[float | None]) -> np.ndarray:
    a = np.array([v for v in values if v is not None], dtype=float)
    return a[np.isfinite(a)]


def median_or_none(values: Sequence[float | None]) -> float | None:
    """Median of the finite values (None when there are none)."""
    a = _finite(values)
    return finite_or_none(np.median(a)) if a.size else None


def percentile_or_none(values: Sequence[float | None], q: float) -> float | None:
    a = _finite(values)
    return finite_or_none(np.percentile(a, q)) if a.size else None


def summarize_approach_frames(frames: Sequence[dict[str, Any]]) -> dict[str, float | None]:
    """``median_rel_err``, ``p90_rel_err``, ``slant_mae_deg``, ``valid_fraction`` of scored approach frames."""
    valid = [f for f in frames if f["valid"]]
    rel = [relative_error(f["looming_est"], f["looming_true"]) for f in valid if f["looming_true"]]
    sl = [abs(f["slant_est_deg"] - f["slant_true_deg"]) for f in valid if f["slant_est_deg"] is not None]
    a = _finite(sl)
    return {
        "median_rel_err": median_or_none(rel),
        "p90_rel_err": percentile_or_none(rel, 90),
        "slant_mae_deg": finite_or_none(np.mean(a)) if a.size else None,
        "valid_fraction": float(len(valid) / len(frames)) if frames else 0.0,
    }


def block_average_frames(frames: Sequence[dict[str, Any]], n: int = 3) -> list[dict[str, Any]]:
    """Every ``n`` consecutive valid frames averaged into one, as the paper presents its results.

    ``frames`` are scored approach frames (``range_mm``, ``looming_true``,
    ``looming_est``, ``valid``; :func:`looming.evaluation.run_approach`).  Runs
    of valid frames are cut into blocks of ``n`` in frame order (an invalid frame
    ends a block; a short last block is dropped); each block becomes one valid
    frame whose range, true and estimated looming are the block's means (the
    estimate is compared with the truth over the same frames, so averaging adds
    no lag).  Feed the method's raw estimates (``average=1``).
    """
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    out: list[dict[str, Any]] = []
    block: list[dict[str, Any]] = []
    for f in list(frames) + [{"valid": False}]:
        if f["valid"] and f["looming_est"] is not None:
            block.append(f)
            if len(block) < n:
                continue
        if len(block) == n:
            out.append({
                "range_mm": float(np.mean([b["range_mm"] for b in block])),
                "looming_true": float(np.mean([b["looming_true"] for b in block])),
                "looming_est": float(np.mean([b["looming_est"] for b in block])),
                "slant_true_deg": float(np.mean([b["slant_true_deg"] for b in block])),
                "slant_est_deg": None if any(b["slant_est_deg"] is None for b in block) else float(np.mean([b["slant_est_deg"] for b in block])),
                "valid": True,
                "reason": "",
            })
        block = []
    return out


def summarize_bench_records(recs: list[dict[str, Any]]) -> dict[str, Any]:
    """``median_rel_err``, ``mid_err_1e4``, ``valid_fraction``, ``ms_per_frame``, ``n_frames`` of bench records."""
    scored = [r for r in recs if r["scored"]]
    valid = [r for r in scored if r["valid"]]
    return {
        "median_rel_err": median_or_none([r["rel_err"] for r in valid]),
        "mid_err_1e4": median_or_none([r["mid_err_1e4"] for r in valid]),
        "valid_fraction": float(len(valid) / len(scored)) if scored else 0.0,
        "ms_per_frame": median_or_none([r["ms"] for r in scored]),
        "n_frames": len(scored),
    }
