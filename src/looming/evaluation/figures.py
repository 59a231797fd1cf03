"""Figures of the evaluation: the section 4 experiments (figs. 7-14) and the bench (the only evaluation module that imports matplotlib, and only when a figure is drawn)."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from ..core.io import atomic_path
from ..video.plots import plain_log_labels
from .approach import ApproachResult
from .reports import format_percent

if TYPE_CHECKING:  # pragma: no cover
    from .bench import BenchRow

__all__ = [
    "plot_looming",
    "plot_density",
    "plot_bench",
    "suite_figures",
    "plot_robust_vs_paper",
    "plot_free_camera_series",
    "plot_real_points",
    "plot_real_sequences",
    "plot_real_summary",
]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path, tight: bool = True) -> Path:
    """Write ``fig`` atomically to ``path`` (format from the suffix) and close it."""
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight" if tight else None, format=Path(path).suffix.lstrip(".") or "png")
    finally:
        _plt().close(fig)
    return Path(path)


def _title(res: ApproachResult) -> str:
    rot = f", rotating {res.rotation_deg_per_step:+g} deg/step" if res.rotation_deg_per_step else ""
    return f"{res.texture}: slant {res.slant_deg:g} deg{rot} ({res.method})"


def plot_looming(
    results: ApproachResult | Sequence[ApproachResult], path: str | Path,
    labels: Sequence[str] | None = None, title: str | None = None,
) -> Path:
    """Calculated against actual looming along the approach (as the paper's figs. 9-14).

    ``labels`` name the results in the legend (default: their method specs); ``title`` replaces the default title.
    """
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
            name = labels[i] if labels is not None else res.method
            lab = f"calculated, {name}" + (f" (median err {format_percent(med, 1, unit='%')})" if med is not None else "")
            ax.plot(x, y, markers[i % len(markers)] + "--", ms=4, lw=0.8, label=lab)
    ax.set_xlabel("range R (mm)")
    ax.set_ylabel("looming L (1/step)")
    ax.invert_xaxis()
    ax.set_title(title or (_title(r0) if len(results) == 1 else _title(r0).rsplit(" (", 1)[0]), fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_density(result: ApproachResult, path: str | Path, title: str | None = None) -> Path:
    """Texture density against range, log-log, with its law through the first frame (figs. 7-8):
    ``R^2`` for a count of primitives, ``R`` for transitions per unit length (``result.density_power``)."""
    plt = _plt()
    rng = np.array([f["range_mm"] for f in result.frames])
    dens = np.array(result.densities, dtype=float)
    ok = np.isfinite(dens) & (dens > 0)
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    ax.loglog(rng[ok], dens[ok], "o", ms=4, label="measured density")
    if ok.sum() >= 2:
        slope, icpt = np.polyfit(np.log(rng[ok]), np.log(dens[ok]), 1)
        pw = result.density_power
        ref = dens[ok][0] * (rng[ok] / rng[ok][0]) ** pw
        ax.loglog(rng[ok], ref, "k--", lw=1, label="R law" if pw == 1 else f"R^{pw:g} law")
        ax.set_title(title or f"{result.texture}: density vs range (fitted exponent {slope:.2f}, law {pw:g})", fontsize=10)
    ax.set_xlabel("range R (mm)")
    if result.method == "paper":
        ax.set_ylabel("texture density (primitives / px)")
    elif result.method.startswith("paper:"):
        ylab = "transitions / px of row and column" if result.density_power == 1 else "texture density (primitives / px)"
        ax.set_ylabel(f"{ylab}\n({result.method})", fontsize=8)
    else:
        ax.set_ylabel(f"density ({result.method})")
    plain_log_labels(ax.xaxis)
    plain_log_labels(ax.yaxis)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_bench(rows: Sequence["BenchRow"], path: str | os.PathLike[str]) -> Path:
    """Median relative error against ms per frame, one panel per condition, written atomically to ``path`` (PNG)."""
    plt = _plt()
    path = Path(path)
    conds = list(dict.fromkeys(r.condition for r in rows))
    methods = list(dict.fromkeys(r.method for r in rows))
    colours = {m: plt.get_cmap("tab10")(i % 10) for i, m in enumerate(methods)}
    ncol = min(3, len(conds))
    nrow = int(math.ceil(len(conds) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.4 * nrow), squeeze=False, sharex=True)
    for ax, cond in zip(axes.flat, conds):
        none_valid = []
        for r in rows:
            if r.condition != cond:
                continue
            if r.median_rel_err is None or r.ms_per_frame is None:
                none_valid.append(r.method)
                continue
            ax.scatter(r.ms_per_frame, max(r.median_rel_err, 1e-4) * 100, color=colours[r.method], s=20 + 60 * r.valid_fraction, edgecolor="k", linewidth=0.5, label=r.method)
            if r.valid_fraction < 0.95:
                ax.annotate(f"{r.valid_fraction:.0%} valid", (r.ms_per_frame, max(r.median_rel_err, 1e-4) * 100), fontsize=7, xytext=(4, 3), textcoords="offset points")
        if none_valid:
            ax.text(0.02, 0.02, "no valid estimate: " + ", ".join(none_valid), transform=ax.transAxes, fontsize=7, va="bottom")
        ax.set_xscale("log")
        ax.set_yscale("log")
        plain_log_labels(ax.xaxis, minor=False)
        plain_log_labels(ax.yaxis)
        ax.tick_params(labelbottom=True)
        ax.set_title(cond)
        ax.set_xlabel("ms per frame (200 x 200 window)")
        ax.set_ylabel("median relative error (%)")
        ax.grid(True, which="both", alpha=0.3)
    for ax in list(axes.flat)[len(conds):]:
        ax.axis("off")
    handles = [plt.Line2D([], [], marker="o", linestyle="", color=colours[m], markeredgecolor="k", label=m) for m in methods]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(methods), 6), frameon=False)
    # a fixed layout (tight_layout measures every log-axis tick label: seconds per figure)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.1 + 0.04 / nrow, top=0.94, wspace=0.28, hspace=0.42)
    return _save(fig, path, tight=False)


def suite_figures(results: Sequence[ApproachResult], out: str | Path) -> list[Path]:
    """One looming figure per texture and case (all methods overlaid), one density figure per texture,
    into ``out/figures/``."""
    out = Path(out)
    groups: dict[tuple, list] = {}
    for r in results:
        groups.setdefault((r.texture, r.slant_deg, r.rotation_deg_per_step), []).append(r)
    paths = []
    for (tex, slant, rot), rs in groups.items():
        tag = f"{tex}_slant{slant:g}" + (f"_rot{rot:+g}" if rot else "")
        paths.append(plot_looming(rs, out / "figures" / f"looming_{tag}.png"))
        if slant == 0 and not rot:
            paper = [r for r in rs if r.method == "paper"] or rs
            paths.append(plot_density(paper[0], out / "figures" / f"density_{tex}.png"))
            # every other variant of the paper's method: its own density figure
            for r in rs:
                if r.method.startswith("paper:"):
                    paths.append(plot_density(r, out / "figures" / f"density_{tex}_{_file_tag(r.method)}.png"))
    return paths


def _file_tag(method: str) -> str:
    """A method spec as a file-name fragment: ``paper:count=transitions`` -> ``paper_count-transitions``."""
    import re

    return re.sub(r"[^A-Za-z0-9.+-]+", "_", method.replace("=", "-")).strip("_")


def plot_robust_vs_paper(path: str | Path, texture: str = "gravel", slant_deg: float = 45.0) -> Path:
    """Looming of both methods against the truth on one approach, and the log-polar radial
    spectrum of the fixated window at three ranges (it shifts by the log of the range ratio)."""
    from ..core.estimator import LoomingEstimator
    from ..core.geometry import plane_from_slant_tilt
    from ..robust.spectrum import window_spectrum
    from ..synthetic.render import render_plane
    from ..synthetic.scenes import ApproachScene
    from ..synthetic.textures import load_texture

    plt = _plt()
    scene = ApproachScene(texture, slant_deg=slant_deg)
    frames = list(scene.frames())
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    ax = axes[0]
    ranges = [f.range_mm for f in frames]
    ax.plot(ranges, [f.looming_true_per_s for f in frames], "k-", label="truth")
    for m, style in (("paper", "C3o--"), ("robust", "C0s-")):
        est = LoomingEstimator(scene.camera, scene.window_px, method=m)
        vals = [est.update(f.image, f.t_s, slant_rate_rad_s=f.slant_rate_rad_s) for f in frames]
        ax.plot(ranges, [v.looming_per_s if v.valid else np.nan for v in vals], style, ms=3, label=m)
    ax.set_xlim(max(ranges) + 10, min(ranges) - 10)
    ax.set_ylim(0, 0.1)
    ax.set_xlabel("range (mm)")
    ax.set_ylabel("looming (1/s)")
    ax.set_title(f"{texture}, slant {slant_deg:g} deg, causal estimates")
    ax.legend()
    ax = axes[1]
    blobs = load_texture("blobs")
    cam = scene.camera
    for r_mm in (1000.0, 700.0, 400.0):
        img = render_plane(cam, blobs, plane_from_slant_tilt(r_mm), roi=(100, 100, cam.width - 100, cam.height - 100))
        sp = window_spectrum(img, cam.principal_point, scene.window_px)
        g = sp.grid
        ax.plot(g.u - np.log(scene.window_px), np.log(sp.power.mean(axis=0)), label=f"R = {r_mm:.0f} mm")
    ax.set_xlabel("ln(spatial frequency, cycles/px)")
    ax.set_ylabel("ln power (mean over directions)")
    ax.set_title("blobs: the spectrum moves by ln(R1/R2)")
    ax.legend()
    fig.tight_layout()
    return _save(fig, path)


def plot_free_camera_series(path: str | Path, series: dict, title: str) -> Path:
    """Estimates of the three free-camera runs against the truth over time
    (:func:`looming.evaluation.free_camera.run_free_camera`)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(series["t_s"], series["truth"], "k-", lw=1.5, label="ground truth")
    labels = {"virtual": "tracked + virtual fixation", "plain": "tracked, window off the axis", "centred": "perfect gimbal"}
    for name, style in (("virtual", "o-"), ("plain", "s--"), ("centred", "^:")):
        ax.plot(series["t_s"], series[name], style, ms=3.5, lw=1, label=labels[name])
    ax.set_xlabel("time (s; 20 mm per frame)")
    ax.set_ylabel("looming L (1/s)")
    ax.set_title(title, fontsize=10)
    ax.legend()
    fig.tight_layout()
    return _save(fig, path)


_REFERENCE_MODE = "reference"  # the mode of the truth-causal rows (looming.evaluation.real.REFERENCE_MODE)


def _real_colours(plt, methods: Sequence[str]) -> dict[str, tuple]:
    """One colour per method, the same in every panel (tab10 without its grey)."""
    cmap = plt.get_cmap("tab10")
    idx = [i for i in range(10) if i != 7]
    return {m: cmap(idx[i % len(idx)]) for i, m in enumerate(methods)}


def _is_default(method: str) -> bool:
    from ..core.methods import DEFAULT_METHOD, parse_method_spec

    try:
        return parse_method_spec(method)[0] == DEFAULT_METHOD
    except ValueError:
        return False


def _arr(v) -> np.ndarray:
    return np.array([np.nan if x is None else x for x in v], dtype=float) if v is not None else np.zeros(0)


def _draw_real_axis(ax, items: list[tuple[str, dict]], ref: dict | None, colours: dict) -> None:
    """The truth, the truth-causal reference (dashed) and every method's estimate over time on one axis;
    the default method with its +- 2 sigma band where it states a sigma."""
    s0 = items[0][1] if items else ref
    t = _arr(s0["t_s"])
    truth = _arr(s0["truth"])
    ax.plot(t, truth, "k-", lw=2.2, label="truth", zorder=5)
    if ref is not None:
        ax.plot(t, _arr(ref["estimate"]), ls="--", color="0.35", lw=1.4, label="truth-causal (reference)", zorder=6)
    for method, s in items:
        est = _arr(s["estimate"])
        c = colours.get(method)
        default = _is_default(method)
        if default and s.get("std") is not None:
            sd = _arr(s["std"])
            ok = np.isfinite(est) & np.isfinite(sd)
            if ok.any():
                ax.fill_between(t, np.where(ok, est - 2 * sd, np.nan), np.where(ok, est + 2 * sd, np.nan), color=c, alpha=0.22, lw=0,
                                label=f"{method} \u00b1 2\u03c3", zorder=2)
        ax.plot(t, est, "-", color=c, lw=1.6 if default else 0.9, label=method, zorder=4 if default else 3)  # NaN gaps stay empty
    ax.axhline(0.0, color="0.7", lw=0.8, zorder=1)
    fin = truth[np.isfinite(truth)]
    lo, hi = (float(fin.min()), float(fin.max())) if fin.size else (0.0, 0.1)
    span = max(hi - lo, 0.05)
    ax.set_ylim(min(lo, 0.0) - 0.5 * span, max(hi, 0.0) + 0.8 * span)  # estimates far off the truth leave the axis
    ax.grid(alpha=0.3)


def _split_series(series: dict) -> tuple[dict, dict, list[str]]:
    """``(sequence, method, point, mode)`` -> series into the methods' groups ``(seq, point, mode) -> [(method, s)]``,
    the references ``(seq, point) -> s`` and the methods in order."""
    groups: dict[tuple, list] = {}
    refs: dict[tuple, dict] = {}
    methods: list[str] = []
    for (seq, method, point, mode), s in series.items():
        if mode == _REFERENCE_MODE:
            refs[(seq, point)] = s
            continue
        groups.setdefault((seq, point, mode), []).append((method, s))
        if method not in methods:
            methods.append(method)
    return groups, refs, methods


def plot_real_points(series: dict, out: str | Path) -> list[Path]:
    """One figure per (sequence, point, mode): every method's estimate, the truth and the truth-causal
    reference (dashed, when in ``series``) against time; the default method with its +- 2 sigma band
    where it states a sigma.

    ``series`` maps ``(sequence, method, point, mode)`` to ``{"t_s", "truth", "estimate"[, "std"]}``
    (:func:`looming.evaluation.real.evaluate` with ``keep_series``; the reference's mode is ``reference``).
    """
    plt = _plt()
    groups, refs, methods = _split_series(series)
    colours = _real_colours(plt, methods)
    paths = []
    for (seq, point, mode), items in groups.items():
        fig, ax = plt.subplots(figsize=(7.5, 4.0))
        _draw_real_axis(ax, items, refs.get((seq, point)), colours)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("looming L (1/s)")
        ax.set_title(f"{seq}, point {point} ({mode} track; estimates beyond the axis clipped)", fontsize=10)
        ax.legend(fontsize=7, ncol=2)
        paths.append(_save(fig, Path(out) / f"{seq}_point{point}_{mode}.png"))
    return paths


def plot_real_sequences(series: dict, out: str | Path, result: dict | None = None) -> list[Path]:
    """One figure per sequence, ``out/<sequence>_all_points.png``: a panel per point (rows) and mode
    (columns), each with every method's estimate, the truth and the truth-causal reference (dashed)
    against time; the default method with its +- 2 sigma band where it states a sigma.

    ``series`` as for :func:`plot_real_points`; ``result`` (:func:`looming.evaluation.real.evaluate`'s)
    adds each sequence's window to its title.
    """
    plt = _plt()
    groups, refs, methods = _split_series(series)
    colours = _real_colours(plt, methods)
    windows = {q["sequence"]: q.get("window_px") for q in (result or {}).get("sequences", [])}
    paths = []
    for seq in dict.fromkeys(k[0] for k in groups):
        points = list(dict.fromkeys(k[1] for k in groups if k[0] == seq))
        modes = list(dict.fromkeys(k[2] for k in groups if k[0] == seq))
        nr, nc = len(points), len(modes)
        fig, axes = plt.subplots(nr, nc, figsize=(5.6 * nc + 0.6, 2.3 * nr + 1.3), squeeze=False, sharex=True)
        for i, pt in enumerate(points):
            for j, mode in enumerate(modes):
                ax = axes[i, j]
                items = groups.get((seq, pt, mode))
                if not items:
                    ax.axis("off")
                    continue
                _draw_real_axis(ax, items, refs.get((seq, pt)), colours)
                ax.set_title(f"point {pt}, {mode} track", fontsize=9)
                ax.tick_params(labelsize=8)
                if j == 0:
                    ax.set_ylabel("looming L (1/s)", fontsize=8)
                if i == nr - 1 or not any(groups.get((seq, q, mode)) for q in points[i + 1:]):  # the lowest panel of its column
                    ax.tick_params(labelbottom=True)
                    ax.set_xlabel("time (s)", fontsize=8)
        handles, labels = {}, []
        for ax in axes.flat:
            for h, lab in zip(*ax.get_legend_handles_labels()):
                if lab not in handles:
                    handles[lab] = h
                    labels.append(lab)
        w = windows.get(seq)
        title = f"{seq}: looming against the truth" + (f" (window {w} px)" if w else "") + "; estimates beyond the axes clipped"
        ncol = len(labels) if len(labels) <= 7 else 5
        top = 1.0 - (0.55 + 0.28 * math.ceil(len(labels) / ncol)) / fig.get_figheight()
        fig.suptitle(title, fontsize=10, y=0.995)
        fig.legend([handles[lab] for lab in labels], labels, loc="upper center", ncol=ncol, fontsize=8, frameon=False,
                   bbox_to_anchor=(0.5, 1.0 - 0.3 / fig.get_figheight()))
        fig.subplots_adjust(left=0.07, right=0.99, bottom=0.6 / fig.get_figheight(), top=top, hspace=0.45, wspace=0.15)
        paths.append(_save(fig, Path(out) / f"{seq}_all_points.png", tight=False))
    return paths


def plot_real_summary(result: dict, path: str | Path) -> Path:
    """Median relative error per method (bars; the truth-causal reference hatched grey), a panel per mode:
    grouped by sequence (each pooled) and all sequences pooled when there are several, by point and the
    sequence pooled when there is one; the 6 % line dotted."""
    plt = _plt()
    rows = result["rows"]
    seqs = result.get("sequences") or []
    modes = list(dict.fromkeys(r["mode"] for r in rows if r["mode"] != _REFERENCE_MODE))
    methods = list(dict.fromkeys(r["method"] for r in rows if r["mode"] != _REFERENCE_MODE))
    has_ref = any(r["mode"] == _REFERENCE_MODE for r in rows)
    colours = _real_colours(plt, methods)
    several = len(seqs) > 1

    def entry(summary: dict, method: str, mode: str) -> dict:
        return next((s for s in summary.values() if s.get("method") == method and s.get("mode") == mode), {})

    if several:
        labels = [q["sequence"] for q in seqs] + ["all sequences"]
        summaries = [q["summary"] for q in seqs] + [result["summary"]]

        def value(method: str, mode: str, i: int):
            return entry(summaries[i], method, mode).get("median_rel_err")
    else:
        keys = list(dict.fromkeys((r["sequence"], r["point"]) for r in rows))
        labels = [f"{s}\npoint {p}" for s, p in keys] + ["pooled"]

        def value(method: str, mode: str, i: int):
            if i == len(keys):
                return entry(result["summary"], method, mode).get("median_rel_err")
            r = next((r for r in rows if (r["sequence"], r["point"]) == keys[i] and r["method"] == method and r["mode"] == mode), None)
            return None if r is None else r["median_rel_err"]

    bars = [(m, None) for m in methods] + ([("truth-causal", _REFERENCE_MODE)] if has_ref else [])
    nm = max(1, len(modes))
    fig, axes = plt.subplots(nm, 1, figsize=(max(6.0, 0.9 * len(labels) * (len(bars) / 3 + 0.6) + 2), 3.2 * nm + 0.6), squeeze=False)
    width = 0.8 / max(1, len(bars))
    for ax, mode in zip(axes[:, 0], modes or [""]):
        for i, (m, md) in enumerate(bars):
            ref = md == _REFERENCE_MODE
            vals = [value(m, _REFERENCE_MODE if ref else mode, g) for g in range(len(labels))]
            y = [np.nan if v is None else 100 * min(v, 1.0) for v in vals]
            x = np.arange(len(labels)) + (i - (len(bars) - 1) / 2) * width
            ax.bar(x, y, width, label="truth-causal (reference)" if ref else m, color="0.8" if ref else colours[m],
                   hatch="//" if ref else None, edgecolor="0.4" if ref else "none", lw=0.5)
        ax.axhline(6.0, color="k", lw=0.8, ls=":")
        ax.set_xticks(np.arange(len(labels)))
        ax.set_xticklabels(labels, fontsize=7)
        ax.set_ylabel("median rel. error (%)\nclipped at 100", fontsize=8)
        ax.set_title({"given": "given: the true track", "tracked": "tracked: the full video path"}.get(mode, mode), fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    handles, labs = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="upper center", ncol=min(5, len(bars)), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.45 / fig.get_figheight()))
    return _save(fig, path)
