"""Benchmark: every looming method on the same rendered frames, under six conditions.

Each sequence is a fixated approach (:class:`looming.experiments.scenes.ApproachScene`)
rendered once, quantised to 8 bits like a camera's output, and fed to every
method through :class:`looming.estimator.LoomingEstimator`, one frame at a
time.  The conditions:

``standard``
    1000 to 400 mm in 20 mm steps, one frame a second.
``large_steps``
    The standard frames, every fifth only (100 mm steps: 11 % expansion per
    frame at 1000 mm, 25 % at 500 mm).
``noise_blur``
    The standard frames with a Gaussian defocus blur whose sigma is drawn
    afresh for every frame from 0.5..2 px, and Gaussian noise of 8 grey levels.
``roll``
    The camera also rolls 5 degrees per frame about its optical axis.
``dynamic_texture``
    Random discs (the ``blobs`` pattern) of which 30 % are redrawn at new random
    places every frame, keeping the count and the spacing rule, so that
    correspondence has little to hold on to while density still tells range.
``low_contrast``
    The standard frames with their contrast cut to 10 % about mid-grey.

Metrics per method and condition, pooled over the sequences of the condition
and over the frames that have a predecessor:

* ``median_rel_err``: median of ``|L_est - L_true| / L_true`` over valid frames,
  ``L_true`` the instantaneous looming at the frame (eq. 1);
* ``mid_err_1e4``: median of ``|ln m_est - ln m_true| x 1e4``, the
  motion-in-depth error of the TSTTC benchmark, ``m = R_{k-1}/R_k`` the
  per-frame linear magnification and ``ln m_est`` the estimate's
  ``log_scale_step``; independent of how a method turns scale into looming;
* ``valid_fraction``: valid estimates / frames scored;
* ``ms_per_frame``: median wall time of one ``update`` (200 x 200 window,
  frame already in memory), on whatever else the machine is doing.

This module computes and writes values; :func:`plot_bench` imports
matplotlib only when called.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from .estimator import LoomingEstimator
from .geometry import Camera, CameraPose, plane_from_slant_tilt, rotation_about_axis
from .io import atomic_path, atomic_write_text, ensure_dir
from .methods import available_methods, parse_method_spec
from .render import CameraEffects, apply_effects, render_plane, to_uint8
from .textures import Texture, brodatz_dir, load_texture, make_blobs
from .types import LoomingError

__all__ = [
    "CONDITIONS",
    "BenchConfig",
    "quick_config",
    "BenchSequence",
    "BenchRow",
    "BenchResult",
    "redraw_discs",
    "bench_sequences",
    "run_bench",
    "write_outputs",
    "plot_bench",
    "markdown_table",
    "format_percent",
    "format_value",
]

CONDITIONS = ("standard", "large_steps", "noise_blur", "roll", "dynamic_texture", "low_contrast")


@dataclass(frozen=True)
class BenchConfig:
    """What to run.  Defaults are the full benchmark the docs quote.

    Attributes
    ----------
    methods : tuple of str or None
        Method names, each optionally with options (``"horn:model=planar_roll"``,
        see :func:`looming.methods.parse_method_spec`); None: every name of
        :func:`looming.methods.available_methods` with its defaults.
    conditions : tuple of str
        A subset of :data:`CONDITIONS`.
    textures : tuple of str
        Texture names; Brodatz plates (``D66``) are skipped when the shared
        plates are absent.  ``dynamic_texture`` always uses redrawn ``blobs``.
    slants_deg : tuple of float
        Surface slants (tilt ``tilt_deg``).
    start_mm, step_mm, end_mm : float
        The approach, one frame per ``frame_period_s``.
    large_step_stride : int
        ``large_steps`` keeps every this-many-th frame.
    noise_grey_levels : float
        Standard deviation of the noise of ``noise_blur`` in grey levels of 255.
    blur_px : (float, float)
        Range of the defocus sigma of ``noise_blur``.
    roll_deg_per_frame : float
    redraw_fraction : float
        Share of the discs redrawn every frame in ``dynamic_texture``.
    contrast : float
        Contrast factor of ``low_contrast`` (about grey 0.5).
    seed : int
    camera, window_px, supersample, margin_px, tilt_deg, frame_period_s
        As for :class:`looming.experiments.scenes.ApproachScene`.
    """

    methods: tuple[str, ...] | None = None
    conditions: tuple[str, ...] = CONDITIONS
    textures: tuple[str, ...] = ("gravel", "blobs", "D66")
    slants_deg: tuple[float, ...] = (0.0, 30.0, 45.0)
    start_mm: float = 1000.0
    step_mm: float = 20.0
    end_mm: float = 400.0
    large_step_stride: int = 5
    noise_grey_levels: float = 8.0
    blur_px: tuple[float, float] = (0.5, 2.0)
    roll_deg_per_frame: float = 5.0
    redraw_fraction: float = 0.3
    contrast: float = 0.1
    seed: int = 0
    camera: Camera = Camera(512, 512, 800.0)
    window_px: int = 200
    supersample: int = 4
    margin_px: int = 40
    tilt_deg: float = 90.0
    frame_period_s: float = 1.0

    def __post_init__(self) -> None:
        bad = [c for c in self.conditions if c not in CONDITIONS]
        if bad:
            raise LoomingError(f"unknown condition {bad[0]!r}; choose from {', '.join(CONDITIONS)}")
        if not self.conditions:
            raise LoomingError("no condition to run")
        if not self.textures and any(c != "dynamic_texture" for c in self.conditions):
            raise LoomingError("no texture to run")
        if not self.slants_deg:
            raise LoomingError("no slant to run")
        if self.large_step_stride < 1:
            raise LoomingError(f"large_step_stride must be >= 1, got {self.large_step_stride}")
        if not 0.0 <= self.redraw_fraction <= 1.0:
            raise LoomingError(f"redraw_fraction must be in [0, 1], got {self.redraw_fraction}")
        if not 0.0 < self.contrast <= 1.0:
            raise LoomingError(f"contrast must be in (0, 1], got {self.contrast}")
        lo, hi = self.blur_px
        if not 0.0 <= lo <= hi:
            raise LoomingError(f"blur_px must be (low, high) with 0 <= low <= high, got {self.blur_px}")

    def method_names(self) -> list[str]:
        """The methods to run (all available ones when ``methods`` is None)."""
        if self.methods is None:
            return available_methods()
        avail = available_methods()
        for m in self.methods:
            name, options = parse_method_spec(m)
            if name not in avail:
                raise LoomingError(f"method {name!r} is not available; choose from {', '.join(avail)}")
            LoomingEstimator(self.camera, self.window_px, method=name, **options)  # bad options fail here, before rendering
        return list(self.methods)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["camera"] = {"width": self.camera.width, "height": self.camera.height, "focal_px": self.camera.focal_px}
        return d


def quick_config(**overrides: Any) -> BenchConfig:
    """A smaller run (two textures, two slants, 1000 to 700 mm): about 1.5 min on 2 busy cores."""
    base = dict(textures=("gravel", "blobs"), slants_deg=(0.0, 45.0), end_mm=700.0)
    base.update(overrides)
    return BenchConfig(**base)


@dataclass(frozen=True)
class BenchSequence:
    """Frames of one condition with their ground truth.

    ``frames`` are uint8 ``(H, W)`` images; ``range_mm``, ``t_s`` and
    ``looming_true_per_s`` (instantaneous, eq. 1) one per frame.
    """

    condition: str
    texture: str
    slant_deg: float
    t_s: np.ndarray
    range_mm: np.ndarray
    looming_true_per_s: np.ndarray
    frames: list[np.ndarray] = field(repr=False)

    @property
    def log_scale_true(self) -> np.ndarray:
        """``ln(R_{k-1}/R_k)`` for ``k >= 1`` (NaN at frame 0)."""
        r = np.asarray(self.range_mm, dtype=float)
        return np.concatenate([[np.nan], np.log(r[:-1] / r[1:])])


def redraw_discs(
    centres: np.ndarray, fraction: float, size_px: int, min_dist_px: float, rng: np.random.Generator, tries: int = 2000
) -> np.ndarray:
    """Move ``fraction`` of the disc ``centres`` to new random places on the torus of side ``size_px``.

    The chosen discs are lifted off, then put back one by one, each at the first
    of ``tries`` uniform positions that keeps ``min_dist_px`` from every other
    centre (the spacing rule of :func:`looming.textures.make_blobs`), so the count
    and the spacing statistics stay while the pattern changes.  A disc with no
    free place goes back where it was if that is still free, else to the
    candidate farthest from the others.
    """
    from scipy.spatial import cKDTree

    c = np.mod(np.array(centres, dtype=float, copy=True), size_px)
    n_move = int(round(fraction * len(c)))
    moving = rng.choice(len(c), size=n_move, replace=False)
    keep = np.ones(len(c), bool)
    keep[moving] = False
    tree = cKDTree(c[keep], boxsize=size_px)
    placed: list[np.ndarray] = []

    def clearance_to_placed(p: np.ndarray) -> np.ndarray:
        if not placed:
            return np.full(len(p), np.inf)
        d = np.abs(p[:, None, :] - np.array(placed)[None, :, :])
        d = np.minimum(d, size_px - d)
        return np.sqrt(np.min(np.sum(d * d, axis=2), axis=1))

    for i in moving:
        cand = rng.uniform(0.0, size_px, size=(tries, 2))
        d_fixed, _ = tree.query(cand, k=1)
        free = np.nonzero(d_fixed >= min_dist_px)[0]  # free of the discs that stay
        found = None
        for k in range(0, free.size, 64):
            part = free[k : k + 64]
            ok = part[clearance_to_placed(cand[part]) >= min_dist_px]
            if ok.size:
                found = ok[0]
                break
        if found is not None:
            c[i] = cand[found]
        elif clearance_to_placed(c[i][None, :])[0] < min_dist_px:
            # no free place and the old one taken: the roomiest candidate
            c[i] = cand[int(np.argmax(np.minimum(d_fixed, clearance_to_placed(cand))))]
        placed.append(c[i].copy())
    return c


def _scene(cfg: BenchConfig, texture: str | Texture, slant_deg: float):
    from .experiments.scenes import ApproachScene

    return ApproachScene(
        texture=texture, slant_deg=slant_deg, tilt_deg=cfg.tilt_deg, start_mm=cfg.start_mm, step_mm=cfg.step_mm,
        end_mm=cfg.end_mm, camera=cfg.camera, window_px=cfg.window_px, supersample=cfg.supersample,
        margin_px=cfg.margin_px, frame_period_s=cfg.frame_period_s, seed=cfg.seed,
    )


def _truth(scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # noqa: ANN001
    from .geometry import looming_from_range_fn

    t = np.arange(scene.n_frames) * scene.frame_period_s
    r = np.array([scene.range_at(x) for x in t])
    L = np.array([looming_from_range_fn(scene.range_at, x) for x in t])
    return t, r, L


def _render_clean(cfg: BenchConfig, scene, roll_deg_per_frame: float = 0.0, textures: Sequence[Texture] | None = None) -> list[np.ndarray]:  # noqa: ANN001
    """Float frames of ``scene`` (camera rolled by ``k * roll`` at frame ``k``; texture ``textures[k]`` if given)."""
    out = []
    for k in range(scene.n_frames):
        t = k * scene.frame_period_s
        tex = textures[k] if textures is not None else None
        if roll_deg_per_frame:
            pose = CameraPose(R_cam_from_world=rotation_about_axis((0.0, 0.0, 1.0), math.radians(roll_deg_per_frame * k)))
            plane = plane_from_slant_tilt(scene.range_at(t), scene.slant_at(t), math.radians(scene.tilt_deg))
            out.append(render_plane(scene.camera, tex or scene.texture, plane, pose=pose, supersample=scene.supersample, roi=scene.roi))
        else:
            out.append(scene.render(t, tex))
    return out


@lru_cache(maxsize=2)
def _blobs_sheet(size_px: int, radius_px: float) -> tuple[np.ndarray, np.ndarray]:
    return make_blobs(size_px, radius_px, rng=0)


def _dynamic_textures(cfg: BenchConfig, n_frames: int, rng: np.random.Generator) -> list[Texture]:
    """The ``blobs`` sheet, then the same sheet with ``redraw_fraction`` of its discs moved, frame after frame."""
    from .textures import draw_discs

    size_px, radius_px, min_dist = 1024, 5.0, 4.8 * 5.0  # make_blobs' defaults, as load_texture("blobs")
    img, centres = _blobs_sheet(size_px, radius_px)
    texs = [Texture("blobs_dynamic", img, 0.5, "wrap")]
    for _ in range(1, n_frames):
        centres = redraw_discs(centres, cfg.redraw_fraction, size_px, min_dist, rng)
        texs.append(Texture("blobs_dynamic", draw_discs(size_px, centres, radius_px), 0.5, "wrap"))
    return texs


def _is_brodatz(name: str) -> bool:
    return name.startswith("D") and name[1:].isdigit()


def bench_sequences(cfg: BenchConfig, skipped: list[str] | None = None) -> Iterator[BenchSequence]:
    """Render the sequences of ``cfg``, each once, grouped by texture and slant.

    Brodatz textures are skipped (and named in ``skipped``) when the plates are absent.
    """
    rng = np.random.default_rng(cfg.seed)
    conds = set(cfg.conditions)
    from_clean = conds & {"standard", "large_steps", "noise_blur", "low_contrast"}
    for tex_name in cfg.textures:
        if _is_brodatz(tex_name) and brodatz_dir() is None:
            if skipped is not None:
                skipped.append(f"{tex_name}: the shared Brodatz plates are absent")
            continue
        for slant in cfg.slants_deg:
            scene = _scene(cfg, tex_name, slant)
            t, r, L = _truth(scene)

            def seq(cond: str, frames: list[np.ndarray], idx: slice | None = None) -> BenchSequence:
                sl = idx if idx is not None else slice(None)
                return BenchSequence(cond, tex_name, float(slant), t[sl], r[sl], L[sl], frames)

            if from_clean:
                clean = _render_clean(cfg, scene)
                if "standard" in conds:
                    yield seq("standard", [to_uint8(f) for f in clean])
                if "large_steps" in conds:
                    s = slice(None, None, cfg.large_step_stride)
                    yield seq("large_steps", [to_uint8(f) for f in clean[s]], s)
                if "noise_blur" in conds:
                    sig = rng.uniform(cfg.blur_px[0], cfg.blur_px[1], len(clean))
                    fx = [
                        to_uint8(apply_effects(f, CameraEffects(blur_sigma_px=float(b), noise_sigma=cfg.noise_grey_levels / 255.0), rng))
                        for f, b in zip(clean, sig)
                    ]
                    yield seq("noise_blur", fx)
                if "low_contrast" in conds:
                    k = cfg.contrast
                    eff = CameraEffects(gain=k, offset=0.5 * (1.0 - k))
                    yield seq("low_contrast", [to_uint8(apply_effects(f, eff)) for f in clean])
                del clean
            if "roll" in conds:
                yield seq("roll", [to_uint8(f) for f in _render_clean(cfg, scene, cfg.roll_deg_per_frame)])
    if "dynamic_texture" in conds:
        for slant in cfg.slants_deg:
            texs = _dynamic_textures(cfg, _scene(cfg, "blobs", slant).n_frames, rng)
            scene = _scene(cfg, texs[0], slant)
            t, r, L = _truth(scene)
            frames = [to_uint8(f) for f in _render_clean(cfg, scene, textures=texs)]
            yield BenchSequence("dynamic_texture", "blobs_dynamic", float(slant), t, r, L, frames)


@dataclass(frozen=True)
class BenchRow:
    """One method under one condition (the JSON row)."""

    method: str
    condition: str
    median_rel_err: float | None
    mid_err_1e4: float | None
    valid_fraction: float
    ms_per_frame: float | None
    n_frames: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class BenchResult:
    """Rows per (method, condition) and per sequence, with the configuration that produced them."""

    rows: list[BenchRow]
    sequences: list[dict[str, Any]]
    config: dict[str, Any]
    skipped: list[str]
    elapsed_s: float
    machine: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "rows": [r.to_dict() for r in self.rows],
            "sequences": self.sequences,
            "config": self.config,
            "skipped": self.skipped,
            "elapsed_s": self.elapsed_s,
            "machine": self.machine,
        }


def _num(x: float) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def _summarise(recs: list[dict[str, Any]]) -> dict[str, Any]:
    scored = [r for r in recs if r["scored"]]
    valid = [r for r in scored if r["valid"]]
    rel = [r["rel_err"] for r in valid if math.isfinite(r["rel_err"])]
    mid = [r["mid_err_1e4"] for r in valid if math.isfinite(r["mid_err_1e4"])]
    ms = [r["ms"] for r in scored]
    return {
        "median_rel_err": _num(float(np.median(rel))) if rel else None,
        "mid_err_1e4": _num(float(np.median(mid))) if mid else None,
        "valid_fraction": float(len(valid) / len(scored)) if scored else 0.0,
        "ms_per_frame": _num(float(np.median(ms))) if ms else None,
        "n_frames": len(scored),
    }


def run_sequence(seq: BenchSequence, method: str, cfg: BenchConfig) -> list[dict[str, Any]]:
    """Feed ``seq`` to a fresh estimator of ``method``; one record per frame."""
    name, options = parse_method_spec(method)
    est = LoomingEstimator(cfg.camera, cfg.window_px, method=name, **options)
    s_true = seq.log_scale_true
    recs = []
    for k, frame in enumerate(seq.frames):
        t0 = time.perf_counter()
        # the surface does not turn: the "encoder" slant rate is 0 (as in the paper's translation runs)
        e = est.update(frame, float(seq.t_s[k]), slant_rate_rad_s=0.0)
        ms = (time.perf_counter() - t0) * 1e3
        L_true = float(seq.looming_true_per_s[k])
        valid = bool(e.valid and math.isfinite(e.looming_per_s))
        rel = abs(e.looming_per_s - L_true) / abs(L_true) if valid else math.nan
        s_est = e.log_scale_step if valid and math.isfinite(e.log_scale_step) else math.nan
        recs.append({"k": k, "scored": k > 0, "valid": valid, "rel_err": rel, "mid_err_1e4": abs(s_est - s_true[k]) * 1e4 if k > 0 else math.nan, "ms": ms, "reason": e.reason})
    return recs


def run_bench(cfg: BenchConfig, progress: Callable[[str], None] | None = None) -> BenchResult:
    """Render every sequence of ``cfg`` once and run every method on it.

    Parameters
    ----------
    cfg : BenchConfig
    progress : callable, optional
        Called with a one-line message as each sequence is done.
    """
    t_start = time.perf_counter()
    load_start = _loadavg()
    methods = cfg.method_names()
    for name in cfg.textures:  # an unknown texture fails now, not after the others have run
        if not _is_brodatz(name) or brodatz_dir() is not None:
            load_texture(name)
    skipped: list[str] = []
    by_key: dict[tuple[str, str], list[dict[str, Any]]] = {}
    seq_rows: list[dict[str, Any]] = []
    for seq in bench_sequences(cfg, skipped):
        for m in methods:
            recs = run_sequence(seq, m, cfg)
            by_key.setdefault((m, seq.condition), []).extend(recs)
            reasons = sorted({r["reason"] for r in recs if r["scored"] and not r["valid"] and r["reason"]})
            seq_rows.append({"method": m, "condition": seq.condition, "texture": seq.texture, "slant_deg": seq.slant_deg, **_summarise(recs), "invalid_reasons": reasons[:3]})
        if progress is not None:
            progress(f"{seq.condition:16s} {seq.texture:14s} slant {seq.slant_deg:4.0f}: {len(seq.frames)} frames x {len(methods)} methods")
    if not by_key:
        raise LoomingError("nothing to run: every texture was skipped (" + "; ".join(skipped) + ")")
    rows = []
    for cond in cfg.conditions:
        for m in methods:
            if (m, cond) in by_key:
                rows.append(BenchRow(method=m, condition=cond, **_summarise(by_key[(m, cond)])))
    # the timings are wall-clock on a shared machine: record how busy it was
    import cv2

    machine = {"cpu_count": os.cpu_count(), "cv2_threads": cv2.getNumThreads(), "loadavg_1min_start": load_start, "loadavg_1min_end": _loadavg()}
    return BenchResult(rows=rows, sequences=seq_rows, config=cfg.to_dict(), skipped=skipped, elapsed_s=time.perf_counter() - t_start, machine=machine)


def _loadavg() -> float | None:
    try:
        return float(os.getloadavg()[0])
    except (OSError, AttributeError):
        return None


def _fmt(x: float | None, scale: float = 1.0, digits: int = 1) -> str:
    return "-" if x is None else f"{x * scale:.{digits}f}"


def format_value(x: float | None, scale: float = 1.0) -> str:
    """``x * scale`` with two decimals below 1 and one above; ``-`` for None."""
    if x is None:
        return "-"
    v = x * scale
    return f"{v:.2f}" if abs(v) < 1.0 else f"{v:.1f}"


def format_percent(x: float | None) -> str:
    """A fraction as a percentage (see :func:`format_value`)."""
    return format_value(x, 100.0)


def markdown_table(rows: Sequence[BenchRow]) -> str:
    """The rows as a Markdown table (errors in %, MiD x 1e4, valid in %, ms)."""
    lines = [
        "| condition | method | median rel. error (%) | MiD error (x1e4) | valid (%) | ms / frame |",
        "| --- | --- | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(
            f"| {r.condition} | {r.method} | {format_percent(r.median_rel_err)} | {format_value(r.mid_err_1e4)} | "
            f"{_fmt(r.valid_fraction, 100, 0)} | {_fmt(r.ms_per_frame)} |"
        )
    return "\n".join(lines) + "\n"


def plot_bench(rows: Sequence[BenchRow], path: str | os.PathLike[str]) -> Path:
    """Median relative error against ms per frame, one panel per condition, written atomically to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    conds = list(dict.fromkeys(r.condition for r in rows))
    methods = list(dict.fromkeys(r.method for r in rows))
    colours = {m: plt.get_cmap("tab10")(i % 10) for i, m in enumerate(methods)}
    ncol = min(3, len(conds))
    nrow = int(math.ceil(len(conds) / ncol))
    from matplotlib.ticker import NullFormatter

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
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.tick_params(labelbottom=True)
        ax.set_title(cond)
        ax.set_xlabel("ms per frame (200 x 200 window)")
        ax.set_ylabel("median relative error (%)")
        ax.grid(True, which="both", alpha=0.3)
    for ax in list(axes.flat)[len(conds):]:
        ax.axis("off")
    handles = [plt.Line2D([], [], marker="o", linestyle="", color=colours[m], markeredgecolor="k", label=m) for m in methods]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(methods), 6), frameon=False)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
    finally:
        plt.close(fig)
    return path


def write_outputs(result: BenchResult, out_dir: str | os.PathLike[str], plot: bool = True) -> list[Path]:
    """Write ``bench.json``, ``bench.md`` and (with ``plot``) ``bench.png`` into ``out_dir``, each atomically."""
    out = ensure_dir(out_dir)
    paths = [
        atomic_write_text(out / "bench.json", json.dumps(result.to_dict(), indent=1, allow_nan=False) + "\n"),
        atomic_write_text(out / "bench.md", markdown_table(result.rows)),
    ]
    if plot:
        paths.append(plot_bench(result.rows, out / "bench.png"))
    return paths


def with_overrides(cfg: BenchConfig, **kw: Any) -> BenchConfig:
    """``cfg`` with the given fields replaced (None values ignored)."""
    return replace(cfg, **{k: v for k, v in kw.items() if v is not None})
