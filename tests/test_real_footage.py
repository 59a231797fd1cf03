"""Looming on real footage (`looming evaluate` on the KITTI lead car) and the rendered conditions that
look like it (hand-held camera, a small target in front of a background): the parts of the robust
method that make it hold there, each against a known answer."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from looming import Camera, LoomingEstimator
from looming.cli import main
from looming.core.kinematics import fit_looming
from looming.evaluation import bench as b
from looming.evaluation.real import evaluate, frame_scores, load_sequence, run_point, score_series
from looming.synthetic.conditions import bench_sequences
from looming.synthetic.scenes import ApproachScene
from looming.video.estimator import VideoLoomingEstimator
from looming.video.tracking import TrackerConfig

KITTI = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "kitti_leadcar"


def kitti_or_skip() -> Path:
    if not (KITTI / "truth.json").is_file():
        pytest.skip(f"real footage not found: {KITTI} is absent (../shared/data/real/kitti_leadcar)")
    return KITTI


# --- the temporal model -----------------------------------------------------------------


def test_fit_looming_is_exact_at_constant_speed_and_constant_acceleration():
    R = lambda t: 1000.0 - 20.0 * t  # noqa: E731
    pairs = [(k - 4.0, float(k), math.log(R(k - 4) / R(k))) for k in range(4, 10)]
    for model in ("constant_speed", "constant_acceleration"):
        assert fit_looming(pairs, 9.0, model)[0] == pytest.approx(20.0 / R(9.0), rel=1e-9)
    # braking: R = 8 - 0.7 t + 0.2 t^2 (m), 10 Hz, one keyframe and pairs of growing baseline
    R2 = lambda t: 8.0 - 0.7 * t + 0.2 * t * t  # noqa: E731
    L2 = -(-0.7 + 0.4 * 1.0) / R2(1.0)
    pairs = [(0.5, 0.5 + 0.1 * j, math.log(R2(0.5) / R2(0.5 + 0.1 * j))) for j in range(1, 6)]
    assert fit_looming(pairs, 1.0, "constant_acceleration")[0] == pytest.approx(L2, rel=1e-6)
    assert abs(fit_looming(pairs, 1.0, "constant_speed")[0] / L2 - 1) > 0.1  # the constant-speed model lags


def test_fit_looming_rejects_an_outlier():
    R = lambda t: 1000.0 - 20.0 * t  # noqa: E731
    pairs = [(k - 2.0, float(k), math.log(R(k - 2) / R(k))) for k in range(2, 10)]
    pairs[4] = (pairs[4][0], pairs[4][1], pairs[4][2] + 0.05)  # one blurred frame's match
    L, _, w = fit_looming(pairs, 9.0, "constant_speed")
    assert L == pytest.approx(20.0 / R(9.0), rel=2e-3)
    assert w[4] < 0.2 and np.all(np.delete(w, 4) > 0.9)


def test_the_fits_short_median_is_numpys_to_the_bit():
    from looming.core.kinematics import _median

    rng = np.random.default_rng(3)
    for n in list(range(1, 17)) * 40:
        a = np.abs(rng.normal(0.0, rng.choice([1e-6, 1e-3, 1.0]), n))
        if rng.random() < 0.2:
            a[: n // 2] = a[0]  # ties
        assert np.float64(_median(a)).tobytes() == np.float64(np.median(a)).tobytes()
    assert math.isnan(_median(np.array([1.0, np.nan, 2.0])))
    with pytest.warns(RuntimeWarning):  # NumPy's own 'mean of empty slice'
        assert math.isnan(_median(np.zeros(0)))


@pytest.mark.parametrize("pairs, t_now, model, recency, looming_hex, beta_hex", [
    # the values of fit_looming before its per-call overhead was removed (commit 10fa3d5)
    ([(0.0, 1.0, 0.0201), (0.0, 2.0, 0.0405), (0.0, 3.0, 0.0622), (3.0, 4.0, 0.0209)], 4.0, "constant_speed", 0.6, "0x1.637443c47e5f8p-6", "0x0.0p+0"),
    ([(0.0, 1.0, 0.0201), (0.0, 2.0, 0.0905), (0.0, 3.0, 0.0622), (3.0, 4.0, 0.0209), (3.0, 5.0, 0.0431)], 5.0, "constant_speed", 1.0, "0x1.73fe61397aaf9p-6", "0x0.0p+0"),
    ([(0.5, 0.6, 0.006153277281631694), (0.5, 0.7, 0.012120003616549128), (0.5, 0.8, 0.017191497110061044), (0.5, 0.9, 0.022159718064732256),
      (0.5, 1.0, 0.02621730831737336)], 1.0, "constant_acceleration", 1.0, "0x1.44ebc6fa5bf94p-5", "0x1.bca8918367263p-6"),
    ([(0.0, 1.0, 0.02), (2.0, 1.5, 0.01), (1.0, 2.0, float("nan")), (1.0, 3.0, 0.041)], 3.0, "constant_speed", 0.6, "0x1.5718159a8b516p-6", "0x0.0p+0"),
])
def test_fit_looming_gives_its_earlier_values(pairs, t_now, model, recency, looming_hex, beta_hex):
    # the same bits on the machine that stored them; a 1e-12 margin for other CPUs' NumPy log
    L, beta, _ = fit_looming(pairs, t_now, model, 2.5, recency=recency)
    assert L == pytest.approx(float.fromhex(looming_hex), rel=1e-12, abs=0)
    assert beta == pytest.approx(float.fromhex(beta_hex), rel=1e-12, abs=1e-300)


# --- the image's slant rate only on evidence of turning -------------------------------------


def _run(scene, method="robust", rate=None, **opts):
    est = LoomingEstimator(scene.camera, scene.window_px, method=method, **opts)
    out = []
    for f in scene.frames():
        e = est.update(f.image, f.t_s, slant_rate_rad_s=f.slant_rate_rad_s if rate == "encoder" else None)
        out.append((f, e))
    return out


def _median_err(res):
    return float(np.median([abs(e.looming_per_s - f.looming_true_per_s) / f.looming_true_per_s for f, e in res if e.valid]))


def test_a_turning_surface_is_seen_turning_without_an_encoder():
    """Tilted 30 deg and turning 1 deg per step (fig. 14) with no encoder: the strain says it turns, so
    eq. (13)'s slant term comes from the image; dropping it (use_image_slant_rate=False) costs accuracy."""
    scene = ApproachScene("blobs", slant_deg=30.0, rotation_deg_per_step=-1.0, end_mm=700.0, supersample=2).rendered()
    with_rate = _median_err(_run(scene))
    without = _median_err(_run(scene, use_image_slant_rate=False))
    assert with_rate < 0.04
    assert with_rate < 0.7 * without


