"""``looming evaluate SEQ_DIR...``: score methods on labelled real footage (frames + truth.json)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from ..core.methods import DEFAULT_METHOD
from ..core.results import LoomingError
from .common import check_methods, progress_bar, split_list

__all__ = ["register"]


def evaluate(
    sequences: list[Path] = typer.Argument(..., help="sequence folders (frames/ and truth.json, the format of ../shared/data/real/README.md)"),
    methods: str = typer.Option(DEFAULT_METHOD, "--methods", "--method", help="comma-separated methods, each with options as name:key=value"),
    window_px: int = typer.Option(64, "--window-px", help="side of the measuring window in pixels"),
    mode: str = typer.Option("given", "--mode", help="given (the true track), tracked (the full video path from the first frame, no re-fixation) or both"),
    as_json: bool = typer.Option(False, "--json", help="print the result as JSON"),
    out: Optional[Path] = typer.Option(None, "--out", help="write evaluate.json, evaluate.md and the plots (one per point, a summary) into this folder"),
    max_frames: Optional[int] = typer.Option(None, "--max-frames", help="use only the first N frames of each sequence"),
    points: Optional[str] = typer.Option(None, "--points", help="comma-separated point ids to score (default: every point of truth.json)"),
    progress: Optional[bool] = typer.Option(None, "--progress/--no-progress", help="progress bar on stderr (default: on a terminal)"),
) -> None:
    """Median relative looming error, motion-in-depth error, validity and false alarms of every method on every point."""
    from ..core.io import atomic_write_json, atomic_write_text, writable_dir
    from ..evaluation.real import MODES, load_sequence
    from ..evaluation.real import evaluate as run_evaluate
    from ..evaluation.reports import real_table_markdown

    ms = check_methods(split_list(methods, "--methods"))
    modes = list(MODES) if mode == "both" else [mode]
    if mode != "both" and mode not in MODES:
        raise LoomingError(f"--mode must be given, tracked or both, got {mode!r}")
    if max_frames is not None and max_frames < 3:
        raise LoomingError(f"--max-frames must be >= 3, got {max_frames}")
    ids = None
    if points is not None:
        try:
            ids = [int(v) for v in split_list(points, "--points")]
        except ValueError:
            raise LoomingError(f"--points takes comma-separated integer ids, got {points!r}") from None
    seqs = [load_sequence(p, max_frames, ids) for p in sequences]  # every folder checked before any work
    if out is not None:
        writable_dir(out)  # fail now, not after the work
    total = sum(len(s.points) for s in seqs) * len(ms) * len(modes)
    bar = progress_bar(progress, total, "evaluate")

    def step(row: dict) -> None:
        if bar is not None:
            bar.update(bar.task_ids[0], advance=1, status=f"{row['method']} point {row['point']} ({row['mode']})")

    try:
        result = run_evaluate(seqs, ms, window_px, modes, progress=step, keep_series=out is not None)
    finally:
        if bar is not None:
            bar.stop()
    series = {(r["sequence"], r["method"], r["point"], r["mode"]): r.pop("series") for r in result["rows"] if "series" in r}
    table = real_table_markdown(result)
    if out is not None:
        from ..evaluation.figures import plot_real_points, plot_real_summary

        atomic_write_json(out / "evaluate.json", result)
        atomic_write_text(out / "evaluate.md", table)
        plot_real_points(series, out)
        plot_real_summary(result, out / "summary.png")
    if as_json:
        typer.echo(json.dumps(result, indent=1))
    else:
        typer.echo(table)


def register(app: typer.Typer) -> None:
    app.command("evaluate")(evaluate)
