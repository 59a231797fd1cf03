"""``looming experiment approach|suite`` and ``looming demo``."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Optional

import typer

from .types import LoomingError

__all__ = ["register"]

experiment_app = typer.Typer(help="The paper's section 4 experiments on exactly rendered planes.", no_args_is_help=True)


def _check_methods(methods: list[str]) -> list[str]:
    """Check each method spec (``name`` or ``name:key=value:...``); raises LoomingError naming a bad one."""
    from .methods import method_class, parse_method_spec

    for m in methods:
        method_class(parse_method_spec(m)[0])
    return methods


def _split(value: Optional[str]) -> list[str]:
    return [v.strip() for v in value.split(",") if v.strip()] if value else []


@experiment_app.command("approach")
def approach(
    texture: str = typer.Option("blobs", "--texture", help="texture name (brick, grass, gravel, blobs, dots, D<n>) or image path"),
    slant: float = typer.Option(0.0, "--slant", help="slant of the surface in degrees"),
    tilt: float = typer.Option(90.0, "--tilt", help="tilt direction in the image, degrees"),
    rotation_deg_per_step: float = typer.Option(0.0, "--rotation-deg-per-step", help="the surface turns by this much per step"),
    method: str = typer.Option("paper", "--method", help="estimation method, with options as name:key=value; comma-separate to compare several"),
    start_mm: float = typer.Option(1000.0, "--start-mm"),
    step_mm: float = typer.Option(20.0, "--step-mm"),
    end_mm: float = typer.Option(400.0, "--end-mm"),
    window_px: int = typer.Option(200, "--window-px"),
    slant_rate: str = typer.Option("external", "--slant-rate", help="external (encoder, the paper's protocol) or image"),
    out: Path = typer.Option(Path("results/approach"), "--out", help="folder for the figures"),
    as_json: bool = typer.Option(False, "--json", help="print the result as JSON"),
) -> None:
    """Render an approach, run the estimator causally, compare with ground truth, plot figs. 7-14."""
    from .experiments import ApproachScene, run_approach
    from .experiments.figures import plot_density, plot_looming

    methods = _check_methods(_split(method) or ["paper"])
    scene = ApproachScene(
        texture=texture, slant_deg=slant, tilt_deg=tilt, rotation_deg_per_step=rotation_deg_per_step,
        start_mm=start_mm, step_mm=step_mm, end_mm=end_mm, window_px=window_px,
    )
    rendered = scene.rendered()
    results = [run_approach(rendered, m, slant_rate=slant_rate) for m in methods]  # type: ignore[arg-type]
    tag = f"{results[0].texture}_slant{slant:g}" + (f"_rot{rotation_deg_per_step:+g}" if rotation_deg_per_step else "")
    plot_looming(results, out / f"looming_{tag}.png")
    plot_density(results[0], out / f"density_{tag}_{results[0].method}.png")
    if as_json:
        payload = results[0].to_dict() if len(results) == 1 else {"results": [r.to_dict() for r in results]}
        typer.echo(json.dumps(payload, indent=2))
    else:
        for r in results:
            s = r.summary
            typer.echo(
                f"{r.texture} slant {r.slant_deg:g} rot {r.rotation_deg_per_step:+g} {r.method}: "
                f"median rel err {_fmt(s['median_rel_err'])}, p90 {_fmt(s['p90_rel_err'])}, "
                f"slant MAE {_fmt(s['slant_mae_deg'], pct=False)} deg, valid {100 * s['valid_fraction']:.0f}%"
            )
        typer.echo(f"figures in {out}/")


def _fmt(x, pct: bool = True) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{100 * x:.1f}%" if pct else f"{x:.1f}"


def _default_textures() -> list[str]:
    from .textures import brodatz_names, embedded_texture_names

    return embedded_texture_names() + brodatz_names()


def _run_suite_cli(textures: list[str], methods: list[str], window_px: int, quiet: bool):
    from rich.progress import Progress

    from .experiments import run_suite, suite_cases

    total = len(textures) * len(suite_cases()) * len(methods)
    with Progress(transient=True, disable=quiet) as bar:
        task = bar.add_task("suite", total=total)
        rows, results = run_suite(textures, methods, window_px=window_px, keep_results=True, progress=lambda _r: bar.advance(task))
    return rows, results


@experiment_app.command("suite")
def suite(
    method: str = typer.Option("paper", "--method", "--methods", help="comma-separated methods"),
    textures: Optional[str] = typer.Option(None, "--textures", help="comma-separated textures (default: embedded + Brodatz plates present)"),
    window_px: int = typer.Option(200, "--window-px"),
    out: Optional[Path] = typer.Option(None, "--out", help="folder for suite.json, suite.md and figures"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Textures x slants {0, 30, 45} and a rotating tilted surface, one row per texture, case and method."""
    from .experiments.figures import suite_table_markdown
    from .io import atomic_write_json, atomic_write_text
    from .textures import load_texture

    methods = _check_methods(_split(method) or ["paper"])
    texs = _split(textures) or _default_textures()
    for t in texs:
        load_texture(t)  # fail early on an unknown texture
    rows, results = _run_suite_cli(texs, methods, window_px, quiet=as_json)
    payload = {"rows": [r.to_dict() for r in rows]}
    if out is not None:
        atomic_write_json(out / "suite.json", payload)
        atomic_write_text(out / "suite.md", suite_table_markdown(rows))
        _suite_figures(results, out)
    typer.echo(json.dumps(payload, indent=2) if as_json else suite_table_markdown(rows))


