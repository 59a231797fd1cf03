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
    doc = {"real": _sec(command="looming evaluate X", rows=[
        {"method": "robust", "mode": "given", "point": 0, "median_rel_err": 0.111},
        {"method": "robust", "mode": "given", "point": 1, "median_rel_err": 0.2},
    ], summary={"robust/given": {"median_rel_err": 0.15, "false_alarm_rate": 0.0}, "robust/tracked": {"median_rel_err": 0.3, "false_alarm_rate": 0.01}})}
    text = "a\n<!-- figures:real -->\nold\n<!-- /figures:real -->\nb\n<!-- figures:sim -->\nkept\n<!-- /figures:sim -->\n"
    report: list[str] = []
    out = dt.apply(text, doc, report, "T.md")
    assert "old" not in out and "| robust | 11.1 % / 20.0 % | 15.0 % | 0.0 % | 30.0 % | 1.0 % |" in out
    assert "(`looming evaluate X`; `benchmarks/docs_figures.py --only x`, 2026-01-01, 1 min" in out
    assert "kept" in out and report == ["T.md: sim left alone (its section is not in the JSON)"]
    assert dt.apply(out, doc, [], "T.md") == out  # a second run changes nothing


def test_every_marker_in_the_readme_and_docs_names_a_known_table():
    for path in [ROOT / "README.md", *(ROOT / "docs").glob("*.md")]:
        text = path.read_text()
        opened = re.findall(r"(?<!`)<!-- figures:([\w-]+) -->", text)  # (a marker quoted in backticks is prose)
        assert set(opened) <= set(dt.TABLES), (path.name, opened)
        assert opened == re.findall(r"(?<!`)<!-- /figures:([\w-]+) -->", text), path.name