def test_a_still_surface_is_not_seen_turning():
    """A translating slanted plane: the image's strain is noise, the slant term stays out, and the
    estimate is the one with the term switched off."""
    scene = ApproachScene("gravel", slant_deg=30.0, end_mm=800.0, supersample=2).rendered()
    a = _run(scene)
    b_ = _run(scene, use_image_slant_rate=False)
    assert [e.looming_per_s for _, e in a] == [e.looming_per_s for _, e in b_]


# --- the rendered conditions that look like real footage --------------------------------------


@pytest.fixture(scope="module")
def real_like_sequences():
    cfg = b.BenchConfig(conditions=("handheld", "small_target"), textures=("gravel",), slants_deg=(0.0,), end_mm=860.0, supersample=2)
    return {s.condition: s for s in bench_sequences(cfg)}, cfg


def test_handheld_and_small_target_carry_exact_ground_truth(real_like_sequences):
    seqs, cfg = real_like_sequences
    hh, st = seqs["handheld"], seqs["small_target"]
    scene = ApproachScene("gravel", end_mm=860.0)
    # the camera only turns about its centre: the range to the fixated point is the scene's
    assert np.allclose(hh.range_mm, [scene.range_at(t) for t in hh.t_s])
    assert np.allclose(hh.looming_true_per_s, 20.0 / hh.range_mm, rtol=1e-6)
    # the fixated point jumps: a 0.5-2 deg turn moves it 7-28 px, never more than twice that from the centre
    d = np.hypot(*(hh.fixation_xy - np.array(cfg.camera.principal_point)).T)
    jumps = np.hypot(*np.diff(hh.fixation_xy, axis=0).T)
    assert d.max() < 2 * 800 * math.tan(math.radians(2.0)) + 1 and jumps.max() > 5.0
    assert all(f.dtype == np.uint8 for f in hh.frames)
    # the small target: a disc covering 20 % of the window at the first frame, over a background
    f0 = st.frames[0].astype(float)
    c = cfg.camera.principal_point
    w = cfg.window_px
    win = f0[int(c[1] - w / 2): int(c[1] + w / 2), int(c[0] - w / 2): int(c[0] + w / 2)]
    assert win.std() > 10  # textured everywhere: target and background
    assert len(st.frames) < len(hh.frames) + 1 and np.allclose(st.looming_true_per_s, 20.0 / st.range_mm, rtol=1e-6)


