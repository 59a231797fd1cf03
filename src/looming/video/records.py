"""The per-frame record of ``looming estimate`` (CSV row and JSON object) and its summary."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..core.results import LoomingEstimate, finite_or_none

__all__ = ["CSV_FIELDS", "frame_record", "summarize_records", "result_document"]

CSV_FIELDS = ("index", "t_s", "looming_per_s", "ttc_s", "slant_deg", "fixation_x", "fixation_y", "valid", "reason")


def frame_record(index: int, estimate: LoomingEstimate) -> dict[str, Any]:
    """The JSON record of one frame (non-finite numbers become None)."""
    fx = estimate.extras.get("fixation_xy")
    return {
        "index": int(index),
        "t_s": float(estimate.t_s),
        "looming_per_s": finite_or_none(estimate.looming_per_s) if estimate.valid else None,
        "ttc_s": finite_or_none(estimate.ttc_s),
        "slant_deg": finite_or_none(math.degrees(estimate.slant_rad)) if math.isfinite(estimate.slant_rad) else None,
        "fixation_xy": [round(float(fx[0]), 3), round(float(fx[1]), 3)] if fx is not None else None,
        "valid": bool(estimate.valid),
        "reason": estimate.reason,
    }


def summarize_records(records: list[dict[str, Any]]) -> dict[str, Any]:
    """``{"frames", "valid_fraction", "median_looming_per_s"}`` of the frame records."""
    n = len(records)
    vals = [r["looming_per_s"] for r in records if r["valid"] and r["looming_per_s"] is not None]
    return {
        "frames": n,
        "valid_fraction": (len(vals) / n) if n else 0.0,
        "median_looming_per_s": float(np.median(vals)) if vals else None,
    }



def result_document(records: list[dict[str, Any]], meta: dict[str, Any] | None = None) -> dict[str, Any]:
    return {"frames": records, "summary": {**summarize_records(records), **(meta or {})}}


