"""Write the tables the README and docs quote from ``docs/figures.json`` (``benchmarks/docs_figures.py``).

Usage::

    .venv/bin/python benchmarks/docs_tables.py [--json docs/figures.json] [--check]

Each table sits between ``<!-- figures:NAME -->`` and ``<!-- /figures:NAME -->``
in README.md or a file under docs/; the text between the markers is replaced by
the table made from the named section of the JSON (with the command and date
that made it).  A table whose section is absent is left alone and said so.
``--check`` changes nothing and exits 1 when a table would change.  The tables:

``paper-fair``  the paper's method on its plates under the conditions its authors had (section paper_fair)
``robust-suite`` the suite, both methods, every texture, and the robust method's cost (sections robust, speed)
``robust-rows``  the same suite per kind of row, slant errors, worst rows, targets (docs/robust.md)
``bench``        every method under every rendered condition (section bench)
``bench-rows``   the same run, one row per condition and method with MiD, validity and cost
``real``         ``looming evaluate`` on every shared real sequence, per sequence and pooled (section real)
``sim``          the closed-loop table (section sim)
``video-free``   the free-camera benchmark pooled per method; ``video-free-rows`` per sequence (section video)
``speed``        ``benchmarks/estimate_speed.py``: decoding, one point, a map, the method alone (section speed)
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]


def pct(v: float | None, nd: int = 1) -> str:
    return "none" if v is None else f"{100 * v:.{nd}f}"


def _made(sec: dict) -> str:
    return f"`{sec['made_by']}`, {sec['date']}, {sec['seconds'] / 60:.0f} min, load {sec['machine']['loadavg_1min']:g} at the end"


def paper_fair_table(doc: dict) -> str | None:
    sec = doc.get("paper_fair")
    if not sec or "rows" not in sec:
        return None
    rows = sec["rows"]
    names = {"D101": "cane (D101)", "D66": "plastic pellets (D66)", "D34": "steel net (D34, netting)", "D1": "woven wire (D1)"}

    def cell(tex: str, camera: str, variant: str, key: str = "median_rel_err") -> str:
        vals = []
        for slant in (0.0, 30.0, 45.0):
            rs = [r for r in rows if r["texture"] == tex and r["camera"] == camera and r["variant"] == variant
                  and r["slant_deg"] == slant and r["rotation_deg_per_step"] == 0]
            v = min((r[key] for r in rs if r[key] is not None), default=None)
            vals.append("none" if v is None else f"{100 * v:.0f}")
        return " / ".join(vals) + " %"

    lines = [
        "| plate | as printed (sharp camera, 0.15, components, per frame) | as printed, 3 points averaged | paper camera, Otsu on the first frame, transitions, 3 points | upper bound: paper camera, best fixed threshold in hindsight, transitions |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for tex in ("D101", "D66", "D34", "D1"):
        if not any(r["texture"] == tex for r in rows):
            continue
        otsu = cell(tex, "paper", "transitions, Otsu")
        close = all(v != "none" and int(v) <= 30 for v in otsu.rstrip(" %").split(" / "))  # "close to actual": bold
        lines.append(f"| {names[tex]} | {cell(tex, 'sharp', 'as printed')} | {cell(tex, 'sharp', 'as printed, 3-pt')} | "
                     f"{'**' + otsu + '**' if close else otsu} | {cell(tex, 'paper', 'transitions, hindsight')} |")
    return "\n".join(lines) + f"\n\n({_made(sec)}.)"


def _inf(v: float | None) -> float:
    """A suite figure for ranking: a row with no estimate is infinitely off."""
    return math.inf if v is None else v


def _suite_rows(rows: list[dict], method: str, rotating: bool) -> list[dict]:
    return [r for r in rows if r["method"] == method and (r["rotation_deg_per_step"] != 0) == rotating]


def _worst_row(rs: list[dict], key: str) -> dict | None:
    return max(rs, key=lambda r: _inf(r[key])) if rs else None


def robust_suite_table(doc: dict) -> str | None:
    sec = doc.get("robust")
    if not sec or "rows" not in sec:
        return None
    import statistics

    from looming.synthetic.textures import ISOTROPIC

    rows = sec["rows"]
    n_tex = len(sec["textures"])

    def sel(method: str, rot: bool) -> list[dict]:
        return _suite_rows(rows, method, rot)

    def worst(rs: list[dict], key: str) -> tuple[float | None, str]:
        r = _worst_row(rs, key)
        if r is None:
            return None, ""
        return r[key], f"{r['texture']}" + (f", slant {r['slant_deg']:g}" if r["rotation_deg_per_step"] == 0 else "")

    def med(rs: list[dict]) -> float | None:
        return statistics.median([_inf(r["median_rel_err"]) for r in rs]) if rs else None

    def deg(v: float | None, nd: int) -> str:
        return "none" if v is None else f"{v:.{nd}f} deg"

    def slant_rows(method: str, iso: bool) -> list[dict]:
        return [r for r in sel(method, False) if r["slant_deg"] in (30.0, 45.0) and (r["texture"] in ISOTROPIC) == iso]

    out = [f"| {n_tex} textures x 4 cases, 200 px window | paper | robust | target |", "| --- | ---: | ---: | ---: |"]
    out.append(f"| median of the row medians, translation rows (slant 0/30/45) | {pct(med(sel('paper', False)))}% | {pct(med(sel('robust', False)))}% | |")
    wp, _ = worst(sel("paper", False), "median_rel_err")
    wr, where = worst(sel("robust", False), "median_rel_err")
    out.append(f"| worst row median, translation rows | {pct(wp)}% | {pct(wr, 2)}% ({where}) | <= 5% |")
    wp, _ = worst(sel("paper", True), "median_rel_err")
    wr, where = worst(sel("robust", True), "median_rel_err")
    out.append(f"| worst row median, rotating rows (tilted 30, 1 deg/step, encoder rate) | {pct(wp)}% | {pct(wr, 2)}% ({where}) | <= 8% |")
    wp, _ = worst(slant_rows("paper", True), "slant_mae_deg")
    wr, where = worst(slant_rows("robust", True), "slant_mae_deg")
    out.append(f"| slant MAE at 30/45 deg, isotropic textures, worst row | {deg(wp, 1)} | {deg(wr, 2)} ({where}) | <= 3 deg |")
    wr, where = worst(slant_rows("robust", False), "slant_mae_deg")
    out.append(f"| slant MAE at 30/45 deg, the other textures, worst row | | {deg(wr, 1)} ({where}) | reported |")
    out.append(f"| `relative_scale`, magnification 1.02-2, worst | - | {pct(sec['relative_scale_worst'], 2)}% | <= 2% |")
    speed = doc.get("speed", {})
    r200 = speed.get("method", {}).get("200")
    if r200:
        ok = "met" if r200["median_ms"] <= 1.5 else "**not met**"
        out.append(f"| ms per frame at 200 px, one thread (`benchmarks/estimate_speed.py`, median of per-frame best) | | "
                   f"{r200['median_ms']:.2f} (mean {r200['mean_ms']:.2f}) | <= 1.5 ms: {ok} |")
    targets = "; ".join(f"{t['target']}: {'met' if t['pass'] else 'NOT met'} ({t['detail']})" for t in sec["targets"])
    cost = f" The cost row: {_made(speed)}." if r200 else ""
    return "\n".join(out) + f"\n\n({_made(sec)}. Targets: {targets}.{cost})"


def robust_rows_table(doc: dict) -> str | None:
    """The suite per method and kind of row, the slant errors, the worst rows and the targets (docs/robust.md)."""
    sec = doc.get("robust")
    if not sec or "rows" not in sec:
        return None
    import statistics

    from looming.synthetic.textures import ISOTROPIC

    rows = sec["rows"]
    inf = _inf

    out = ["| method | rows | n | median of row medians | worst row median | worst row p90 | rows within 5 % |", "| --- | --- | ---: | ---: | ---: | ---: | ---: |"]
    for m in ("paper", "robust"):
        for kind, rot in (("translation (slant 0/30/45)", False), ("rotating (30 deg, -1 deg/step, encoder)", True)):
            rs = _suite_rows(rows, m, rot)
            med = [inf(r["median_rel_err"]) for r in rs]
            p90 = [inf(r["p90_rel_err"]) for r in rs]
            out.append(f"| {m} | {kind} | {len(rs)} | {pct(statistics.median(med))}% | {pct(max(med))}% | {pct(max(p90))}% | {sum(v <= 0.05 for v in med)}/{len(rs)} |")
    iso = sorted({r["texture"] for r in rows} & set(ISOTROPIC))
    n_other = len({r["texture"] for r in rows}) - len(iso)
    out += ["", "Slant MAE in degrees, as the median over the rows / the worst row:", "",
            f"| method | slants 30/45, isotropic ({', '.join(iso)}) | slants 30/45, the other {n_other} | rotating rows |", "| --- | ---: | ---: | ---: |"]

    def mw(rs: list[dict]) -> str:
        v = [inf(r["slant_mae_deg"]) for r in rs]
        return f"{statistics.median(v):.1f} / {max(v):.1f}" if v else ""

    for m in ("paper", "robust"):
        tr = [r for r in rows if r["method"] == m and r["rotation_deg_per_step"] == 0 and r["slant_deg"] in (30.0, 45.0)]
        out.append(f"| {m} | {mw([r for r in tr if r['texture'] in ISOTROPIC])} | {mw([r for r in tr if r['texture'] not in ISOTROPIC])} | "
                   f"{mw([r for r in rows if r['method'] == m and r['rotation_deg_per_step'] != 0])} |")
    wt = _worst_row(_suite_rows(rows, "robust", False), "median_rel_err")
    wr = _worst_row(_suite_rows(rows, "robust", True), "median_rel_err")
    ws = _worst_row([r for r in _suite_rows(rows, "robust", False) if r["slant_deg"] in (30.0, 45.0)], "slant_mae_deg")
    out += ["", "The worst robust rows are:",
            f"- looming: {wt['texture']} at slant {wt['slant_deg']:g}, {pct(wt['median_rel_err'], 2)} %; {wr['texture']}, rotating, {pct(wr['median_rel_err'], 2)} %;",
            f"- slant at 30/45: {ws['texture']} at slant {ws['slant_deg']:g}, {ws['slant_mae_deg']:.1f} deg.", "",
            f"`relative_scale`, fronto-parallel, magnifications 1.02, 1.05, 1.1, 1.25, 1.5 and 2, both directions, all {len(sec['textures'])} textures: "
            f"worst error {pct(sec['relative_scale_worst'], 2)} %.", "", "Targets:"]
    out += [f"- {t['target']}: **{'met' if t['pass'] else 'not met'}** ({t['detail']});" for t in sec["targets"]]
    return "\n".join(out) + f"\n\n({_made(sec)}.)"


def bench_table(doc: dict) -> str | None:
    sec = doc.get("bench")
    if not sec or "rows" not in sec:
        return None
    rows = sec["rows"]
    methods = list(dict.fromkeys(r["method"] for r in rows))
    conds = list(dict.fromkeys(r["condition"] for r in rows))
    out = ["| condition | " + " | ".join(methods) + " |", "|---|" + "---:|" * len(methods)]

    def fmt(v: float | None) -> str:
        if v is None:
            return "no estimate"
        v = 100 * v
        return f"{v:.2f}" if v < 1 else (f"{v:.1f}" if v < 100 else f"{v:.0f}")

    labels = {
        "standard": "standard (1000 -> 400 mm, 20 mm steps)", "large_steps": "large_steps (every 5th frame)",
        "noise_blur": "noise_blur (8 grey levels, blur 0.5-2 px)", "roll": "roll (5 deg per frame)",
        "dynamic_texture": "dynamic_texture (30% of discs redrawn)", "low_contrast": "low_contrast (10%)",
        "handheld": "handheld (shake, blur, flicker, noise, JPEG)", "small_target": "small_target (a background in the window)",
    }
    for c in conds:
        by = {r["method"]: r for r in rows if r["condition"] == c}
        out.append(f"| {labels.get(c, c)} | " + " | ".join(fmt(by[m]["median_rel_err"]) if m in by else "" for m in methods) + " |")
    ms = {m: [r["ms_per_frame"] for r in rows if r["method"] == m and r.get("ms_per_frame") is not None] for m in methods}
    import statistics

    out.append("| ms per frame (median over conditions, this run, under its load) | " + " | ".join(f"{statistics.median(v):.1f}" if v else "" for v in ms.values()) + " |")
    return "\n".join(out) + f"\n\n(median relative looming error, %; {_made(sec)}.)"


def bench_rows_table(doc: dict) -> str | None:
    """Every row of the bench run: errors, MiD, validity and cost (docs/benchmark.md)."""
    sec = doc.get("bench")
    if not sec or "rows" not in sec:
        return None
    out = ["| condition | method | median rel. error (%) | MiD error (x1e4) | valid (%) | ms / frame |", "| --- | --- | ---: | ---: | ---: | ---: |"]

    def f(v: float | None, scale: float = 1.0) -> str:
        if v is None:
            return "-"
        v = scale * v
        return f"{v:.2f}" if v < 1 else (f"{v:.1f}" if v < 1000 else f"{v:.0f}")

    for r in sec["rows"]:
        out.append(f"| {r['condition']} | {r['method']} | {f(r['median_rel_err'], 100)} | {f(r.get('mid_err_1e4'))} | "
                   f"{100 * (r.get('valid_fraction') or 0):.0f} | {f(r.get('ms_per_frame'))} |")
    return "\n".join(out) + f"\n\n({_made(sec)}.)"


def real_table(doc: dict) -> str | None:
    """``looming evaluate`` on every shared real sequence (section real), as ``looming evaluate`` marks it:
    per sequence a row per mode and method (each point's median relative error, pooled, false alarms,
    within 2 sigma, latency; the best method of each mode in bold; the truth-causal reference once,
    never bold), then each method's pooled error per sequence and over all of them."""
    sec = doc.get("real")
    if not sec or "sequences" not in sec:
        return None
    from looming.evaluation.reports import _bold, _fa, _latency, _pct, _pct_cell, _sigma

    rows, seqs = sec["rows"], sec["sequences"]

    def ordered(summary: dict) -> list[tuple[str, dict]]:  # the reference last
        return sorted(summary.items(), key=lambda kv: bool(kv[1].get("reference")))

    def label(s: dict) -> tuple[str, str]:  # (mode, method)
        return ("either", f"{s['method']} (reference)") if s.get("reference") else (s["mode"], s["method"])

    out = ["Median relative error over the frames with |true looming| >= 0.02/s; false alarms: still frames (|true| < 0.01/s) "
           "read above 0.05/s; within 2 sigma: the share of the frames stating a sigma whose truth lies within the estimate "
           "+- 2 sigma; latency: the median stated latency.  truth-causal: the reference, the true ranges through the default "
           "method's causal fit (the floor; either mode).  **Bold**: the best method of the mode (lowest pooled error); "
           "the reference never counts.", ""]
    for q in seqs:
        name, pts = q["sequence"], q["points"]
        src = {"truth.json": "from its truth.json", "asked": "asked"}.get(q.get("window_source", ""), q.get("window_source", ""))
        out += [f"**{name}**: {q['n_frames']} frames, points {', '.join(map(str, pts))}, window {q['window_px']} px ({src}), "
                f"{'the gyro fed' if q.get('gyro') else 'no gyro'}.", "",
                f"| mode | method | point {' / '.join(map(str, pts))} | pooled | false alarms | within 2 sigma | latency |",
                "| --- | --- | --- | ---: | ---: | ---: | ---: |"]
        best = {v for v in q.get("best", {}).values() if v is not None}
        for key, s in ordered(q["summary"]):
            per = {r["point"]: r["median_rel_err"] for r in rows if r["sequence"] == name and r["method"] == s["method"] and r["mode"] == s["mode"]}
            b = key in best
            mode, method = label(s)
            out.append(f"| {mode} | {_bold(method, b)} | {' / '.join(_pct(per.get(p)) for p in pts)} % | {_bold(_pct_cell(s['median_rel_err']), b)} | "
                       f"{_fa(s)} | {_sigma(s)} | {_latency(s)} |")
        out.append("")
    names = [q["sequence"] for q in seqs]
    out += [f"Pooled median relative error, per sequence and over all {len(seqs)}:", "",
            "| mode | method | " + " | ".join(names) + " | all sequences |", "| --- | --- |" + " ---: |" * (len(names) + 1)]
    best = {v for v in sec.get("best", {}).values() if v is not None}
    for key, s in ordered(sec["summary"]):
        b = key in best
        mode, method = label(s)
        per = [_pct_cell(q["summary"][key]["median_rel_err"]) if key in q["summary"] else "-" for q in seqs]
        out.append(f"| {mode} | {_bold(method, b)} | " + " | ".join(per) + f" | {_bold(_pct_cell(s['median_rel_err']), b)} |")
    return "\n".join(out) + f"\n\n(`{sec['command']}`; {_made(sec)}.)"


