"""``looming bench``: every method on the same rendered frames, under six conditions."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from ..core.results import LoomingError
from .common import MKDIR_HELP, check_output_folders, check_outputs, float_list, split_list

__all__ = ["register"]


def bench(
    quick: bool = typer.Option(False, "--quick", help="Fewer textures, slants and frames (a few minutes)."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as JSON on stdout instead of a table."),
    out: Optional[Path] = typer.Option(None, "--out", help="Write bench.json, bench.md and bench.png into this folder (created; its parent must exist unless --mkdir)."),
    methods: Optional[str] = typer.Option(None, "--methods", help="Comma-separated methods, each optionally with options: horn:model=planar_roll (default: every available one)."),
    conditions: Optional[str] = typer.Option(None, "--conditions", help="Comma-separated subset of standard,large_steps,noise_blur,roll,dynamic_texture,low_contrast,handheld,small_target,handheld_real (as hard as real hand-held footage: 640 x 480, 96 px window, rolling shutter; ignores --textures, --slants, --end-mm)."),
    textures: Optional[str] = typer.Option(None, "--textures", help="Comma-separated textures (default gravel,blobs,D66)."),
    slants: Optional[str] = typer.Option(None, "--slants", help="Comma-separated slants in degrees (default 0,30,45)."),
    end_mm: Optional[float] = typer.Option(None, "--end-mm", help="Nearest range of the approach in mm (default 400)."),
    redraw_fraction: Optional[float] = typer.Option(None, "--redraw-fraction", help="Share of the discs redrawn every frame in dynamic_texture (default 0.3)."),
    real: Optional[list[Path]] = typer.Option(None, "--real", help="Labelled real sequence folders (frames + truth.json), comma-separated or the option repeated, run beside the rendered conditions (the true track, mode given)."),
    real_window_px: int = typer.Option(64, "--real-window-px", help="Measuring window on the real sequences."),
    temporal: bool = typer.Option(False, "--temporal", help="Also run each baseline among the methods with the default method's causal "
                                  "filter over several baselines (NAME:temporal=true), beside its plain two-frame step."),
    threads: int = typer.Option(1, "--threads", min=1, max=256, help="OpenCV threads while timing (default 1: per-frame cost on one core; at most 256)."),
    no_plot: bool = typer.Option(False, "--no-plot", help="With --out, skip the PNG."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress lines on stderr."),
    workers: int = typer.Option(1, "--workers", help="Run the units (sequence x method) on this many local processes."),
    ray: Optional[str] = typer.Option(
        None, "--ray", metavar="[ADDRESS]",
        help="Run the units on a Ray cluster at ADDRESS (ray.init(address=...)); alone: a local Ray with --workers CPUs.",
    ),
    mkdir: bool = typer.Option(False, "--mkdir", help=MKDIR_HELP[0].upper() + MKDIR_HELP[1:] + "."),
) -> None:
    """Run every method on the same rendered approaches under every condition and compare error, validity and cost."""
    from ..core.parallel import ParallelConfig
    from ..evaluation import bench as b

    par = ParallelConfig(workers=workers, ray=ray is not None, ray_address=None if ray in (None, "local") else ray)

    base = b.quick_config() if quick else b.BenchConfig()
    slant_list = float_list(slants, "--slants")
    if slant_list is not None and any(not 0 <= s <= 80 for s in slant_list):
        raise LoomingError(f"--slants must lie in 0..80 degrees, got {slants}")
    if not 16 <= real_window_px <= 1024:
        raise LoomingError(f"--real-window-px must be 16 to 1024 pixels, got {real_window_px}")
    if end_mm is not None and not (1.0 <= end_mm < base.start_mm):  # 1e-308 mm passed, then warned from the renderer's log
        raise LoomingError(f"--end-mm must be at least 1 and below {base.start_mm:g} mm, got {end_mm:g}")
    cfg = b.with_overrides(
        base, methods=_tuple(methods, "--methods"), conditions=_tuple(conditions, "--conditions"), textures=_tuple(textures, "--textures"),
        slants_deg=tuple(slant_list) if slant_list is not None else None, end_mm=end_mm, redraw_fraction=redraw_fraction,
        real=tuple(q for p in real for q in split_list(str(p), "--real")) if real else None, real_window_px=real_window_px,
    )
    if real:
        from ..evaluation.real import load_sequence

        for p in cfg.real:
            load_sequence(p, max_frames=3)  # a bad folder fails now, before anything is rendered
    cfg.method_names()  # fail early on an unknown method
    if temporal:
        from ..core.methods import with_temporal

        cfg = b.with_overrides(cfg, methods=tuple(with_temporal(cfg.method_names())))
    if out is not None:
        from ..core.io import writable_dir

        check_outputs([("--real sequence", p) for p in cfg.real or ()], [("--out", out)])  # never into a sequence's folder
        check_output_folders([("--out", out)], mkdir)
        writable_dir(out)  # and on a folder it cannot write, before the work
    import cv2

    progress = None if quiet else (lambda msg: typer.echo(msg, err=True))
    threads_before = cv2.getNumThreads()
    cv2.setNumThreads(int(threads))
    try:
        result = b.run_bench(cfg, progress=progress, parallel=par)
    finally:
        cv2.setNumThreads(threads_before)
    if out is not None:
        b.write_outputs(result, out, plot=not no_plot)
    if json_out:
        typer.echo(json.dumps({"rows": [r.to_dict() for r in result.rows], "skipped": result.skipped, "machine": result.machine}, indent=1))
        return
    _print_table(result)
    if out is not None and not quiet:
        typer.echo(f"wrote {out / 'bench.json'}", err=True)


def _print_table(result) -> None:  # noqa: ANN001
    from rich.console import Console
    from rich.table import Table

    from ..evaluation.reports import format_percent, format_value

    t = Table(title="looming bench (200 x 200 window, f = 800 px)", caption="median relative looming error; MiD = |ln m_est - ln m_true| x 1e4")
    for col, just in (("condition", "left"), ("method", "left"), ("rel err %", "right"), ("MiD", "right"), ("valid %", "right"), ("ms/frame", "right")):
        t.add_column(col, justify=just, no_wrap=True)  # type: ignore[arg-type]
    last = None
    for r in result.rows:
        if last is not None and r.condition != last:
            t.add_section()
        last = r.condition
        t.add_row(
            r.condition, r.method,
            format_percent(r.median_rel_err),
            format_value(r.mid_err_1e4),
            format_percent(r.valid_fraction, 0),
            format_value(r.ms_per_frame, digits=1),
        )
    Console().print(t)
    for s in result.skipped:
        typer.echo(f"skipped {s}", err=True)


def _tuple(value: str | None, what: str) -> tuple[str, ...] | None:
    return tuple(split_list(value, what)) if value is not None else None


def register(app: typer.Typer) -> None:
    """Add ``looming bench`` to ``app``."""
    app.command("bench")(bench)
