"""The figure of ``looming estimate --plot`` (matplotlib is imported only when it is drawn).

Looming above, time to contact below on a logarithmic axis clipped to the
range that matters (near zero looming would stretch it to 1e5 s); invalid
frames leave gaps, never a line across; fixation segments are shaded and
numbered; the looming map's points are drawn faintly; warnings are marked;
with ``--truth`` the truth of each tracked point is drawn as dashed lines.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..core.io import writable_path
from ..core.results import LoomingError
from .records import warning_events

__all__ = ["write_plot", "series_with_gaps", "ttc_axis_limits", "plain_log_labels"]


def series_with_gaps(records: list[dict[str, Any]], key: str = "looming_per_s", point_id: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(t, values)`` of every frame, NaN where the frame (or the map point) has no valid value, so that
    a line plot breaks there; a new fixation segment breaks it too (a NaN between the two)."""
    t, v, seg_prev = [], [], None
    for r in records:
        rec = r if point_id is None else next((p for p in r.get("points") or [] if p["id"] == point_id), None)
        val = rec.get(key) if rec is not None and rec.get("valid") else None
        seg = rec.get("segment") if rec is not None else None
        if seg_prev is not None and seg is not None and seg != seg_prev:
            t.append(r["t_s"])
            v.append(math.nan)
        if seg is not None:
            seg_prev = seg
        t.append(r["t_s"])
        v.append(math.nan if val is None else float(val))
    return np.array(t, dtype=float), np.array(v, dtype=float)


def plain_log_labels(axis: Any, minor: bool | None = None) -> None:
    """Label a log axis with plain numbers (``2``, ``10``, ``1000``, ``0.5``) rather than ``2 x 10^0``:
    easier to read at these scales, and no mathtext to lay out (most of a small figure's drawing time).
    ``minor``: label the 2 and 5 of each decade too (True), never (False), or while the axis spans
    less than about a decade and a half, as matplotlib's own log labels do (None)."""
    from matplotlib.ticker import Formatter, FuncFormatter

    class _Minor(Formatter):
        def __call__(self, x: float, pos: int | None = None) -> str:
            if minor is False:
                return ""
            if minor is None and self.axis is not None:
                lo, hi = sorted(abs(v) for v in self.axis.get_view_interval())
                if lo <= 0 or hi / lo > 30.0:
                    return ""
            text = f"{x:g}"
            return text if text[0] in "25" else ""

    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(_Minor())


def ttc_axis_limits(ttc: np.ndarray, floor: float = 1e-2) -> tuple[float, float] | None:
    """Limits of a log axis for positive times to contact: from below the least to at most 30 times the
    median (far times say only "not coming"), None when there is none."""
    x = ttc[np.isfinite(ttc) & (ttc > 0)]
    if x.size == 0:
        return None
    lo = max(float(x.min()) / 1.5, floor)
    hi = min(float(x.max()) * 1.5, 30.0 * float(np.median(x)))
    return (lo, max(hi, lo * 10.0))