def sim_table(doc: dict) -> str | None:
    sec = doc.get("sim")
    if not sec or "table" not in sec:
        return None
    misses = [r for r in sec["rows"] if r.get("meets_target") is False]
    note = "".join(
        f"\nTarget not met: {r['world']} {'moving' if r['moving'] else 'static'} {r['mode']} {r['successes']}/{r['episodes']} "
        f"({r['target']}; failed seeds {', '.join(str(s) for s, _ in r['failures'])}).\n"
        for r in misses
    )
    factors = sorted({r["range_factor"] for r in sec["rows"]})
    rf = f"`range_factor` {factors[0]:.1f} in every row" if len(factors) == 1 else f"`range_factor` {', '.join(f'{f:g}' for f in factors)}"
    return f"`{sec['command']}` (seeds 0-{sec['episodes_per_row'] - 1} in every row, 3 to 7 obstacles; {rf}; {_made(sec)}):\n\n{sec['table']}\n{note}"


def speed_table(doc: dict) -> str | None:
    sec = doc.get("speed")
    if not sec or "decode" not in sec:
        return None
    targets = {"1 point": 30.0, "1 + 16 points (--points 16)": 10.0}
    out = [
        "| run | frames/s (wall clock) | frames/s (CPU time) | ms/frame (wall) | target | robust, ms per point and frame in the pipeline | window (map window) | valid |",
        "| --- | ---: | ---: | ---: | ---: | ---: | --- | ---: |",
        f"| decoding alone (the floor) | {sec['decode']['best_fps']:.1f} | {sec['decode']['cpu_fps']:.1f} | {1000 / sec['decode']['best_fps']:.1f} | | | | |",
    ]
    for name, r in sec.items():
        if not (isinstance(r, dict) and name.startswith("1 ")):
            continue
        tgt = targets.get(name)
        mark = "" if tgt is None else (f">= {tgt:g}: met" if r["best_fps"] >= tgt else f">= {tgt:g}: **not met**")
        label = name.replace("(--", "(`--").replace(")", "`)") if "(--" in name else name
        win = f"{r['window_px']}" + (f" ({r['map_window_px']})" if r.get("map_window_px") else "")
        out.append(f"| {label} | {r['best_fps']:.1f} | {r['cpu_fps']:.1f} | {r['ms_per_frame']:.1f} | {mark} | {r['method_ms_per_point_frame']:.2f} | {win} | {100 * r['valid_fraction']:.0f}% |")
    out += ["", "| the robust method alone (`time_method`, one thread) | median ms/frame | mean ms/frame | target |", "| --- | ---: | ---: | ---: |"]
    for px, tgt in (("200", 0.5), ("96", 0.25)):
        m = sec.get("method", {}).get(px)
        if m:
            out.append(f"| {px} px window | {m['median_ms']:.2f} | {m['mean_ms']:.2f} | <= {tgt:g}: {'met' if m['median_ms'] <= tgt else '**not met**'} |")
    cli = sec.get("cli")
    if cli:
        out += ["", f"`looming estimate VIDEO --focal-px 1000` (start-up included): {cli['fps_with_startup']:.1f} frames/s, {cli['wall_s']:.1f} s for the {sec['1 point']['frames']} frames."]
    lb, la = sec.get("load_before", [None])[0], sec.get("load_after", [None])[0]
    return "\n".join(out) + f"\n\n({_made(sec)}; load average {lb:.1f} before the run and {la:.1f} after it.)"


