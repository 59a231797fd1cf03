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


def _pct(v: float | None, missing: str = "none") -> str:
    """A fraction as a bare percentage: one decimal below 100 %, none above."""
    if v is None or not math.isfinite(v):
        return missing
    return f"{100 * v:.1f}" if 100 * abs(v) < 100 else f"{100 * v:.0f}"


def _pct_cell(v: float | None) -> str:
    """:func:`_pct` with its unit; "none" when there is no value."""
    return "none" if v is None or not math.isfinite(v) else f"{_pct(v)} %"


def _bold(text: str, on: bool) -> str:
    return f"**{text}**" if on else text


def _fa(s: dict) -> str:
    return "-" if not s.get("still_frames") else f"{s['false_alarms']}/{s['still_frames']}"


def _latency(s: dict) -> str:
    return format_value(s.get("median_latency_s"), digits=2, missing="n/a", unit=" s")


def _sigma(s: dict) -> str:
    v = s.get("within_2sigma")
    return "n/a" if v is None else f"{format_percent(v, 0, unit=' %')} of {s.get('sigma_frames', 0)}"


def _common_cells(s: dict) -> list[str]:
    """frame MiD, TSTTC MiD, TSTTC RTE, valid, false alarms, latency, within 2 sigma."""
    return [
        format_value(s.get("mid_1e4"), digits=1, missing="n/a"),
        format_value(s.get("tsttc_mid_1e4"), digits=1, missing="n/a"),
        format_percent(s.get("tsttc_rte"), 1, "n/a", " %"),
        format_percent(s.get("valid_fraction"), 0, unit=" %"),
        _fa(s),
        _latency(s),
        _sigma(s),
    ]


_COMMON_HEAD = "frame MiD x1e4 | TSTTC MiD x1e4 | TSTTC RTE | valid | false alarms | latency | within 2 sigma"
_COMMON_ALIGN = " ---: | ---: | ---: | ---: | ---: | ---: | ---: |"


def _label(s: dict) -> str:
    return f"{s['method']} (reference: the true ranges through the causal fit)" if s.get("reference") else str(s["method"])


def _mode_cell(s: dict) -> str:
    return "reference" if s.get("reference") else str(s.get("mode", ""))


def _bucket_cell(b: dict | None) -> str:
    if not b or not b.get("frames"):
        return "- (0)"
    return f"{format_value(b.get('mid_1e4'), digits=1, missing='n/a')} / {format_percent(b.get('rte'), 1, 'n/a', ' %')} ({b['frames']})"