def write_plot(
    path: str | os.PathLike,
    records: list[dict[str, Any]],
    title: str = "",
    truth: Any = None,
    time_unit: str = "s",
    warn_ttc_s: float | None = None,
) -> Path:
    """Looming and time to contact against time, as a PNG.

    Parameters
    ----------
    records : list of dict
        :func:`looming.video.records.frame_record` of each frame.
    truth : looming.video.truth.TruthSequence, optional
        Drawn as dashed lines (record ``i`` is truth frame ``i``).
    time_unit : "s" or "frame"
        ``"frame"`` labels the axes in frames (an image folder without ``--fps``).
    warn_ttc_s : float, optional
        The warning threshold, drawn on the time-to-contact axis.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    per, unit = ("1/s", "s") if time_unit == "s" else ("1/frame", "frames")
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.6), sharex=True)
    map_ids = sorted({p["id"] for r in records for p in r.get("points") or []})
    for pid in map_ids:
        t, L = series_with_gaps(records, point_id=pid)
        a1.plot(t, L, "-", lw=0.7, color="0.65", alpha=0.7, label="map points" if pid == map_ids[0] else None)
        with np.errstate(divide="ignore", invalid="ignore"):
            a2.plot(t, np.where(L > 0, 1.0 / L, np.nan), "-", lw=0.7, color="0.65", alpha=0.7)
    t, L = series_with_gaps(records)
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = np.where(L > 0, 1.0 / L, np.nan)
    a1.plot(t, L, ".-", lw=1.2, ms=3, color="C0", label="primary point")
    a2.plot(t, ttc, ".-", lw=1.2, ms=3, color="C1", label="primary point")
    if truth is not None:
        idx = np.array([r["index"] for r in records], dtype=int)
        ok = (idx >= 0) & (idx < truth.n_frames)
        tt = np.array([r["t_s"] for r in records], dtype=float)[ok]
        scale = 1.0 / truth.fps if time_unit == "frame" else 1.0  # truth is per second
        for k, p in enumerate(truth.points):
            Lt = p.looming_per_s[idx[ok]] * scale
            a1.plot(tt, Lt, "--", lw=1.0, color="k", alpha=0.8, label="truth" if k == 0 else None)
            with np.errstate(divide="ignore", invalid="ignore"):
                a2.plot(tt, np.where(Lt > 0, 1.0 / Lt, np.nan), "--", lw=1.0, color="k", alpha=0.8, label="truth" if k == 0 else None)
    a1.axhline(0, color="0.6", lw=0.8)
    a1.set_ylabel(f"looming L ({per})")
    # fixation segments of the primary point: shaded alternately and numbered
    segs = [(r["t_s"], r.get("segment", 0)) for r in records]
    starts = [i for i in range(len(segs)) if i == 0 or segs[i][1] != segs[i - 1][1]]
    if len(starts) > 1:
        for j, i in enumerate(starts):
            t0 = segs[i][0]
            t1 = segs[starts[j + 1]][0] if j + 1 < len(starts) else segs[-1][0]
            for ax in (a1, a2):
                if j % 2:
                    ax.axvspan(t0, t1, color="0.92", zorder=0)
                ax.axvline(t0, color="0.5", lw=0.6, ls=":")
            a1.text(t0, 1.0, f" seg {segs[i][1]}", transform=a1.get_xaxis_transform(), fontsize=7, va="top", color="0.35")
    valid_L = L[np.isfinite(L)]
    if valid_L.size:
        lo, hi = np.percentile(valid_L, [1, 99])
        pad = 0.15 * max(hi - lo, 1e-3)
        a1.set_ylim(min(lo - pad, 0.0 - pad), hi + pad)
    evs = warning_events(records) if warn_ttc_s is not None else []
    marks = [e["ttc_s"] for e in evs if e["ttc_s"] is not None] + ([warn_ttc_s] if warn_ttc_s is not None else [])
    lim = ttc_axis_limits(np.concatenate([ttc, np.array(marks, dtype=float)]) if marks else ttc)
    a2.set_yscale("log")
    plain_log_labels(a2.yaxis, minor=True)
    if lim is not None:
        a2.set_ylim(*lim)
    if warn_ttc_s is not None:
        a2.axhline(warn_ttc_s, color="tab:red", lw=0.8, ls="--", label=f"warning under {warn_ttc_s:g} {unit}")
        for e in evs:
            if e["ttc_s"] is not None:
                a2.plot([e["t_s"]], [e["ttc_s"]], "v", color="tab:red", ms=6, label="warning" if e is evs[0] else None)
    a2.set_ylabel(f"time to contact 1/L ({unit}, log)")
    a2.set_xlabel("time (s)" if time_unit == "s" else "frame")
    a1.legend(loc="upper left", fontsize=7)
    a2.legend(loc="upper left", fontsize=7)
    if title:
        a1.set_title(title)
    fig.tight_layout()
    p = writable_path(path, "plot")
    try:
        fig.savefig(p, dpi=100)
    except OSError as exc:
        raise LoomingError(f"cannot write plot {p}: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return p