def _free(doc: dict) -> tuple[dict, dict] | None:
    sec = doc.get("video")
    if not sec or "free_camera_benchmark" not in sec:
        return None
    return sec, sec["free_camera_benchmark"]


def video_free_table(doc: dict) -> str | None:
    """The free-camera benchmark pooled per method (docs/video.md)."""
    got = _free(doc)
    if got is None:
        return None
    sec, bench = got
    labels = {"robust": "`robust`", "paper": "`paper` (as printed: slant rate from the image)",
              "paper:use_image_slant_rate=False": "`paper`, `use_image_slant_rate=False`"}
    out = ["| method | tracked + virtual fixation | tracked, window off the axis (no virtual rotation) | perfect gimbal (point exactly centred) |",
           "| --- | ---: | ---: | ---: |"]
    for m, d in bench["methods"].items():
        e = d["median_rel_err"]
        v = f"**{pct(e['virtual'])}%**" if m == "robust" else f"{pct(e['virtual'])}%"
        out.append(f"| {labels.get(m, m)} | {v} | {pct(e['plain'])}% | {pct(e['centred'])}% |")
    return "\n".join(out) + f"\n\n(`{sec['free_camera_command']}`; {_made(sec)}.)"


def video_free_rows_table(doc: dict) -> str | None:
    """The free-camera benchmark per sequence for ``robust`` (docs/video.md)."""
    got = _free(doc)
    if got is None or "robust" not in got[1]["methods"]:
        return None
    sec, bench = got
    motions = set(bench["motions"])
    rows = bench["methods"]["robust"]["sequences"]
    out = ["| texture | motion | max drift | max tracking error | virtual | plain | centred |", "| --- | --- | ---: | ---: | ---: | ---: | ---: |"]

    def line(r: dict) -> str:
        return (f"| {r['texture']} | {r['motion']} | {r['max_drift_px']:.0f} px | {r['max_track_err_px']:.2f} px | "
                f"{pct(r['median_rel_err_virtual'])}% | {pct(r['median_rel_err_plain'])}% | {pct(r['median_rel_err_centred'])}% |")

    out += [line(r) for r in rows if r["motion"] in motions]
    hard = [r for r in rows if r["motion"] not in motions]
    if hard:
        out.append("| *beyond the target, not pooled:* | | | | | | |")
        out += [line(r) for r in hard]
    return "\n".join(out) + f"\n\n({_made(sec)}.)"