def test_robust_holds_on_the_hand_held_and_small_target_conditions(real_like_sequences):
    """Targets (bench, full size): the default method the best or within 1.2x of it; here, on a short
    run, within 5 % median on both (seen: about 1-2 %)."""
    seqs, cfg = real_like_sequences
    for cond, seq in seqs.items():
        recs = b.run_sequence(seq, "robust", cfg)
        err = [r["rel_err"] for r in recs if r["scored"] and r["valid"]]
        assert np.median(err) < 0.05, cond


# --- real footage ---------------------------------------------------------------------------


def test_scores_by_hand():
    t = np.arange(6) * 0.1
    true = np.array([0.1, 0.1, 0.1, 0.005, 0.0, 0.0])
    est = np.array([np.nan, 0.11, 0.09, 0.06, 0.01, np.nan])
    s = score_series(est, true, t)
    assert s["median_rel_err"] == pytest.approx(0.1)  # the two frames with |true| >= 0.02
    assert s["valid_fraction"] == pytest.approx(4 / 5)  # from the second frame on
    assert s["false_alarms"] == 1 and s["still_frames"] == 3 and s["false_alarm_rate"] == pytest.approx(1 / 3)
    parts = frame_scores(est, true, t)
    assert parts["mid"][0] == pytest.approx(abs(math.log1p(0.011) - math.log1p(0.01)) * 1e4)


