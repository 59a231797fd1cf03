import json
import subprocess
import sys

import pytest

from looming.cli import main


def test_approach_json(capsys, tmp_path):
    rc = main(["experiment", "approach", "--method", "paper", "--texture", "blobs", "--slant", "30", "--end-mm", "900", "--json", "--out", str(tmp_path)])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert d["texture"] == "blobs" and d["slant_deg"] == 30 and d["method"] == "paper"
    assert len(d["frames"]) == 6
    assert {"range_mm", "looming_true", "looming_est", "slant_est_deg", "valid"} <= set(d["frames"][1])
    assert set(d["summary"]) == {"median_rel_err", "p90_rel_err", "slant_mae_deg", "valid_fraction"}
    assert d["frames"][0]["looming_true"] == pytest.approx(20 / 1000)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["density_blobs_slant30_paper.png", "looming_blobs_slant30.png"]


def test_suite_writes_table(capsys, tmp_path):
    # a short approach (the plumbing is the point; the full one is benchmarks/robust_suite.py)
    # (the figures are the demo's test: the same suite_figures)
    rc = main(["experiment", "suite", "--method", "paper", "--textures", "dots", "--end-mm", "960", "--json", "--out", str(tmp_path), "--no-figures"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert [(r["slant_deg"], r["rotation_deg_per_step"]) for r in d["rows"]] == [(0, 0), (30, 0), (45, 0), (30, -1)]
    assert set(d["rows"][0]) == {"texture", "slant_deg", "rotation_deg_per_step", "method", "median_rel_err", "p90_rel_err", "slant_mae_deg", "valid_fraction"}
    assert (tmp_path / "suite.md").read_text().startswith("| texture")
    assert json.loads((tmp_path / "suite.json").read_text()) == d
    assert not (tmp_path / "figures").exists()


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--texture", "nope"], "unknown texture"),
        (["--texture", "/no/such/file.png"], "not found"),
        (["--step-mm", "0"], "step-mm"),
        (["--end-mm", "1200"], "end-mm"),
        (["--method", "nope"], "unknown method"),
        (["--window-px", "900"], "window"),
    ],
)
def test_bad_input_is_one_line_exit_2(capsys, tmp_path, args, needle):
    out = tmp_path / "out"
    rc = main(["experiment", "approach", "--out", str(out), *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()  # nothing half-written


def test_console_script_exit_code():
    r = subprocess.run([sys.executable, "-c", "from looming.cli import entry; entry()", "experiment", "approach", "--texture", "nope"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


def test_demo_writes_summary(capsys, tmp_path):
    rc = main(["demo", "--out", str(tmp_path), "--textures", "dots", "--method", "paper", "--no-sim", "--end-mm", "960"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "| dots | 0 |" in out
    assert (tmp_path / "summary.md").read_text().startswith("# looming demo")
    assert (tmp_path / "figures" / "looming_dots_slant0.png").stat().st_size > 1000


def test_main_keeps_exit_codes():
    import typer

    from looming.cli import app

    @app.command("_exit_probe", hidden=True)
    def _probe(code: int = 3) -> None:
        raise typer.Exit(code)

    try:
        assert main(["_exit_probe", "--code", "3"]) == 3
        assert main(["_exit_probe", "--code", "0"]) == 0
    finally:
        app.registered_commands[:] = [c for c in app.registered_commands if c.name != "_exit_probe"]