def real_table_markdown(result: dict, detail: bool = True) -> str:
    """``looming evaluate``'s result (:func:`looming.evaluation.real.evaluate`) as markdown.

    One table per sequence (a row per method and mode: the median relative error of each point,
    then the sequence's pooled scores; the reference row last), the best method of each mode in
    bold (the lowest pooled median relative error; the reference never counts); then the summary
    pooled over every sequence, with each sequence's pooled median relative error.  With ``detail``
    also every row (sequence, method, point, mode) with TSTTC's buckets, and the buckets pooled.
    """
    seqs = result.get("sequences", [])
    rows = result["rows"]
    bucket_labels = None
    for s in result["summary"].values():
        bucket_labels = list(s.get("tsttc_buckets", {}) or [])
        break
    lines = [
        "Median relative error over the valid frames with |true looming| >= 0.02/s; frame MiD: the median of "
        "|ln(1 + L_est dt) - ln(1 + L_true dt)| x 1e4 per frame; TSTTC MiD and RTE: the means of 1e4 |ln s_est - ln s_true| "
        "(s = T / (T + 0.1 s)) and |T_est - T_true| / |T_true|, T = 1/L clipped to +-20 s; false alarms: still frames "
        "(|true| < 0.01/s) read above 0.05/s; latency: the median stated latency; within 2 sigma: the share of the frames "
        "stating a sigma whose truth lies within the estimate +- 2 sigma.  **Bold**: the best method of the mode "
        "(lowest pooled median relative error); the truth-causal reference is the floor and never counts.",
        "",
    ]
    for q in seqs:
        name = q["sequence"]
        gyro = "the gyro fed" if q.get("gyro") else "no gyro"
        lines += [f"### {name}", "", f"{q['n_frames']} frames, points {', '.join(map(str, q['points']))}; "
                  f"window {q['window_px']} px ({q.get('window_source', '')}); {gyro}.", ""]
        pts = q["points"]
        lines += [
            f"| mode | method | median rel. err, point {' / '.join(map(str, pts))} | pooled | {_COMMON_HEAD} |",
            "| --- | --- | --- | ---: |" + _COMMON_ALIGN,
        ]
        best = set(v for v in q.get("best", {}).values() if v is not None)
        for key, s in q["summary"].items():
            per = {r["point"]: r["median_rel_err"] for r in rows
                   if r["sequence"] == name and r["method"] == s["method"] and r["mode"] == s["mode"]}
            cells = " / ".join(_pct(per.get(p)) for p in pts) + " %"
            b = key in best
            lines.append(f"| {_mode_cell(s)} | {_bold(_label(s), b)} | {cells} | {_bold(_pct_cell(s['median_rel_err']), b)} | "
                         + " | ".join(_common_cells(s)) + " |")
        lines.append("")
    names = [q["sequence"] for q in seqs]
    lines += [f"### Pooled over {len(seqs)} sequence{'s' if len(seqs) != 1 else ''}", ""]
    lines += [
        "| mode | method | " + " | ".join(names) + f" | pooled | {_COMMON_HEAD} |",
        "| --- | --- |" + " ---: |" * (len(names) + 1) + _COMMON_ALIGN,
    ]
    best = set(v for v in result.get("best", {}).values() if v is not None)
    for key, s in result["summary"].items():
        per = [_pct_cell(q["summary"][key]["median_rel_err"]) if key in q["summary"] else "-" for q in seqs]
        b = key in best
        lines.append(f"| {_mode_cell(s)} | {_bold(_label(s), b)} | " + " | ".join(per) + f" | {_bold(_pct_cell(s['median_rel_err']), b)} | "
                     + " | ".join(_common_cells(s)) + " |")
    if detail:
        bl = bucket_labels or ["-20..0", "0..3", "3..6", "6..20"]
        bucket_head = " | ".join(f"T {lab} s" for lab in bl)
        lines += [
            "", "### TSTTC by true time to contact, pooled", "",
            "Each cell: MiD x1e4 / RTE (frames) over the scored frames whose clipped true T lies in the bucket.", "",
            f"| mode | method | {bucket_head} |", "| --- | --- |" + " ---: |" * len(bl),
        ]
        for s in result["summary"].values():
            bk = s.get("tsttc_buckets") or {}
            lines.append(f"| {_mode_cell(s)} | {_label(s)} | " + " | ".join(_bucket_cell(bk.get(lab)) for lab in bl) + " |")
        lines += [
            "", "### Every row", "",
            f"| sequence | mode | method | point | window | gyro | median rel. err | {_COMMON_HEAD} | {bucket_head} |",
            "| --- | --- | --- | ---: | ---: | --- | ---: |" + _COMMON_ALIGN + " ---: |" * len(bl),
        ]
        for r in rows:
            bk = r.get("tsttc_buckets") or {}
            win = "-" if r.get("window_px") is None else f"{r['window_px']} px"
            lines.append(
                f"| {r['sequence']} | {_mode_cell(r)} | {r['method']} | {r['point']} | {win} | {'yes' if r.get('gyro') else 'no'} | "
                f"{format_percent(r['median_rel_err'], 1, 'n/a', ' %')} | " + " | ".join(_common_cells(r)) + " | "
                + " | ".join(_bucket_cell(bk.get(lab)) for lab in bl) + " |"
            )
    return "\n".join(lines) + "\n"
