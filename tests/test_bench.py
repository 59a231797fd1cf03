"""`looming bench`: the sequences it renders, its metrics, and the command (a tiny run)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from looming import LoomingError
from looming.cli import main
from looming.evaluation import bench as b
from looming.evaluation.figures import plot_bench


def test_redraw_discs_keeps_count_and_spacing_and_moves_the_share():
    rng = np.random.default_rng(3)
    from looming.synthetic.textures import make_blobs

    _, c0 = make_blobs(256, 5.0, rng=1)
    c1 = b.redraw_discs(c0, 0.3, 256, 24.0, rng)
    assert c1.shape == c0.shape
    moved = np.any(np.abs(c1 - c0) > 1e-9, axis=1).sum()
    assert 0.8 * round(0.3 * len(c0)) <= moved <= round(0.3 * len(c0))  # 30 % chosen; one with no free place may stay
    d = np.abs(c1[:, None] - c1[None])
    d = np.minimum(d, 256 - d)
    dist = np.sqrt((d**2).sum(-1)) + np.eye(len(c1)) * 1e9
    assert dist.min() >= 24.0 - 1e-9


def test_sequences_carry_exact_ground_truth():
    cfg = b.BenchConfig(textures=("blobs",), slants_deg=(0.0,), end_mm=900.0, conditions=("standard", "large_steps", "low_contrast"))
    seqs = {s.condition: s for s in b.bench_sequences(cfg)}
    st = seqs["standard"]
    assert list(st.range_mm) == [1000.0, 980.0, 960.0, 940.0, 920.0, 900.0]
    assert np.allclose(st.looming_true_per_s, 20.0 / st.range_mm)  # constant speed: L = v / R
    assert st.frames[0].dtype == np.uint8 and st.frames[0].shape == (512, 512)
    ls = seqs["large_steps"]
    assert list(ls.range_mm) == [1000.0, 900.0] and list(ls.t_s) == [0.0, 5.0]
    assert ls.log_scale_true[1] == pytest.approx(math.log(1000 / 900))
    assert np.array_equal(ls.frames[1], st.frames[5])  # the same rendered frames, every fifth
    lc = seqs["low_contrast"]
    win = (slice(156, 356), slice(156, 356))
    ratio = lc.frames[0][win].astype(float).std() / st.frames[0][win].astype(float).std()
    assert ratio == pytest.approx(0.1, abs=0.01)


def test_config_rejects_unknown_condition():
    with pytest.raises(LoomingError, match="unknown condition 'fog'"):
        b.BenchConfig(conditions=("fog",))


def test_bench_command_smoke(tmp_path, capsys):
    out = tmp_path / "bench"
    # the plumbing, on two conditions (the conditions' frames and truth have tests of their own)
    argv = ["bench", "--json", "--quiet", "--methods", "horn,paper", "--textures", "blobs", "--slants", "0", "--end-mm", "900",
            "--conditions", "standard,roll", "--out", str(out)]
    assert main(argv) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert {(r["method"], r["condition"]) for r in rows} == {(m, c) for m in ("horn", "paper") for c in ("standard", "roll")}
    for r in rows:
        assert set(r) >= {"method", "condition", "median_rel_err", "mid_err_1e4", "valid_fraction", "ms_per_frame"}
        assert 0.0 <= r["valid_fraction"] <= 1.0
    horn = {r["condition"]: r for r in rows if r["method"] == "horn"}
    # Horn's assumptions hold on the clean approach: a fraction of a percent, MiD error below 1 (x 1e-4)
    assert horn["standard"]["valid_fraction"] == 1.0 and horn["standard"]["median_rel_err"] < 0.01
    assert horn["standard"]["mid_err_1e4"] < 1.0
    assert sorted(p.name for p in out.iterdir()) == ["bench.json", "bench.md", "bench.png"]  # no temp files left
    saved = json.loads((out / "bench.json").read_text())
    assert len(saved["rows"]) == len(rows) and saved["config"]["end_mm"] == 900.0


def test_bench_temporal_runs_each_baseline_also_through_the_filter(capsys):
    """``--temporal``: each baseline (not the paper's or the default method, which have their own filters)
    also as ``NAME:temporal=true``, on the same frames."""
    argv = ["bench", "--json", "--quiet", "--methods", "horn,robust", "--textures", "blobs", "--slants", "0", "--end-mm", "900",
            "--conditions", "standard", "--temporal"]
    assert main(argv) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert [r["method"] for r in rows] == ["horn", "horn:temporal=true", "robust"]
    by = {r["method"]: r for r in rows}
    # Horn is exact on the clean approach either way (measured: 0.03 % plain, 0.04 % filtered)
    assert by["horn:temporal=true"]["valid_fraction"] > 0.8 and by["horn:temporal=true"]["median_rel_err"] < 0.01


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["bench", "--methods", "nosuch"], "nosuch"),
        (["bench", "--conditions", "fog"], "fog"),
        (["bench", "--slants", "a,b"], "--slants"),
        (["bench", "--end-mm", "2000"], "--end-mm"),
        (["bench", "--methods", "horn:bogus=1"], "bogus"),
        (["bench", "--methods", "horn:model"], "key=value"),
        (["bench", "--textures", "blobs,nosuchtexture"], "nosuchtexture"),
    ],
)
def test_bench_errors_are_one_line(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


def test_failed_plot_leaves_no_png(tmp_path, monkeypatch):
    import matplotlib.figure

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", boom)
    rows = [b.BenchRow("horn", "standard", 0.01, 2.0, 1.0, 10.0, 5)]
    with pytest.raises(OSError):
        plot_bench(rows, tmp_path / "bench.png")
    assert list(tmp_path.iterdir()) == []
