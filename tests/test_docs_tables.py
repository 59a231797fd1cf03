"""benchmarks/docs_tables.py: the README's and docs' tables come from docs/figures.json between markers."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("docs_tables", ROOT / "benchmarks" / "docs_tables.py")
dt = importlib.util.module_from_spec(spec)
spec.loader.exec_module(dt)


def _sec(**kw):
    return {"made_by": "benchmarks/docs_figures.py --only x", "date": "2026-01-01", "seconds": 60.0, "machine": {"loadavg_1min": 1.0}, **kw}


def test_a_marked_table_is_replaced_and_one_without_its_section_left_alone():
    given = {"method": "robust", "mode": "given", "reference": False, "median_rel_err": 0.15, "false_alarms": 0, "still_frames": 9,
             "within_2sigma": 0.8, "sigma_frames": 40, "median_latency_s": 0.25}
    tracked = {**given, "mode": "tracked", "median_rel_err": 0.3, "false_alarms": 1}
    ref = {"method": "truth-causal", "mode": "reference", "reference": True, "median_rel_err": 0.05, "false_alarms": 0, "still_frames": 9}
    summary = {"robust/given": given, "robust/tracked": tracked, "truth-causal": ref}
    doc = {"real": _sec(command="looming evaluate X", rows=[
        {"sequence": "s", "method": "robust", "mode": "given", "point": 0, "median_rel_err": 0.111},
        {"sequence": "s", "method": "robust", "mode": "given", "point": 1, "median_rel_err": 0.2},
        {"sequence": "s", "method": "truth-causal", "mode": "reference", "point": 0, "median_rel_err": 0.04},
        {"sequence": "s", "method": "truth-causal", "mode": "reference", "point": 1, "median_rel_err": 0.06},
    ], sequences=[{"sequence": "s", "n_frames": 50, "points": [0, 1], "window_px": 96, "window_source": "truth.json", "gyro": False,
                   "summary": summary, "best": {"given": "robust/given", "tracked": "robust/tracked"}}],
        summary=summary, best={"given": "robust/given", "tracked": "robust/tracked"})}
    text = "a\n<!-- figures:real -->\nold\n<!-- /figures:real -->\nb\n<!-- figures:sim -->\nkept\n<!-- /figures:sim -->\n"
    report: list[str] = []
    out = dt.apply(text, doc, report, "T.md")
    assert "\nold\n" not in out and "| given | **robust** | 11.1 / 20.0 % | **15.0 %** | 0/9 | 80 % of 40 | 0.25 s |" in out
    assert "| either | truth-causal (reference) | 4.0 / 6.0 % | 5.0 % | 0/9 | n/a | n/a |" in out
    assert "| tracked | **robust** | 30.0 % | **30.0 %** |" in out  # the pooled table: a column per sequence, then all of them
    assert "(`looming evaluate X`; `benchmarks/docs_figures.py --only x`, 2026-01-01, 1 min" in out
    assert "kept" in out and report == ["T.md: sim left alone (its section is not in the JSON)"]
    assert dt.apply(out, doc, [], "T.md") == out  # a second run changes nothing


def test_every_marker_in_the_readme_and_docs_names_a_known_table():
    for path in [ROOT / "README.md", *(ROOT / "docs").glob("*.md")]:
        text = path.read_text()
        opened = re.findall(r"(?<!`)<!-- figures:([\w-]+) -->", text)  # (a marker quoted in backticks is prose)
        assert set(opened) <= set(dt.TABLES), (path.name, opened)
        assert opened == re.findall(r"(?<!`)<!-- /figures:([\w-]+) -->", text), path.name
