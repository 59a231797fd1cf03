"""Benchmark: every looming method on the same rendered frames, under nine conditions.

Each sequence is a fixated approach rendered once, quantised to 8 bits
like a camera's output, and fed to every method through
:class:`looming.LoomingEstimator`, one frame at a time.  The conditions are rendered by :mod:`looming.synthetic.conditions`.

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

This module computes and writes values; the figure is
:func:`looming.evaluation.figures.plot_bench` (matplotlib only when called).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

from ..core.estimator import LoomingEstimator
from ..core.io import atomic_write_text, ensure_dir
from ..core.methods import available_methods, parse_method_spec
from ..core.parallel import ParallelConfig, UnitEvent, run_units
from ..core.results import LoomingError, json_safe
from ..synthetic.conditions import (
    CONDITIONS,
    BenchSequence,
    ConditionParams,
    HandheldRealParams,
    bench_sequences,
    is_brodatz,
    redraw_discs,
)
from ..synthetic.textures import brodatz_dir, load_texture
from .metrics import mid_error_1e4, relative_error, summarize_bench_records
from .reports import bench_table_markdown

__all__ = [
    "CONDITIONS",
    "BenchConfig",
    "quick_config",
    "BenchSequence",
    "BenchRow",
    "BenchResult",
    "redraw_discs",
    "bench_sequences",
    "run_sequence",
    "run_bench",
    "write_outputs",
    "with_overrides",
]


@dataclass(frozen=True)
class BenchConfig(ConditionParams):
    """What to run: the conditions (:class:`looming.synthetic.conditions.ConditionParams`)
    and the methods.  Defaults are the full benchmark the docs quote.

    Attributes
    ----------
    methods : tuple of str or None
        Method names, each optionally with options (``"horn:model=planar_roll"``,
        see :func:`looming.core.methods.parse_method_spec`); None: every name of
        :func:`looming.available_methods` with its defaults.
    real : tuple of str
        Folders of labelled real sequences (the format of
        ``../shared/data/real/README.md``) run beside the rendered conditions:
        one row ``real:<folder name>`` per method, every point with its true
        track (:func:`looming.evaluation.real.evaluate`, mode ``given``).
    real_window_px : int
        The measuring window on the real sequences.
    """

    methods: tuple[str, ...] | None = None
    real: tuple[str, ...] = ()
    real_window_px: int = 64

    def method_names(self) -> list[str]:
        """The methods to run (all available ones when ``methods`` is None); a bad name
        or option fails here, before anything is rendered."""
        if self.methods is None:
            return available_methods()
        avail = available_methods()
        for m in self.methods:
            name, options = parse_method_spec(m)
            if name not in avail:
                raise LoomingError(f"method {name!r} is not available; choose from {', '.join(avail)}")
            LoomingEstimator(self.camera, self.window_px, method=name, **options)
        return list(self.methods)


def quick_config(**overrides: Any) -> BenchConfig:
    """A smaller run (two textures, two slants, 1000 to 700 mm; ``handheld_real``: the approach
    only, 60 frames): about 2 min on 2 busy cores."""
    base = dict(textures=("gravel", "blobs"), slants_deg=(0.0, 45.0), end_mm=700.0, handheld_real=HandheldRealParams(n_frames=60, variants=("approach",)))
    base.update(overrides)
    return BenchConfig(**base)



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
    false_alarm_rate: float | None = None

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



def run_sequence(seq: BenchSequence, method: str, cfg: BenchConfig) -> list[dict[str, Any]]:
    """Feed ``seq`` to a fresh estimator of ``method``; one record per frame.

    The sequence's own camera and window where it has them (``handheld_real``), else the bench's."""
    cam = seq.camera if seq.camera is not None else cfg.camera
    window = seq.window_px if seq.window_px is not None else cfg.window_px
    est = LoomingEstimator(cam, window, method=method)
    s_true = seq.log_scale_true
    recs = []
    for k, frame in enumerate(seq.frames):
        t0 = time.perf_counter()
        # the surface does not turn: the "encoder" slant rate is 0 (as in the paper's translation runs);
        # a hand-held clip has none (seq.slant_rate_rad_s None)
        fix = None if seq.fixation_xy is None else tuple(seq.fixation_xy[k])
        e = est.update(frame, float(seq.t_s[k]), fixation_xy=fix, slant_rate_rad_s=seq.slant_rate_rad_s)
        ms = (time.perf_counter() - t0) * 1e3
        valid = bool(e.valid)
        L_true = float(seq.looming_true_per_s[k])
        rel = relative_error(e.looming_per_s, L_true) if valid and abs(L_true) >= seq.min_looming_per_s else math.nan
        mid = mid_error_1e4(e.log_scale_step, s_true[k]) if valid and k > 0 else math.nan
        recs.append({"k": k, "scored": k > 0, "valid": valid, "rel_err": rel, "mid_err_1e4": mid, "ms": ms, "reason": e.reason})
    return recs
def _bench_unit(unit: tuple[BenchSequence, str, "BenchConfig"]) -> list[dict[str, Any]]:
    """One unit of the bench (a sequence and a method), for :func:`looming.core.parallel.run_units`."""
    seq, method, cfg = unit
    return run_sequence(seq, method, cfg)


def run_bench(cfg: BenchConfig, progress: Callable[[str], None] | None = None, parallel: ParallelConfig = ParallelConfig()) -> BenchResult:
    """Render every sequence of ``cfg`` once and run every method on it.

    Parameters
    ----------
    cfg : BenchConfig
    progress : callable, optional
        Called with a one-line message as each sequence and method is done (and when one fails).
    parallel : ParallelConfig
        Where the units (sequence x method) run: here, on local processes or on Ray.
        The sequences are rendered here, in order, and sent to the workers; the
        rows are the same wherever the units ran (``ms_per_frame`` aside).
    """
    t_start = time.perf_counter()
    load_start = _loadavg()
    methods = cfg.method_names()
    for name in cfg.textures:  # an unknown texture fails now, not after the others have run
        if not is_brodatz(name) or brodatz_dir() is not None:
            load_texture(name)
    skipped: list[str] = []
    units_meta: list[tuple[str, str, float, str, int]] = []

    def units():
        for seq in bench_sequences(cfg, skipped):
            for m in methods:
                units_meta.append((seq.condition, seq.texture, seq.slant_deg, m, len(seq.frames)))
                yield (seq, m, cfg)

    def on_event(ev: UnitEvent) -> None:
        if progress is None:
            return
        cond, tex, slant, m, n = units_meta[ev.index]
        if ev.error:
            progress(f"{cond} {tex} slant {slant:.0f} {m} failed: {ev.error}" + ("; running it again" if ev.retrying else ""))
        else:
            progress(f"{cond:16s} {tex:14s} slant {slant:4.0f}: {n} frames, {m}")

    all_recs = run_units(_bench_unit, units(), parallel, on_event)
    by_key: dict[tuple[str, str], list[dict[str, Any]]] = {}
    seq_rows: list[dict[str, Any]] = []
    for (cond, tex, slant, m, _), recs in zip(units_meta, all_recs):
        by_key.setdefault((m, cond), []).extend(recs)
        reasons = sorted({r["reason"] for r in recs if r["scored"] and not r["valid"] and r["reason"]})
        seq_rows.append({"method": m, "condition": cond, "texture": tex, "slant_deg": slant, **summarize_bench_records(recs), "invalid_reasons": reasons[:3]})
    real_rows = run_real(cfg, methods, progress)
    if not by_key and not real_rows:
        raise LoomingError("nothing to run: every texture was skipped (" + "; ".join(skipped) + ")")
    rows = []
    for cond in cfg.conditions:
        for m in methods:
            if (m, cond) in by_key:
                rows.append(BenchRow(method=m, condition=cond, **summarize_bench_records(by_key[(m, cond)])))
    rows += real_rows
    # the timings are wall-clock on a shared machine: record how busy it was
    import cv2

    machine = {
        "cpu_count": os.cpu_count(), "cv2_threads": cv2.getNumThreads(), "loadavg_1min_start": load_start, "loadavg_1min_end": _loadavg(),
        "backend": parallel.label,
    }
    return BenchResult(rows=rows, sequences=seq_rows, config=cfg.to_dict(), skipped=skipped, elapsed_s=time.perf_counter() - t_start, machine=machine)


def run_real(cfg: BenchConfig, methods: Sequence[str], progress: Callable[[str], None] | None = None) -> list[BenchRow]:
    """The rows of ``cfg.real``: per sequence and method, every point's frames pooled (mode ``given``)."""
    from .real import evaluate, load_sequence

    rows = []
    for path in cfg.real:
        seq = load_sequence(path)
        for m in methods:
            t0 = time.perf_counter()
            s = evaluate([seq], [m], cfg.real_window_px, ["given"])["summary"][m]
            ms = (time.perf_counter() - t0) * 1e3 / (seq.n_frames * len(seq.points))
            rows.append(BenchRow(method=m, condition=f"real:{seq.name}", median_rel_err=s["median_rel_err"], mid_err_1e4=s["mid_1e4"],
                                 valid_fraction=s["valid_fraction"], ms_per_frame=ms, n_frames=seq.n_frames * len(seq.points),
                                 false_alarm_rate=s["false_alarm_rate"]))
        if progress is not None:
            progress(f"real:{seq.name:<20s} {len(seq.points)} points x {len(methods)} methods")
    return rows


def _loadavg() -> float | None:
    try:
        return float(os.getloadavg()[0])
    except (OSError, AttributeError):
        return None



def write_outputs(result: BenchResult, out_dir: str | os.PathLike[str], plot: bool = True) -> list[Path]:
    """Write ``bench.json``, ``bench.md`` and (with ``plot``) ``bench.png`` into ``out_dir``, each atomically."""
    out = ensure_dir(out_dir)
    paths = [
        atomic_write_text(out / "bench.json", json.dumps(json_safe(result.to_dict()), indent=1, allow_nan=False) + "\n"),
        atomic_write_text(out / "bench.md", bench_table_markdown(result.rows)),
    ]
    if plot:
        from .figures import plot_bench

        paths.append(plot_bench(result.rows, out / "bench.png"))
    return paths


def with_overrides(cfg: BenchConfig, **kw: Any) -> BenchConfig:
    """``cfg`` with the given fields replaced (None values ignored)."""
    return replace(cfg, **{k: v for k, v in kw.items() if v is not None})

