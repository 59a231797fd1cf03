"""Scores of estimated against true looming: one implementation for the experiments, the bench and real footage.

* relative error ``|L_est - L_true| / |L_true|`` of the looming at a frame;
* the motion-in-depth error of the TSTTC benchmark, ``|ln m_est - ln m_true|``
  (x 1e4), ``m`` the per-frame linear magnification: independent of how a
  method turns scale into looming;
* medians and percentiles over the valid frames, and the valid fraction;
* the TSTTC benchmark's scores of a time to contact (:func:`tsttc_frame_errors`,
  :func:`tsttc_scores`): ``T = 1/L`` (signed: negative when receding), clipped
  to +-20 s (:data:`TSTTC_CLIP_S`; ``L = 0`` reads +20 s); its motion in depth
  ``s = T / (T + 0.1 s)`` (:data:`TSTTC_DT_S`), MiD = mean of
  ``1e4 |ln s_est - ln s_true|`` and RTE = mean of
  ``|T_est - T_true| / |T_true|``, over every scored frame and per bucket of the
  true ``T`` (:data:`TSTTC_BUCKETS`);
* the stated uncertainty: :func:`within_2sigma`, the share of frames whose truth
  lies within the estimate +- twice its stated standard error;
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
    "TSTTC_CLIP_S",
    "TSTTC_DT_S",
    "TSTTC_BUCKETS",
    "mean_or_none",
    "tsttc_ttc",
    "tsttc_log_scale",
    "tsttc_frame_errors",
    "tsttc_scores",
    "tsttc_bucket_of",
    "within_2sigma",
    "within_2sigma_hits",
]

#: TSTTC clips every time to contact (estimated and true) to +- this many seconds
TSTTC_CLIP_S = 20.0
#: TSTTC's frame interval (10 Hz) in its motion in depth ``s = T / (T + dt)``
TSTTC_DT_S = 0.1
#: the buckets of the *true* (clipped) time to contact, in seconds: ``(label, lo, hi)``; a frame is in
#: ``-20..0`` when ``-20 <= T < 0``, ``0..3`` when ``0 < T < 3``, ``3..6`` when ``3 <= T < 6``,
#: ``6..20`` when ``6 <= T <= 20``: every clipped ``T`` (never 0) is in exactly one
TSTTC_BUCKETS: tuple[tuple[str, float, float], ...] = (("-20..0", -20.0, 0.0), ("0..3", 0.0, 3.0), ("3..6", 3.0, 6.0), ("6..20", 6.0, 20.0))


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


def mean_or_none(values: Sequence[float | None]) -> float | None:
    """Mean of the finite values (None when there are none)."""
    a = _finite(values)
    return finite_or_none(np.mean(a)) if a.size else None


def tsttc_ttc(looming_per_s: np.ndarray | Sequence[float] | float) -> np.ndarray:
    """TSTTC's time to contact ``T = 1/L`` (s), signed, clipped to +-:data:`TSTTC_CLIP_S`
    (``L = 0`` gives +20 s; NaN stays NaN)."""
    L = np.atleast_1d(np.asarray(looming_per_s, dtype=float))
    with np.errstate(divide="ignore"):
        T = np.where(L == 0.0, TSTTC_CLIP_S, 1.0 / L)
    return np.clip(T, -TSTTC_CLIP_S, TSTTC_CLIP_S)


def tsttc_log_scale(ttc_s: np.ndarray | Sequence[float] | float) -> np.ndarray:
    """``ln s``, ``s = T / (T + 0.1 s)`` (TSTTC's motion in depth over one 10 Hz frame); NaN where
    ``s <= 0`` (``-0.1 s <= T < 0``: receding faster than 10/s, no scale ratio)."""
    T = np.atleast_1d(np.asarray(ttc_s, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore"):
        s = T / (T + TSTTC_DT_S)
        return np.where(np.isfinite(s) & (s > 0), np.log(np.where(s > 0, s, 1.0)), np.nan)


def tsttc_frame_errors(est_looming_per_s: np.ndarray | Sequence[float], true_looming_per_s: np.ndarray | Sequence[float]) -> dict[str, np.ndarray]:
    """TSTTC's per-frame errors over the scored frames (finite estimate and truth).

    Returns ``mid`` (``1e4 |ln s_est - ln s_true|``, NaN where ``s_est`` or ``s_true`` is
    not positive), ``rte`` (``|T_est - T_true| / |T_true|``) and ``ttc_true_s`` (the clipped
    true ``T``, for the buckets), one entry per scored frame.
    """
    e = np.asarray(est_looming_per_s, dtype=float).ravel()
    t = np.asarray(true_looming_per_s, dtype=float).ravel()
    if e.shape != t.shape:
        raise ValueError(f"estimate and truth differ in length ({e.size} and {t.size})")
    ok = np.isfinite(e) & np.isfinite(t)
    Te, Tt = tsttc_ttc(e[ok]), tsttc_ttc(t[ok])
    return {
        "mid": 1e4 * np.abs(tsttc_log_scale(Te) - tsttc_log_scale(Tt)),
        "rte": np.abs(Te - Tt) / np.abs(Tt),
        "ttc_true_s": Tt,
    }


def tsttc_bucket_of(ttc_true_s: np.ndarray) -> list[np.ndarray]:
    """A mask per bucket of :data:`TSTTC_BUCKETS` over clipped true times to contact."""
    T = np.asarray(ttc_true_s, dtype=float)
    # lower ends inclusive (0 exclusive: T is never 0), upper ends exclusive (the clip, 20 s, inclusive)
    return [((T > lo) if lo == 0.0 else (T >= lo)) & ((T <= hi) if hi >= TSTTC_CLIP_S else (T < hi)) for _, lo, hi in TSTTC_BUCKETS]


def tsttc_scores(mid: np.ndarray, rte: np.ndarray, ttc_true_s: np.ndarray) -> dict[str, Any]:
    """TSTTC's MiD (mean, x 1e4) and RTE (mean) over the frames of :func:`tsttc_frame_errors`
    (pooled over any number of series), overall and per bucket of the true time to contact.

    Returns ``tsttc_mid_1e4``, ``tsttc_rte``, ``tsttc_frames`` (frames scored),
    ``tsttc_mid_undefined`` (frames left out of MiD, :func:`tsttc_log_scale`) and
    ``tsttc_buckets``: ``{label: {"frames", "mid_1e4", "rte"}}``.  None where no frame counts.
    """
    mid, rte, T = (np.asarray(a, dtype=float).ravel() for a in (mid, rte, ttc_true_s))
    buckets = {
        label: {"frames": int(m.sum()), "mid_1e4": mean_or_none(mid[m]), "rte": mean_or_none(rte[m])}
        for (label, _, _), m in zip(TSTTC_BUCKETS, tsttc_bucket_of(T))
    }
    return {
        "tsttc_mid_1e4": mean_or_none(mid),
        "tsttc_rte": mean_or_none(rte),
        "tsttc_frames": int(T.size),
        "tsttc_mid_undefined": int(np.sum(~np.isfinite(mid))),
        "tsttc_buckets": buckets,
    }


def within_2sigma_hits(est_looming_per_s: np.ndarray | Sequence[float], std_per_s: np.ndarray | Sequence[float] | None,
                       true_looming_per_s: np.ndarray | Sequence[float]) -> np.ndarray:
    """Per frame that counts (finite estimate, truth and stated standard error), whether the truth lies
    within ``estimate +- 2 std``; empty when the method states no sigma (``std_per_s`` None or NaN)."""
    e = np.asarray(est_looming_per_s, dtype=float).ravel()
    t = np.asarray(true_looming_per_s, dtype=float).ravel()
    if std_per_s is None:
        return np.zeros(0, dtype=bool)
    sd = np.asarray(std_per_s, dtype=float).ravel()
    if not (e.shape == t.shape == sd.shape):
        raise ValueError(f"estimate, std and truth differ in length ({e.size}, {sd.size} and {t.size})")
    ok = np.isfinite(e) & np.isfinite(t) & np.isfinite(sd) & (sd >= 0)
    return np.abs(t[ok] - e[ok]) <= 2.0 * sd[ok]


def within_2sigma(est_looming_per_s: np.ndarray | Sequence[float], std_per_s: np.ndarray | Sequence[float] | None,
                  true_looming_per_s: np.ndarray | Sequence[float]) -> tuple[float | None, int]:
    """The share of valid frames whose truth lies within ``estimate +- 2 std``, and how many frames count
    (:func:`within_2sigma_hits`); ``(None, 0)`` when none counts (the method states no sigma)."""
    hits = within_2sigma_hits(est_looming_per_s, std_per_s, true_looming_per_s)
    return (float(hits.mean()), int(hits.size)) if hits.size else (None, 0)