TABLES: dict[str, Callable[[dict], str | None]] = {
    "paper-fair": paper_fair_table, "robust-suite": robust_suite_table, "robust-rows": robust_rows_table, "bench": bench_table, "bench-rows": bench_rows_table, "real": real_table, "sim": sim_table, "speed": speed_table, "video-free": video_free_table, "video-free-rows": video_free_rows_table,
}


def apply(text: str, doc: dict, report: list[str], where: str) -> str:
    def repl(m: re.Match) -> str:
        name = m.group(1)
        fn = TABLES.get(name)
        if fn is None:
            report.append(f"{where}: unknown table {name!r}")
            return m.group(0)
        table = fn(doc)
        if table is None:
            report.append(f"{where}: {name} left alone (its section is not in the JSON)")
            return m.group(0)
        return f"<!-- figures:{name} -->\n{table.strip()}\n<!-- /figures:{name} -->"

    # (a marker quoted in backticks is prose, not a marker)
    return re.sub(r"(?<!`)<!-- figures:([\w-]+) -->.*?(?<!`)<!-- /figures:\1 -->", repl, text, flags=re.S)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=ROOT / "docs" / "figures.json")
    ap.add_argument("--check", action="store_true", help="change nothing; exit 1 when a table would change")
    a = ap.parse_args(argv)
    doc = json.loads(a.json.read_text())
    changed, report = [], []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        old = path.read_text()
        new = apply(old, doc, report, path.name)
        if new != old:
            changed.append(path.name)
            if not a.check:
                path.write_text(new)
    for line in report:
        print(line)
    print(("would change: " if a.check else "changed: ") + (", ".join(changed) or "nothing"))
    return 1 if (a.check and changed) else 0


if __name__ == "__main__":
    sys.exit(main())