def _suite_figures(results, out: Path) -> list[Path]:
    """One looming figure per texture and case (all methods overlaid), one density figure per texture."""
    from .experiments.figures import plot_density, plot_looming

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
    return paths


def demo(
    out: Path = typer.Option(Path("results"), "--out", help="output folder"),
    method: Optional[str] = typer.Option(None, "--method", help="comma-separated methods (default: paper and robust)"),
    no_sim: bool = typer.Option(False, "--no-sim", help="skip the closed-loop episode"),
    textures: Optional[str] = typer.Option(None, "--textures", help="comma-separated textures (default: the embedded ones)"),
) -> None:
    """The suite on the embedded textures, figures and a markdown summary into OUT, the table printed."""
    from .experiments.figures import suite_table_markdown
    from .io import atomic_write_json, atomic_write_text
    from .methods import available_methods
    from .textures import embedded_texture_names

    t0 = time.time()
    methods = _check_methods(_split(method) or [m for m in ("paper", "robust") if m in available_methods()])
    texs = _split(textures) or embedded_texture_names()
    rows, results = _run_suite_cli(texs, methods, 200, quiet=False)
    table = suite_table_markdown(rows)
    atomic_write_json(out / "suite.json", {"rows": [r.to_dict() for r in rows]})
    _suite_figures(results, out)
    summary = [
        "# looming demo",
        "",
        "The paper's section 4 experiments on the embedded textures: approach from 1000 to 400 mm in 20 mm",
        "steps, 200 x 200 window, f = 800 px; slants 0/30/45 and a surface tilted 30 degrees turning",
        "1 degree per step (slant rate from the encoder). Errors are over the valid, causal estimates.",
        "",
        table,
        "Figures: `figures/looming_<texture>_slant<deg>.png` (calculated against actual looming, as figs. 9-14)",
        "and `figures/density_<texture>.png` (density against range, as figs. 7-8).",
    ]
    sim_line = None
    if not no_sim:
        try:
            from .sim import run_demo_episode  # type: ignore[attr-defined]
        except ImportError:
            run_demo_episode = None
        if run_demo_episode is not None:
            m = run_demo_episode(out / "sim")
            sim_line = f"closed loop: {json.dumps(m)}"
            summary += ["", "## Closed loop", "", f"One seeded episode: `{json.dumps(m)}`; top view in `sim/`."]
    atomic_write_text(out / "summary.md", "\n".join(summary) + "\n")
    typer.echo(table)
    if sim_line:
        typer.echo(sim_line)
    typer.echo(f"results in {out}/ ({time.time() - t0:.0f} s)")


def register(app: typer.Typer) -> None:
    app.add_typer(experiment_app, name="experiment")
    app.command("demo")(demo)