def test_bad_sequence_folders_are_one_line_errors(tmp_path, capsys):
    assert main(["evaluate", str(tmp_path / "nope")]) == 2
    (tmp_path / "empty").mkdir()
    assert main(["evaluate", str(tmp_path / "empty")]) == 2
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "truth.json").write_text("{not json")
    assert main(["evaluate", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("error: ") for line in err)


@pytest.mark.parametrize("patch, needle", [
    ({"timestamps_s": 5}, "timestamps_s must be a list"),
    ({"points": {"a": 1}}, "points must be a list"),
    ({"focal_px": "12"}, "focal_px must be a pair (x, y) of numbers"),
    ({"focal_px": [10**400, 1]}, "focal_px[0] must be finite"),
    ({"focal_px": [0, 0]}, "focal_px must be positive"),
    ({"principal_point_px": [1.0, None]}, "principal_point_px[1] must be a number"),
    ({"first_uv": None}, "no position in the first frame"),
])
def test_malformed_truth_files_are_one_line_errors(tmp_path, capsys, patch, needle):
    import cv2

    (tmp_path / "frames").mkdir()
    for i in range(3):
        cv2.imwrite(str(tmp_path / "frames" / f"{i:03d}.png"), np.full((40, 60), 128, np.uint8))
    doc = {"timestamps_s": [0.0, 0.1, 0.2], "focal_px": [50.0, 50.0], "principal_point_px": [30.0, 20.0],
           "points": [{"id": 0, "uv": [[30, 20]] * 3, "range_m": [5.0, 4.9, 4.8], "looming_per_s": [0.2] * 3}]}
    if "first_uv" in patch:
        doc["points"][0]["uv"][0] = None
    else:
        doc.update(patch)
    (tmp_path / "truth.json").write_text(json.dumps(doc))
    assert main(["evaluate", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and needle in err[0], err


def test_unknown_point_ids_are_one_line_errors(capsys):
    src = kitti_or_skip()
    assert main(["evaluate", str(src), "--max-frames", "3", "--points", "0,9"]) == 2
    assert main(["evaluate", str(src), "--max-frames", "3", "--points", "zero"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "no point 9 (its points: 0, 1, 2, 3)" in err[0] and "integer ids" in err[1], err


def test_robust_on_the_kitti_lead_car():
    """The default method, the true track of two points, 64 px window, frames 0-59: measured 4.8 %
    and 6.0 % median relative error with the direct refinement, 11.9 % and 13.4 % with the spectrum
    alone (``direct_refine=False``); held here at 8 %, and the refinement must beat the spectrum."""
    seq = load_sequence(kitti_or_skip(), max_frames=60)
    for p in seq.points[:2]:
        r = run_point(seq, p, "robust", 64, "given")
        s = score_series(r["looming_per_s"], p.looming_per_s, seq.t_s)
        assert s["median_rel_err"] < 0.08, p.id
        assert s["valid_fraction"] > 0.95
        r0 = run_point(seq, p, "robust:direct_refine=false", 64, "given")
        assert s["median_rel_err"] < score_series(r0["looming_per_s"], p.looming_per_s, seq.t_s)["median_rel_err"], p.id


def test_the_direct_refinement_holds_at_128_px_on_the_kitti_lead_car():
    """At 128 px (the car's rear is about 130 px wide: road and background in the window) the
    spectrum alone read 22.6 % / 34.8 % on points 0 and 2 (frames 0-59), the refinement 14.0 % /
    10.3 %; held at 20 % here, and the refinement must beat the spectrum by a third."""
    seq = load_sequence(kitti_or_skip(), max_frames=60)
    for pid in (0, 2):
        p = seq.points[pid]
        s = score_series(run_point(seq, p, "robust", 128, "given")["looming_per_s"], p.looming_per_s, seq.t_s)
        s0 = score_series(run_point(seq, p, "robust:direct_refine=false", 128, "given")["looming_per_s"], p.looming_per_s, seq.t_s)
        assert s["median_rel_err"] < 0.20 and s["median_rel_err"] < 0.67 * s0["median_rel_err"], (pid, s, s0)


def test_robust_tracked_on_the_kitti_lead_car_follows_the_car_not_the_road():
    """The full video path from each point's first position, 64 px window, frames 0-59: the
    tracking patch is the measuring window (measured 5.4 % on point 0 and 6.1 % on point 2, low
    on the car beside the road); the former 160 px patch took in the road and the background
    and drifted (8.9 % and 11.7 %).  Held at 8 % here, and the window's patch must beat the 160 px one."""
    seq = load_sequence(kitti_or_skip(), max_frames=60)
    for pid in (0, 2):
        p = seq.points[pid]
        r = run_point(seq, p, "robust", 64, "tracked")
        s = score_series(r["looming_per_s"], p.looming_per_s, seq.t_s)
        assert s["median_rel_err"] < 0.08, pid
        v = VideoLoomingEstimator(seq.camera, 64, "robust", fixation=p.uv_frame0, refixate=False, tracker=TrackerConfig())
        assert v.tracker_config.patch_px == 160
        est = []
        for k in range(seq.n_frames):
            e = v.update(seq.frames[k], float(seq.t_s[k]))
            est.append(e.looming_per_s if e.valid else float("nan"))
        assert s["median_rel_err"] < score_series(np.array(est), p.looming_per_s, seq.t_s)["median_rel_err"], pid


def test_evaluate_command_on_kitti_writes_table_json_and_plots(tmp_path, capsys):
    src = kitti_or_skip()
    out = tmp_path / "ev"
    rc = main(["evaluate", str(src), "--methods", "robust,paper", "--max-frames", "6", "--points", "0,2", "--mode", "both", "--json", "--out", str(out)])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert {(r["method"], r["mode"]) for r in d["rows"]} == {(m, md) for m in ("robust", "paper") for md in ("given", "tracked")}
    assert set(d["rows"][0]) >= {"sequence", "method", "point", "mode", "median_rel_err", "mid_1e4", "valid_fraction", "false_alarm_rate"}
    assert set(d["summary"]) == {"robust/given", "paper/given", "robust/tracked", "paper/tracked"}
    assert set(d["summary"]["robust/given"]) == {"median_rel_err", "mid_1e4", "valid_fraction", "false_alarm_rate"}
    names = sorted(p.name for p in out.iterdir())
    assert "evaluate.json" in names and "evaluate.md" in names and "summary.png" in names
    assert {r["point"] for r in d["rows"]} == {0, 2}
    assert sum(n.endswith("_given.png") for n in names) == 2 and sum(n.endswith("_tracked.png") for n in names) == 2
    assert json.loads((out / "evaluate.json").read_text()) == d


def test_evaluate_in_python_matches_the_cli_rows():
    seq = load_sequence(kitti_or_skip(), max_frames=8)
    res = evaluate([seq], ["robust"], 64, ["given"])
    assert len(res["rows"]) == len(seq.points) and res["summary"]["robust"]["valid_fraction"] > 0
    json.dumps(res, allow_nan=False)  # JSON as it stands
    assert Camera(seq.camera.width, seq.camera.height, seq.camera.focal_px) is not None


def test_bench_runs_real_sequences_beside_the_rendered_conditions(capsys):
    src = kitti_or_skip()
    rc = main(["bench", "--json", "--quiet", "--methods", "paper", "--conditions", "standard", "--textures", "blobs", "--slants", "0",
               "--end-mm", "960", "--real", str(src)])
    assert rc == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert [(r["method"], r["condition"]) for r in rows] == [("paper", "standard"), ("paper", "real:kitti_leadcar")]
    real = rows[1]
    assert real["n_frames"] == 77 * 4 and real["false_alarm_rate"] is not None and real["ms_per_frame"] > 0
    assert main(["bench", "--methods", "paper", "--real", "/no/such/folder"]) == 2
