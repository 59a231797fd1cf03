"""Tables and number formatting of the evaluation: one formatter for every report."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

if TYPE_CHECKING:  # pragma: no cover
    from .bench import BenchRow
    from .suite import SuiteRow

__all__ = ["format_value", "format_percent", "suite_table_markdown", "bench_table_markdown"]


def format_value(x: float | None, scale: float = 1.0, digits: int | None = None, missing: str = "-", unit: str = "") -> str:
    """``x * scale`` with ``digits`` decimals (None: two below 1, one above) and ``unit``;
    ``missing`` for None or a non-finite value."""
    if x is None or not math.isfinite(x):
        return missing
    v = x * scale
    d = digits if digits is not None else (2 if abs(v) < 1.0 else 1)
    return f"{v:.{d}f}{unit}"


def format_percent(x: float | None, digits: int | None = None, missing: str = "-", unit: str = "") -> str:
    """A fraction as a percentage (:func:`format_value` with scale 100)."""
    return format_value(x, 100.0, digits, missing, unit)


def suite_table_markdown(rows: Sequence["SuiteRow"]) -> str:
    """The suite as a markdown table, one row per texture, case and method."""
    lines = [
        "| texture | slant (deg) | rotation (deg/step) | method | median rel. err | p90 rel. err | slant MAE (deg) | valid |",
        "| --- | ---: | ---: | --- | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(
            f"| {r.texture} | {r.slant_deg:g} | {r.rotation_deg_per_step:+g} | {r.method} | "
            f"{format_percent(r.median_rel_err, 1, 'n/a', '%')} | {format_percent(r.p90_rel_err, 1, 'n/a', '%')} | "
            f"{format_value(r.slant_mae_deg, digits=1, missing='n/a')} | {format_percent(r.valid_fraction, 0, unit='%')} |"
        )
    return "\n".join(lines) + "\n"


def bench_table_markdown(rows: Sequence["BenchRow"]) -> str:
    """The bench rows as a Markdown table (errors in %, MiD x 1e4, valid in %, ms)."""
    lines = [
        "| condition | method | median rel. error (%) | MiD error (x1e4) | valid (%) | ms / frame |",
        "| --- | --- | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(
            f"| {r.condition} | {r.method} | {format_percent(r.median_rel_err)} | {format_value(r.mid_err_1e4)} | "
            f"{format_percent(r.valid_fraction, 0)} | {format_value(r.ms_per_frame, digits=1)} |"
        )
    return "\n".join(lines) + "\n"


def demo_summary_markdown(table: str, scene: dict, closed_loop: dict | None = None) -> str:
    """``summary.md`` of ``looming demo``: the suite table and, when run, the closed-loop episode."""
    import json

    lines = [
        "# looming demo",
        "",
        f"The paper's section 4 experiments on the embedded textures: approach from {scene['start_mm']:g} to "
        f"{scene['end_mm']:g} mm in {scene['step_mm']:g} mm",
        f"steps, {scene['window_px']} x {scene['window_px']} window, f = 800 px; slants 0/30/45 and a surface tilted "
        "30 degrees turning",
        "1 degree per step (slant rate from the encoder). Errors are over the valid, causal estimates.",
        "",
        table,
        "Figures: `figures/looming_<texture>_slant<deg>.png` (calculated against actual looming, as figs. 9-14)",
        "and `figures/density_<texture>.png` (density against range, as figs. 7-8).",
    ]
    if closed_loop is not None:
        lines += ["", "## Closed loop", "", f"One seeded episode: `{json.dumps(closed_loop)}`; top view in `sim/`."]
    return "\n".join(lines) + "\n"
