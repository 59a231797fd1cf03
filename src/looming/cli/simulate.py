"""``looming simulate``: the closed loop of section 5 in MuJoCo."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Optional

import typer

from ..core.results import LoomingError
from .common import stderr_console

__all__ = ["register"]


def simulate(
    episodes: int = typer.Option(10, "--episodes", help="number of seeded episodes"),
    obstacles: str = typer.Option("3-7", "--obstacles", help="cylinders per episode: a count (5) or a range (3-7) cycled over episodes"),
    seed: int = typer.Option(0, "--seed", help="seed of the first episode (episode i uses seed + i)"),
    perception: str = typer.Option("measured", "--perception", help="measured (from the camera), oracle (true looming and bearing) or none"),
    method: Optional[str] = typer.Option(None, "--method", help="looming method for measured perception (default: robust if available, else paper)"),
    moving: bool = typer.Option(False, "--moving", help="cylinders move at constant velocity"),
    video: Optional[Path] = typer.Option(None, "--video", help="write the camera view of the first episode as mp4"),
    plot: Optional[Path] = typer.Option(None, "--plot", help="write the top view of the first episode as PNG"),
    as_json: bool = typer.Option(False, "--json", help="print the summary as JSON"),
) -> None:
    """Fly the vehicle through textured cylinders: scan, fixate, rank by looming, steer between them."""
    from ..core.methods import method_class, parse_method_spec
    from ..sim import PERCEPTION_MODES, PerceptionConfig, SimConfig, summarize_episodes
    from ..sim.runs import episode_configs, parse_obstacles, record_episode

    if perception not in PERCEPTION_MODES:
        raise LoomingError(f"--perception must be one of {', '.join(PERCEPTION_MODES)}, got {perception!r}")
    if episodes < 1:
        raise LoomingError(f"--episodes must be >= 1, got {episodes}")
    if method is not None:
        method_class(parse_method_spec(method)[0])  # names the unknown method
    if plot is not None and plot.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise LoomingError(f"--plot must end in .png, .pdf or .svg, got {plot}")
    if video is not None and video.suffix.lower() != ".mp4":
        raise LoomingError(f"--video must end in .mp4, got {video}")
    lo_hi = parse_obstacles(obstacles)
    base = SimConfig(perception=PerceptionConfig(mode=perception, method=method))
    base = dataclasses.replace(base, world=dataclasses.replace(base.world, moving=moving))
    results = []
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    with Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
        TextColumn("{task.fields[last]}"), transient=True, console=stderr_console(),
    ) as bar:
        task = bar.add_task(f"simulate ({perception})", total=episodes, last="")
        for i, (s, cfg) in enumerate(episode_configs(base, episodes, seed, lo_hi)):
            r = record_episode(cfg, seed=s, video_path=video if i == 0 else None, plot_path=plot if i == 0 else None)
            results.append(r)
            bar.update(task, advance=1, last=f"seed {s}: {r.outcome}")
    summary = summarize_episodes(results)
    if as_json:
        typer.echo(json.dumps(summary))
        return
    for r in results:
        typer.echo(
            f"seed {r.seed}: {r.n_obstacles} cylinders, {r.outcome}, min clearance {r.min_clearance_m:.2f} m, "
            f"path ratio {r.path_ratio:.2f}, {r.time_s:.1f} s, {r.n_fixations} fixations"
        )
    typer.echo(
        f"{summary['successes']}/{summary['episodes']} reached the goal, {summary['collisions']} collisions, "
        f"{summary['steps_per_s']:.0f} steps/s" + (f"; top view {plot}" if plot else "") + (f"; video {video}" if video else "")
    )


def register(app: typer.Typer) -> None:
    app.command("simulate")(simulate)
