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
from looming.core.kinematics import causal_looming_track, fit_looming
from looming.evaluation import bench as b
from looming.evaluation.metrics import TSTTC_BUCKETS, tsttc_frame_errors, tsttc_scores, tsttc_ttc, within_2sigma
from looming.evaluation.real import (
    REFERENCE,
    best_methods,
    evaluate,
    frame_scores,
    load_sequence,
    run_point,
    run_reference,
    score_series,
    sequence_window_px,
    tracked_mode_takes_gyro,
)
from looming.evaluation.reports import real_table_markdown
from looming.synthetic.conditions import bench_sequences
from looming.synthetic.scenes import ApproachScene
from looming.video.estimator import VideoLoomingEstimator
from looming.video.tracking import TrackerConfig

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
KITTI = REAL / "kitti_leadcar"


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
    ({"window_px": 8}, "window_px must be >= 16 pixels, got 8"),
    ({"window_px": "64"}, "window_px must be an integer number of pixels"),
    ({"window_px": 64.5}, "window_px must be an integer number of pixels"),
    ({"window_px": True}, "window_px must be an integer number of pixels"),
    ({"window_px": 48}, "window_px=48 does not fit in the 60 x 40 frames"),
    ({"window_px": 48, "width": 60, "height": 40}, "window_px=48 does not fit in the 60 x 40 frames"),
    ({"angular_velocity_rad_s": [[0.0, 0.0, 0.0]]}, "angular_velocity_rad_s must have one entry per frame (3), got 1"),
    ({"angular_velocity_rad_s": [[0.0, 0.0]] * 3}, "angular_velocity_rad_s[0] must be three numbers"),
    ({"angular_velocity_rad_s": [[0.0, 0.0, 0.0], None, [0.0, 1e3, 0.0]]}, "angular_velocity_rad_s[2] must be a physical rate"),
    ({"angular_velocity_rad_s": {"w": 1}}, "angular_velocity_rad_s must be a list"),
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
    spectrum alone read 18.8 % / 19.2 % on points 0 and 2 (frames 0-59), the refinement 13.4 % /
    10.7 %; held at 20 % here, and the refinement must beat the spectrum by a fifth."""
    seq = load_sequence(kitti_or_skip(), max_frames=60)
    for pid in (0, 2):
        p = seq.points[pid]
        s = score_series(run_point(seq, p, "robust", 128, "given")["looming_per_s"], p.looming_per_s, seq.t_s)
        s0 = score_series(run_point(seq, p, "robust:direct_refine=false", 128, "given")["looming_per_s"], p.looming_per_s, seq.t_s)
        assert s["median_rel_err"] < 0.20 and s["median_rel_err"] < 0.8 * s0["median_rel_err"], (pid, s, s0)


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
    assert {(r["method"], r["mode"]) for r in d["rows"]} == {(m, md) for m in ("robust", "paper") for md in ("given", "tracked")} | {("truth-causal", "reference")}
    assert set(d["rows"][0]) >= {"sequence", "method", "point", "mode", "median_rel_err", "mid_1e4", "valid_fraction", "false_alarm_rate",
                                 "window_px", "gyro", "tsttc_mid_1e4", "tsttc_rte", "tsttc_buckets", "median_latency_s", "within_2sigma"}
    assert set(d["summary"]) == {"robust/given", "paper/given", "robust/tracked", "paper/tracked", "truth-causal"}
    assert set(d["summary"]["robust/given"]) >= {"median_rel_err", "mid_1e4", "valid_fraction", "false_alarm_rate", "tsttc_mid_1e4", "tsttc_rte",
                                                 "tsttc_buckets", "median_latency_s", "within_2sigma"}
    assert all(r["window_px"] == 64 and r["gyro"] is False for r in d["rows"] if not r["reference"])  # KITTI's truth.json: 64
    assert [q["sequence"] for q in d["sequences"]] == ["kitti_leadcar"] and d["sequences"][0]["window_px"] == 64
    names = sorted(p.name for p in out.iterdir())
    assert "evaluate.json" in names and "evaluate.md" in names and "summary.png" in names and "kitti_leadcar_all_points.png" in names
    assert {r["point"] for r in d["rows"]} == {0, 2}
    assert sum(n.endswith("_given.png") for n in names) == 2 and sum(n.endswith("_tracked.png") for n in names) == 2
    assert not any(n.endswith("_reference.png") for n in names)
    assert json.loads((out / "evaluate.json").read_text()) == d
    md = (out / "evaluate.md").read_text()
    assert "### kitti_leadcar" in md and "### Pooled over 1 sequence" in md and "### Every row" in md and "T 0..3 s" in md


def test_evaluate_in_python_matches_the_cli_rows():
    seq = load_sequence(kitti_or_skip(), max_frames=8)
    res = evaluate([seq], ["robust"], 64, ["given"])
    assert len(res["rows"]) == 2 * len(seq.points) and res["summary"]["robust"]["valid_fraction"] > 0  # and the reference's
    assert res["summary"]["robust"] == res["sequences"][0]["summary"]["robust"]  # one sequence: the pooled summary is its own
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


# --- the TSTTC scores, the stated uncertainty, the window, the reference, the gyro ------------


def test_tsttc_scores_by_hand():
    s_ = lambda T: math.log(T / (T + 0.1))  # noqa: E731
    # T_est = 2 s and 4 s against T_true = 4 s: MiD and RTE by hand, both in the 3..6 bucket
    e = tsttc_frame_errors([0.5, 0.25, np.nan], [0.25, 0.25, 0.25])  # the invalid frame is not scored
    sc = tsttc_scores(e["mid"], e["rte"], e["ttc_true_s"])
    assert sc["tsttc_frames"] == 2 and sc["tsttc_mid_undefined"] == 0
    assert sc["tsttc_mid_1e4"] == pytest.approx(0.5 * 1e4 * abs(s_(2.0) - s_(4.0)), rel=1e-12)
    assert sc["tsttc_rte"] == pytest.approx(0.25, rel=1e-12)
    assert sc["tsttc_buckets"]["3..6"] == {"frames": 2, "mid_1e4": pytest.approx(sc["tsttc_mid_1e4"]), "rte": pytest.approx(0.25)}
    assert sc["tsttc_buckets"]["0..3"] == {"frames": 0, "mid_1e4": None, "rte": None}
    # clipping at +-20 s: 100 s and 50 s both read 20 s (no error); L = 0 reads +20 s; receding is negative
    assert list(tsttc_ttc([0.01, 0.02, 0.0, -0.01, -0.5, 4.0])) == [20.0, 20.0, 20.0, -20.0, -2.0, 0.25]
    e = tsttc_frame_errors([0.01, 0.0, -0.01], [0.02, 0.02, 0.01])
    assert list(e["rte"]) == [0.0, 0.0, 2.0]  # |-20 - 20| / 20
    assert e["mid"][:2].tolist() == [0.0, 0.0] and e["mid"][2] == pytest.approx(1e4 * abs(s_(-20.0) - s_(20.0)))
    # buckets of the clipped true T: ends as documented, every frame in exactly one
    true_L = np.array([-0.1, -0.01, 1.0, 1 / 3, 0.2, 0.1, 0.01, 0.001, 1 / 6])
    T = tsttc_ttc(true_L)  # -10, -20, 1, 3, 5, 10, 20, 20, 6
    e = tsttc_frame_errors(true_L * 1.1, true_L)
    sc = tsttc_scores(e["mid"], e["rte"], e["ttc_true_s"])
    got = {lab: sc["tsttc_buckets"][lab]["frames"] for lab, _, _ in TSTTC_BUCKETS}
    assert got == {"-20..0": 2, "0..3": 1, "3..6": 2, "6..20": 4}, (T, got)
    assert sum(got.values()) == sc["tsttc_frames"] == 9
    assert sc["tsttc_buckets"]["0..3"]["rte"] == pytest.approx(abs(1 / 1.1 - 1.0))  # T_est = 1/1.1 s
    # an estimate receding faster than 10/s has no ln s: left out of MiD only, and counted
    e = tsttc_frame_errors([-20.0, 0.25], [0.25, 0.25])
    sc = tsttc_scores(e["mid"], e["rte"], e["ttc_true_s"])
    assert sc["tsttc_mid_undefined"] == 1 and sc["tsttc_mid_1e4"] == 0.0
    assert sc["tsttc_rte"] == pytest.approx(0.5 * abs(-0.05 - 4.0) / 4.0)
    # the same through a row's scores
    row = score_series(np.array([np.nan, 0.5, 0.25]), np.array([0.25, 0.25, 0.25]), np.arange(3) * 0.1)
    assert row["tsttc_rte"] == pytest.approx(0.25) and row["tsttc_frames"] == 2 and row["tsttc_buckets"]["3..6"]["frames"] == 2


def test_within_2sigma_by_hand():
    est = np.array([0.1, 0.1, 0.1, np.nan, 0.1])
    std = np.array([0.01, 0.01, np.nan, 0.01, 0.001])
    true = np.array([0.115, 0.125, 0.1, 0.1, 0.1])
    assert within_2sigma(est, std, true) == (pytest.approx(2 / 3), 3)  # frames 0, 1 and 4 state a sigma and are valid
    assert within_2sigma(est, None, true) == (None, 0)
    assert within_2sigma(est, np.full(5, np.nan), true) == (None, 0)  # states none
    s = score_series(est, true, np.arange(5) * 0.1, std=std, latency=np.array([0.1, 0.2, 0.3, 0.4, np.nan]))
    assert s["within_2sigma"] == pytest.approx(2 / 3) and s["sigma_frames"] == 3
    assert s["median_latency_s"] == pytest.approx(0.2)  # of the valid frames stating one: 0.1, 0.2, 0.3
    s = score_series(est, true, np.arange(5) * 0.1)
    assert s["within_2sigma"] is None and s["sigma_frames"] == 0 and s["median_latency_s"] is None


def _write_sequence(root: Path, n: int = 6, window_px: int | None = 64, gyro: bool = False) -> Path:
    """A labelled folder: a texture photo approached at constant speed (2 m -> 1.75 m at 0.5 m/s, 10 Hz),
    seen as a zoom about the principal point of a 160 x 120 camera, f = 200 px; two points, their truth exact."""
    import cv2

    from looming.synthetic.textures import load_texture

    tex = (255 * load_texture("gravel").image[:240, :320]).astype(np.float32)
    root.mkdir(parents=True, exist_ok=True)
    (root / "frames").mkdir()
    c = np.array([80.0, 60.0])
    t = np.arange(n) * 0.1
    R = 2.0 - 0.5 * t
    uv0 = [c, c + np.array([-18.0, -10.0])]
    for k in range(n):
        m = R[0] / R[k]  # the magnification of the plane about the principal point
        A = np.float32([[m, 0, c[0] - m * 160.0], [0, m, c[1] - m * 120.0]])  # texture centre (160, 120) onto c
        cv2.imwrite(str(root / "frames" / f"{k:06d}.png"), np.clip(cv2.warpAffine(tex, A, (160, 120), flags=cv2.INTER_LINEAR), 0, 255).astype(np.uint8))
    points = []
    for i, u0 in enumerate(uv0):
        d = float(np.hypot(*((u0 - c) / 200.0)))
        uv = [list(c + (R[0] / R[k]) * (u0 - c)) for k in range(n)]
        points.append({"id": i, "uv_frame0": list(u0), "uv": uv, "range_m": list(R * math.sqrt(1 + d * d)),
                       "looming_per_s": list(0.5 / R), "looming_raw_per_s": list(0.5 / R)})
    doc = {"fps": 10.0, "timestamps_s": list(t), "width": 160, "height": 120, "focal_px": [200.0, 200.0], "principal_point_px": [80.0, 60.0],
           "points": points}
    if window_px is not None:
        doc["window_px"] = window_px
    if gyro:
        doc["angular_velocity_rad_s"] = [[0.001 * k, -0.002 * k, 0.0005] for k in range(n - 1)] + [None]
    (root / "truth.json").write_text(json.dumps(doc))
    return root


def test_each_sequence_takes_its_own_window(tmp_path):
    a = load_sequence(_write_sequence(tmp_path / "a", window_px=80))
    b = load_sequence(_write_sequence(tmp_path / "b", window_px=None))
    assert (a.window_px, b.window_px) == (80, None)
    assert sequence_window_px(a) == (80, "truth.json") and sequence_window_px(b) == (64, "default")
    assert sequence_window_px(a, 32) == (32, "asked")
    res = evaluate([a, b], ["flow_divergence"], None, ["given"])
    assert [(q["sequence"], q["window_px"], q["window_source"]) for q in res["sequences"]] == [("a", 80, "truth.json"), ("b", 64, "default")]
    assert {(r["sequence"], r["window_px"]) for r in res["rows"] if not r["reference"]} == {("a", 80), ("b", 64)}
    res = evaluate([a, b], ["flow_divergence"], 32, ["given"])
    assert {r["window_px"] for r in res["rows"] if not r["reference"]} == {32}
    assert res["settings"]["window_px"] == 32
    json.dumps(res, allow_nan=False)


def test_the_truth_causal_reference_is_the_causal_fit_of_the_true_ranges(tmp_path):
    """At constant closing speed the causal filter of the true ranges reads the truth (within 1 %: the
    filter's prior on the looming weighs a little in its first frames; measured 0.3 %); it is scored
    like a method, once per sequence whatever the modes, and is never the best."""
    seq = load_sequence(_write_sequence(tmp_path / "s"))
    for pt in seq.points:
        r = run_reference(seq, pt)
        L, _, _ = causal_looming_track(seq.t_s, -np.log(pt.range_m))
        assert np.array_equal(r["looming_per_s"], L, equal_nan=True)
        assert np.isnan(r["looming_per_s"][0]) and np.all(np.isfinite(r["looming_per_s"][2:]))
    res = evaluate([seq], ["robust", "flow_divergence"], None, ["given", "tracked"])
    ref = [r for r in res["rows"] if r["method"] == REFERENCE]
    assert [(r["point"], r["mode"], r["reference"], r["window_px"]) for r in ref] == [(0, "reference", True, None), (1, "reference", True, None)]
    assert {r["window_px"] for r in res["rows"] if not r["reference"]} == {64}
    s = res["summary"][REFERENCE]
    assert s["reference"] and s["rows"] == 2 and s["valid_fraction"] == 1.0
    assert s["median_rel_err"] < 0.01 and s["tsttc_rte"] < 0.01 and s["false_alarms"] == 0
    assert s["median_latency_s"] is not None and s["median_latency_s"] >= 0.0
    # the best: the methods' lowest pooled error, never the reference (which reads the truth here)
    for best in (res["best"], res["sequences"][0]["best"]):
        assert set(best) == {"given", "tracked"} and all(v is not None and not v.startswith(REFERENCE) for v in best.values())
    assert best_methods({"truth-causal": {"method": "truth-causal", "mode": "reference", "reference": True, "median_rel_err": 0.0},
                         "a": {"method": "a", "mode": "given", "median_rel_err": 0.2}, "b": {"method": "b", "mode": "given", "median_rel_err": 0.1},
                         "c": {"method": "c", "mode": "given", "median_rel_err": None}}) == {"given": "b"}
    json.dumps(res, allow_nan=False)
    md = real_table_markdown(res, detail=False)
    ref_lines = [ln for ln in md.splitlines() if ln.startswith("| reference | truth-causal")]
    assert len(ref_lines) == 2 and all("**" not in ln for ln in ref_lines)  # once per sequence, once pooled; never bold
    assert md.count("| given | **") == 2 and md.count("| tracked | **") == 2  # a best per mode: the sequence's and the pooled


def test_use_gyro_feeds_each_frames_reading_in_given_mode(tmp_path, monkeypatch):
    seq = load_sequence(_write_sequence(tmp_path / "g", gyro=True))
    seen = []
    orig = LoomingEstimator.update

    def spy(self, frame, t_s, fixation_xy=None, slant_rate_rad_s=None, angular_velocity_rad_s=None):
        seen.append(angular_velocity_rad_s)
        return orig(self, frame, t_s, fixation_xy, slant_rate_rad_s, angular_velocity_rad_s)

    monkeypatch.setattr(LoomingEstimator, "update", spy)
    res = evaluate([seq], ["robust"], None, ["given"], use_gyro=True, reference=False)
    assert len(seen) == 2 * seq.n_frames
    assert seen[: seq.n_frames] == [(0.001 * k, -0.002 * k, 0.0005) for k in range(seq.n_frames - 1)] + [None]  # null: no reading
    assert all(r["gyro"] is True for r in res["rows"]) and res["settings"]["use_gyro"] is True and res["sequences"][0]["gyro"] is True
    seen.clear()
    res = evaluate([seq], ["robust"], None, ["given"], reference=False)
    assert seen == [None] * (2 * seq.n_frames) and all(r["gyro"] is False for r in res["rows"])


def test_use_gyro_feeds_each_frames_reading_in_tracked_mode(tmp_path, monkeypatch):
    if not tracked_mode_takes_gyro():
        pytest.skip("VideoLoomingEstimator.update takes no angular_velocity_rad_s yet")
    seq = load_sequence(_write_sequence(tmp_path / "g", gyro=True), point_ids=[0])
    seen = []
    orig = VideoLoomingEstimator.update

    def spy(self, frame, t_s, slant_rate_rad_s=None, angular_velocity_rad_s=None):
        seen.append(angular_velocity_rad_s)
        return orig(self, frame, t_s, slant_rate_rad_s, angular_velocity_rad_s=angular_velocity_rad_s)

    monkeypatch.setattr(VideoLoomingEstimator, "update", spy)
    res = evaluate([seq], ["flow_divergence"], None, ["tracked"], use_gyro=True, reference=False)
    assert seen == [(0.001 * k, -0.002 * k, 0.0005) for k in range(seq.n_frames - 1)] + [None]
    assert [r["gyro"] for r in res["rows"]] == [True]


def test_use_gyro_without_a_gyro_is_a_one_line_error_naming_the_sequence(tmp_path, capsys):
    with_gyro = _write_sequence(tmp_path / "with_gyro", gyro=True)
    without = _write_sequence(tmp_path / "no_gyro_here", gyro=False)
    assert main(["evaluate", str(with_gyro), str(without), "--use-gyro", "--methods", "flow_divergence", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "sequence no_gyro_here has no angular_velocity_rad_s" in err[0], err
    assert not (tmp_path / "o" / "evaluate.json").exists()  # nothing written
    if not tracked_mode_takes_gyro():  # until VideoLoomingEstimator.update takes angular_velocity_rad_s
        assert main(["evaluate", str(with_gyro), "--use-gyro", "--mode", "tracked", "--methods", "flow_divergence"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "needs VideoLoomingEstimator.update(..., angular_velocity_rad_s=)" in err[0], err


def test_a_window_that_does_not_fit_is_a_one_line_error_before_any_work(tmp_path, capsys):
    src = _write_sequence(tmp_path / "small")
    assert main(["evaluate", str(src), "--window-px", "200", "--methods", "flow_divergence", "--out", str(tmp_path / "o")]) == 2
    assert main(["evaluate", str(src), "--window-px", "8"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "sequence small (window 200 px)" in err[0] and "does not fit" in err[0] and ">= 16" in err[1], err
    assert not (tmp_path / "o" / "evaluate.json").exists()


def test_evaluate_command_on_a_synthetic_folder_writes_every_output(tmp_path, capsys):
    src = _write_sequence(tmp_path / "synthetic", gyro=True)
    (tmp_path / "README.md").write_text("not a sequence")  # what a shell glob over the folders also passes
    out = tmp_path / "ev"
    assert main(["evaluate", str(src), str(tmp_path / "README.md"), "--methods", "robust,flow_divergence", "--use-gyro", "--out", str(out),
                 "--no-progress"]) == 0
    cap = capsys.readouterr()
    assert cap.err.strip() == f"note: {tmp_path / 'README.md'} is a file, not a sequence folder: passed over"
    assert main(["evaluate", str(tmp_path / "README.md")]) == 2  # and alone, an error
    assert "is a file, not a sequence folder" in capsys.readouterr().err
    text = cap.out
    assert "### synthetic" in text and "window 64 px (truth.json); the gyro fed" in text and "| reference | truth-causal" in text
    d = json.loads((out / "evaluate.json").read_text())
    assert all(r["gyro"] for r in d["rows"] if not r["reference"])
    assert sorted(p.name for p in out.iterdir() if p.suffix == ".png") == [
        "summary.png", "synthetic_all_points.png", "synthetic_point0_given.png", "synthetic_point1_given.png"]


def test_the_sequence_figure_draws_the_band_and_the_reference(tmp_path):
    from looming.evaluation.figures import plot_real_sequences

    t = np.arange(20) * 0.1
    truth = 0.1 + 0.02 * np.sin(t)
    est = truth + 0.005 * np.cos(7 * t)
    est[0] = np.nan
    series = {
        ("s", "robust", 0, "given"): {"t_s": t, "truth": truth, "estimate": est, "std": np.full(20, 0.004)},
        ("s", "ecc_affine", 0, "given"): {"t_s": t, "truth": truth, "estimate": est * 1.1, "std": np.full(20, np.nan)},
        ("s", "robust", 0, "tracked"): {"t_s": t, "truth": truth, "estimate": est * 0.95, "std": None},
        ("s", "truth-causal", 0, "reference"): {"t_s": t, "truth": truth, "estimate": np.roll(truth, 1), "std": np.full(20, np.nan)},
    }
    paths = plot_real_sequences(series, tmp_path, {"sequences": [{"sequence": "s", "window_px": 96}]})
    assert [p.name for p in paths] == ["s_all_points.png"] and paths[0].stat().st_size > 10_000


def test_evaluate_command_on_a_7scenes_clip_with_its_gyro_and_window(capsys):
    src = REAL / "7scenes_redkitchen_a"
    if not (src / "truth.json").is_file():
        pytest.skip(f"real footage not found: {src} is absent (../shared/data/real/7scenes_redkitchen_a)")
    assert main(["evaluate", str(src), "--methods", "flow_divergence", "--max-frames", "5", "--points", "1", "--use-gyro", "--json", "--no-progress"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["sequences"][0]["window_px"] == 96 and d["sequences"][0]["window_source"] == "truth.json"
    assert [(r["method"], r["window_px"], r["gyro"]) for r in d["rows"]] == [("flow_divergence", 96, True), ("truth-causal", None, False)]
