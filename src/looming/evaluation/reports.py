"""Tables and number formatting of the evaluation: one formatter for every report."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

if TYPE_CHECKING:  # pragma: no cover
    from .bench import BenchRow
    from .suite import SuiteRow

__all__ = [
    "format_value",
    "format_percent",
    "suite_table_markdown",
    "bench_table_markdown",
    "scale_table_markdown",
    "suite_summary_row",
    "demo_summary_markdown",
    "real_table_markdown",
]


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


def scale_table_markdown(rows: Sequence[dict]) -> str:
    """:func:`looming.evaluation.scale.scale_rows` as a table: error a -> b per magnification, worst both ways."""
    texs = list(dict.fromkeys(r["texture"] for r in rows))
    scales = list(dict.fromkeys(r["true"] for r in rows))
    lines = ["| texture | " + " | ".join(f"{m:g}" for m in scales) + " | worst (a->b, b->a) |", "| --- |" + " ---: |" * (len(scales) + 1)]
    for t in texs:
        rs = [r for r in rows if r["texture"] == t]
        cells = [format_percent(r["err"], 2, "invalid", "%") for r in rs]
        errs = [e for r in rs for e in (r["err"], r["err_inverse"])]
        worst = "invalid" if any(e is None for e in errs) else format_percent(max(errs), 2, unit="%")
        lines.append(f"| {t} | " + " | ".join(cells) + f" | {worst} |")
    return "\n".join(lines) + "\n"


def suite_summary_row(rows: Sequence["SuiteRow"], method: str) -> dict:
    """One method's suite rows in a line: median and worst row median, rows within 5 %,
    median slant MAE at slants 30/45 under translation, mean valid fraction."""
    import numpy as np

    rs = [r for r in rows if r.method == method]
    med = np.array([np.inf if r.median_rel_err is None else r.median_rel_err for r in rs])
    sl = [r.slant_mae_deg for r in rs if r.slant_deg in (30.0, 45.0) and r.rotation_deg_per_step == 0 and r.slant_mae_deg is not None]
    return {
        "method": method,
        "median_of_row_medians": float(np.median(med)) if rs else None,
        "worst_row_median": float(np.max(med)) if rs else None,
        "rows_within_5pct": int(np.sum(med <= 0.05)),
        "rows": len(rs),
        "slant_mae_30_45_deg": float(np.median(sl)) if sl else None,
        "valid_fraction": float(np.mean([r.valid_fraction for r in rs])) if rs else None,
    }


def real_table_markdown(result: dict) -> str:
    """``looming evaluate``'s result as markdown: one row per sequence, method, point and mode, then the
    summary per method (every frame of its rows pooled)."""
    lines = [
        "| sequence | mode | method | point | median rel. err | MiD x 1e4 | valid | false alarms |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in result["rows"]:
        fa = "-" if r["false_alarm_rate"] is None else f"{r['false_alarms']}/{r['still_frames']}"
        lines.append(
            f"| {r['sequence']} | {r['mode']} | {r['method']} | {r['point']} | {format_percent(r['median_rel_err'], 1, 'n/a', '%')} | "
            f"{format_value(r['mid_1e4'], digits=1, missing='n/a')} | {format_percent(r['valid_fraction'], 0, unit='%')} | {fa} |"
        )
    lines += ["", "| method | median rel. err | MiD x 1e4 | valid | false alarm rate |", "| --- | ---: | ---: | ---: | ---: |"]
    for m, s in result["summary"].items():
        lines.append(
            f"| {m} | {format_percent(s['median_rel_err'], 1, 'n/a', '%')} | {format_value(s['mid_1e4'], digits=1, missing='n/a')} | "
            f"{format_percent(s['valid_fraction'], 0, unit='%')} | {format_percent(s['false_alarm_rate'], 1, '-', '%')} |"
        )
    return "\n".join(lines) + "\n"
