"""Figures of the section 4 experiments (the only experiments module that imports matplotlib)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from ..io import atomic_path
from .approach import ApproachResult, SuiteRow

__all__ = ["plot_looming", "plot_density", "suite_table_markdown"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format=Path(path).suffix.lstrip(".") or "png")
    _plt().close(fig)
    return Path(path)


def _title(res: ApproachResult) -> str:
    rot = f", rotating {res.rotation_deg_per_step:+g} deg/step" if res.rotation_deg_per_step else ""
    return f"{res.texture}: slant {res.slant_deg:g} deg{rot} ({res.method})"


def plot_looming(results: ApproachResult | Sequence[ApproachResult], path: str | Path) -> Path:
    """Calculated against actual looming along the approach (as the paper's figs. 9-14)."""
    plt = _plt()
    results = [results] if isinstance(results, ApproachResult) else list(results)
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    r0 = results[0]
    rng = np.array([f["range_mm"] for f in r0.frames])
    ax.plot(rng, [f["looming_true"] for f in r0.frames], "k-", lw=2, label="actual")
    markers = "os^dv<>"
    for i, res in enumerate(results):
        pts = [(f["range_mm"], f["looming_est"]) for f in res.frames if f["valid"]]
        if pts:
            x, y = zip(*pts)
            med = res.summary.get("median_rel_err")
            lab = f"calculated, {res.method}" + (f" (median err {100 * med:.1f}%)" if med is not None else "")
            ax.plot(x, y, markers[i % len(markers)] + "--", ms=4, lw=0.8, label=lab)
    ax.set_xlabel("range R (mm)")
    ax.set_ylabel("looming L (1/step)")
    ax.invert_xaxis()
    ax.set_title(_title(r0) if len(results) == 1 else _title(r0).rsplit(" (", 1)[0], fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_density(result: ApproachResult, path: str | Path) -> Path:
    """Texture density against range, log-log, with the ``R^2`` law through the first frame (figs. 7-8)."""
    plt = _plt()
    rng = np.array([f["range_mm"] for f in result.frames])
    dens = np.array(result.densities, dtype=float)
    ok = np.isfinite(dens) & (dens > 0)
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    ax.loglog(rng[ok], dens[ok], "o", ms=4, label="measured density")
    if ok.sum() >= 2:
        slope, icpt = np.polyfit(np.log(rng[ok]), np.log(dens[ok]), 1)
        ref = dens[ok][0] * (rng[ok] / rng[ok][0]) ** 2
        ax.loglog(rng[ok], ref, "k--", lw=1, label="R^2 law")
        ax.set_title(f"{result.texture}: density vs range (fitted exponent {slope:.2f})", fontsize=10)
    ax.set_xlabel("range R (mm)")
    ax.set_ylabel("texture density (primitives / px)" if result.method == "paper" else f"density ({result.method})")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _save(fig, path)


def _pct(x: float | None) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:.1f}%"


def _deg(x: float | None) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.1f}"


def suite_table_markdown(rows: Sequence[SuiteRow]) -> str:
    """The suite as a markdown table, one row per texture, case and method."""
    lines = [
        "| texture | slant (deg) | rotation (deg/step) | method | median rel. err | p90 rel. err | slant MAE (deg) | valid |",
        "| --- | ---: | ---: | --- | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(
            f"| {r.texture} | {r.slant_deg:g} | {r.rotation_deg_per_step:+g} | {r.method} | {_pct(r.median_rel_err)} | "
            f"{_pct(r.p90_rel_err)} | {_deg(r.slant_mae_deg)} | {100 * r.valid_fraction:.0f}% |"
        )
    return "\n".join(lines) + "\n"
