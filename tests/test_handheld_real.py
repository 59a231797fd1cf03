"""The ``handheld_real`` condition: the renderer's new parts, the exactness of its truth, its parameters,
its determinism, the labelled sequence it writes and its place in the bench (short: few frames, small renders)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from looming import Camera, CameraPose, LoomingError, plane_from_slant_tilt
from looming.cli import main
from looming.core.geometry import rotation_about_axis
from looming.evaluation import bench as b
from looming.evaluation.real import load_sequence
from looming.synthetic.conditions import ConditionParams, bench_sequences
from looming.synthetic.handheld_real import (
    HandheldRealParams,
    HandheldRealScene,
    _log_so3,
    write_labelled_sequence,
)
from looming.synthetic.render import PlaneLayer, RowPoses, render_layers, render_plane
from looming.synthetic.textures import Texture, load_texture


@pytest.fixture(scope="module")
def scene():
    """A full clip's geometry (nothing rendered here)."""
    return HandheldRealScene(HandheldRealParams(), "approach", 0)


# --- the renderer: several planes, occlusion, bounds, one pose per row --------------------------


def test_one_layer_renders_as_render_plane():
    cam = Camera(96, 80, 300.0, 45.3, 41.7)
    tex = load_texture("gravel").with_scale(2.0)
    plane = plane_from_slant_tilt(900.0, math.radians(40), 0.7)
    pose = CameraPose(rotation_about_axis([0.3, -0.5, 0.8], 0.2), np.array([40.0, -25.0, -60.0]))
    ref = render_plane(cam, tex, plane, pose, supersample=2)
    assert np.allclose(render_layers(cam, [PlaneLayer(tex, plane)], pose, supersample=2), ref, atol=1e-5)
    assert np.allclose(render_layers(cam, [PlaneLayer(tex, plane)], RowPoses.constant(pose, cam.height), supersample=2), ref, atol=1e-5)


def test_a_nearer_bounded_plane_covers_the_farther_one_by_its_exact_area():
    """A 0.8 square 100 mm a side at 1 m in front of a 0.2 plane at 2 m: each pixel is 0.2 + 0.6 x its
    coverage, and the coverage sums to the square's projected area."""
    cam = Camera(64, 64, 200.0)
    flat = lambda v: Texture("flat", np.full((32, 32), v, np.float32), 10.0)  # noqa: E731
    pose = CameraPose(rotation_about_axis([0.2, 1.0, 0.1], 0.05))
    near = plane_from_slant_tilt(1000.0, math.radians(30), 0.4)
    layers = [PlaneLayer(flat(0.2), plane_from_slant_tilt(2000.0)), PlaneLayer(flat(0.8), near, (-50.0, 50.0, -50.0, 50.0))]
    img = render_layers(cam, layers, pose, supersample=8)
    cov = (img.astype(float) - 0.2) / 0.6
    assert cov.min() > -1e-5 and cov.max() < 1 + 1e-5
    corners = np.array([near.point(s, t) for s, t in ((-50, -50), (50, -50), (50, 50), (-50, 50))])
    uv = cam.project(pose.cam_from_world(corners))
    assert uv.min() > 2 and uv.max() < 61  # whole in the image
    area = 0.5 * abs(np.dot(uv[:, 0], np.roll(uv[:, 1], -1)) - np.dot(uv[:, 1], np.roll(uv[:, 0], -1)))
    assert cov.sum() == pytest.approx(area, rel=2e-3)
    # the order of the layers does not matter: the nearer one wins
    assert np.array_equal(render_layers(cam, layers[::-1], pose, supersample=8), img)


def test_row_poses_render_each_row_from_its_own_pose():
    cam = Camera(72, 40, 250.0)
    tex = load_texture("gravel").with_scale(2.0)
    plane = plane_from_slant_tilt(800.0, math.radians(20), 1.0)
    poses = [CameraPose(rotation_about_axis([0.1, 1.0, 0.2], 0.002 * r), np.array([0.5 * r, 0.0, 0.0])) for r in range(cam.height)]
    rows = RowPoses(np.stack([p.R_cam_from_world for p in poses]), np.stack([p.center_world for p in poses]))
    img = render_layers(cam, [PlaneLayer(tex, plane)], rows, supersample=2)
    for r in (0, 17, 39):
        ref = render_plane(cam, tex, plane, poses[r], supersample=2)
        assert np.allclose(img[r], ref[r], atol=1e-5)
    with pytest.raises(LoomingError, match="one per image row"):
        render_layers(cam, [PlaneLayer(tex, plane)], RowPoses.constant(poses[0], 10))


# --- the parameters -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw,needle",
    [
        ({"fps": 0.0}, "fps"),
        ({"n_frames": 2}, "n_frames"),
        ({"window_px": 128}, "window"),
        ({"variants": ("sideways",)}, "variants"),
        ({"variants": ()}, "variants"),
        ({"approach_looming_per_s": (-0.1, 0.1)}, "approach_looming_per_s"),
        ({"recede_looming_per_s": (0.02, 0.08)}, "recede_looming_per_s"),
        ({"rotation_rms_deg_s": (11.0, 5.0)}, "rotation_rms_deg_s"),
        ({"readout_s": -0.01}, "readout_s"),
        ({"readout_s": 0.05}, "readout_s"),
        ({"exposure_s": float("nan")}, "exposure_s"),
        ({"jpeg_quality": 0}, "jpeg_quality"),
        ({"min_samples": 4, "max_samples": 2}, "max_samples"),
        ({"tremor": "yes"}, "tremor"),
        ({"vignetting": 1.5}, "vignetting"),
    ],
)
def test_bad_parameters_are_one_line(kw, needle):
    with pytest.raises(LoomingError, match=needle) as e:
        HandheldRealParams(**kw)
    assert len(str(e.value).splitlines()) == 1


def test_the_condition_is_registered_and_checked():
    with pytest.raises(LoomingError, match="handheld_real must be HandheldRealParams"):
        ConditionParams(conditions=("handheld_real",), handheld_real={"fps": 30})
    with pytest.raises(LoomingError, match="unknown handheld_real variant"):
        HandheldRealScene(variant="sideways")
    ConditionParams(conditions=("handheld_real",), textures=())  # needs no texture


# --- the truth is exact ----------------------------------------------------------------------------


def test_range_looming_and_position_are_the_trajectory_s(scene):
    tr = scene.truth()
    p = scene.params
    k_row = p.readout_s / p.camera.height
    for q, track in zip(scene.points, tr.tracks):
        ts = track.t_seen_s
        # seen where its row is read out: t_seen = t_capture + v readout / height, v its row at t_seen
        assert np.allclose(ts, tr.capture_times_s + track.uv[:, 1] * k_row, atol=1e-12, rtol=0)
        for i in (0, 40, 89):
            pose = scene.pose_at(ts[i])
            assert np.allclose(p.camera.project(pose.cam_from_world(q.world_mm))[0], track.uv[i], atol=1e-9)
        R = np.linalg.norm(q.world_mm - scene.center(ts), axis=1) / 1000.0
        assert np.allclose(track.range_m, R, rtol=1e-12)
        h = 1e-5
        fd = -(np.log(np.linalg.norm(q.world_mm - scene.center(ts + h), axis=1)) - np.log(np.linalg.norm(q.world_mm - scene.center(ts - h), axis=1))) / (2 * h)
        assert np.allclose(track.looming_per_s, fd, atol=1e-7)
        # inside the image by at least 48 px in every frame, as the real clips' points
        assert track.uv.min() >= 48 and np.all(track.uv[:, 0] <= 639 - 48) and np.all(track.uv[:, 1] <= 479 - 48)
    approach = tr.tracks[0].looming_per_s
    assert 0.1 <= approach.max() <= 0.2 and np.abs(approach).min() < 0.01  # it approaches, with a stretch of near standstill
    scale = np.abs(np.diff(np.log(tr.tracks[0].range_m)))
    assert 0.001 <= np.median(scale) <= 0.005  # 0.1-0.5 % a frame


def test_angular_velocity_is_the_pose_trajectory_s(scene):
    tr = scene.truth()
    assert np.array_equal(tr.angular_velocity_rad_s, scene.angular_velocity_at(tr.capture_times_s))
    h = 1e-4
    for t in (0.0, 0.7, 1.53, 2.9):
        Rm, Rp = scene.R_wc(np.array(t - h)), scene.R_wc(np.array(t + h))
        w = scene.angular_velocity_at(np.array(t))
        assert np.allclose(_log_so3(Rm.T @ Rp) / (2 * h), w, atol=1e-5)  # hat(w) = R_wc^T dR_wc/dt
        # in the camera's own frame, as a gyro reads it: a world point moves by -w x X - R dc/dt
        P = np.array([300.0, 400.0, 2500.0])
        X = lambda s: scene.pose_at(s).cam_from_world(P)[0]  # noqa: E731
        dX = (X(t + h) - X(t - h)) / (2 * h)
        pose = scene.pose_at(t)
        assert np.allclose(dX, -np.cross(w, X(t)) - pose.R_cam_from_world @ scene.center_velocity(np.array(t)), atol=1e-2)
    rms = np.degrees(np.sqrt(np.mean(tr.angular_velocity_rad_s**2, axis=0)))
    assert np.all(rms[:2] >= 4.0) and np.all(rms <= 12.0) and rms[2] > 2.0  # 5-11 deg/s about x and y, roll too


def _disc_texture(radius_mm: float, mm_per_px: float = 0.25, n: int = 1024) -> Texture:
    """A bright disc centred on the sheet's centre (the plane's origin), anti-aliased by 8 x 8 sampling."""
    c = (n - 1) / 2.0
    sub = (np.arange(8) + 0.5) / 8 - 0.5
    x = (np.arange(n)[:, None] + sub[None, :]).ravel() - c
    inside = (x[:, None] ** 2 + x[None, :] ** 2) <= (radius_mm / mm_per_px) ** 2
    return Texture("disc", inside.reshape(n, 8, n, 8).mean(axis=(1, 3)).astype(np.float32), mm_per_px)


def test_the_rolling_shutter_puts_the_point_where_its_row_is_seen():
    """A disc printed on the wall at its point, rendered exactly with per-row poses: its centroid is the
    truth's rolling-shutter position, not where a global shutter at the frame's time would put it."""
    p = HandheldRealParams(motion_blur=False, min_samples=1, supersample=4)
    sc = HandheldRealScene(p, "approach", 0)
    tr = sc.truth()
    wall = sc.points[2]
    track = tr.tracks[2]
    gs = np.array([sc._project(wall.world_mm, np.array([t]))[0] for t in tr.capture_times_s])
    k = int(np.argmax(np.linalg.norm(gs - track.uv, axis=1)))
    shift = float(np.linalg.norm(gs[k] - track.uv[k]))
    assert shift > 1.0
    sc.layers = [PlaneLayer(_disc_texture(15.0), sc.layers[wall.layer].plane)]
    u, v = np.rint(track.uv[k]).astype(int)
    img = sc.render_radiance(k, roi=(u - 10, v - 10, u + 11, v + 11)).astype(float)
    yy, xx = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    cen = np.array([(img * xx).sum(), (img * yy).sum()]) / img.sum()
    assert np.linalg.norm(cen - track.uv[k]) < 0.03
    assert np.linalg.norm(cen - gs[k]) > 1.0


def test_a_surface_patch_magnifies_as_the_truth_s_range_ratio_says():
    """Everything but the geometry off: between frames 0 and 80 the image of the floor's and the wall's
    point's surface patch magnifies by the truth's R0/R1 (> 1.05), times the foreshortening of its slant
    and ray angle (sqrt(cos th1 / cos th0) (cos a0 / cos a1)^1.5), measured by ECC (a homography) to 3e-4."""
    p = replace(HandheldRealParams().clean(), min_samples=4)
    sc = HandheldRealScene(p, "approach", 0)
    gravel = load_texture("gravel").with_scale(10.0)  # magnified on both points: every frame reads texture level 0
    sc.layers = [PlaneLayer(gravel, q.plane, q.bounds_mm) for q in sc.layers]  # a rich texture: ECC converges tightly
    tr = sc.truth()
    k0, k1 = 0, 80
    cam = sc.camera
    f = cam.focal_px
    for pid in (1, 2):
        q, track = sc.points[pid], tr.tracks[pid]
        ratio = track.range_m[k0] / track.range_m[k1]
        assert ratio > 1.05
        cos_a = [f / math.sqrt(f * f + (track.uv[k, 0] - cam.cx) ** 2 + (track.uv[k, 1] - cam.cy) ** 2) for k in (k0, k1)]
        cos_t = [math.cos(math.radians(track.slant_deg[k])) for k in (k0, k1)]
        m_pred = ratio * math.sqrt(cos_t[1] / cos_t[0]) * (cos_a[0] / cos_a[1]) ** 1.5
        half, big = 32, 52
        u0, v0 = np.rint(track.uv[k0]).astype(int)
        u1, v1 = np.rint(track.uv[k1]).astype(int)
        # the patch (and where it goes) sees the point's plane only
        for k, (u, v), r in ((k0, (u0, v0), half), (k1, (u1, v1), int(math.ceil(1.1 * half * ratio)))):
            xs, ys = np.meshgrid(np.arange(u - r, u + r + 1, 4), np.arange(v - r, v + r + 1, 4))
            pose = sc.pose_at(tr.capture_times_s[k])
            d = np.stack([(xs.ravel() - cam.cx) / f, (ys.ravel() - cam.cy) / f, np.ones(xs.size)], 1) @ pose.R_cam_from_world
            _, which = sc._nearest_layer(np.repeat(pose.center_world[None], xs.size, 0), d / np.linalg.norm(d, axis=1, keepdims=True))
            assert np.all(which == q.layer)
        a = sc.render_radiance(k0, roi=(u0 - half, v0 - half, u0 + half, v0 + half))[v0 - half : v0 + half, u0 - half : u0 + half]
        img1 = sc.render_radiance(k1, roi=(u1 - big, v1 - big, u1 + big, v1 + big))[v1 - big : v1 + big, u1 - big : u1 + big]
        # a homography (the exact map between two views of a plane), started from the range ratio alone
        # about the point; the magnification is its Jacobian's at the point
        c_t = track.uv[k0] - (u0 - half, v0 - half)
        c_in = track.uv[k1] - (u1 - big, v1 - big)
        H = np.array([[ratio, 0.0, c_in[0] - ratio * c_t[0]], [0.0, ratio, c_in[1] - ratio * c_t[1]], [0.0, 0.0, 1.0]], np.float32)
        crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 300, 1e-9)
        for sigma in (1.5, 0.0):
            aa = cv2.GaussianBlur(a, (0, 0), sigma) if sigma else a
            bb = cv2.GaussianBlur(img1, (0, 0), sigma) if sigma else img1
            _, H = cv2.findTransformECC(aa, bb, H, cv2.MOTION_HOMOGRAPHY, crit, None, 1)
        H = H.astype(float)
        w = H[2] @ np.r_[c_t, 1.0]
        x1 = (H[:2] @ np.r_[c_t, 1.0]) / w
        J = (H[:2, :2] - np.outer(x1, H[2, :2])) / w
        m_meas = math.sqrt(abs(np.linalg.det(J)))
        assert m_meas / m_pred == pytest.approx(1.0, abs=3e-4), (pid, m_meas, m_pred, ratio)


# --- determinism, the labelled sequence, the bench -------------------------------------------------


def test_the_same_seed_gives_the_same_frames():
    p = HandheldRealParams(n_frames=4, duplicate_rate=0.5)
    sa = HandheldRealScene(p, "recede", 7)
    a = list(sa.frames())
    b_ = list(HandheldRealScene(p, "recede", 7).frames())
    c = list(HandheldRealScene(p, "recede", 5).frames())
    assert all(x.dtype == np.uint8 and x.shape == (480, 640) for x in a)
    assert all(np.array_equal(x, y) for x, y in zip(a, b_))
    assert not np.array_equal(a[0], c[0])
    # a repeated frame is the same image with the same truth; every other is captured near its nominal time
    tr = sa.truth()
    rep = [k for k in range(1, 4) if sa.source_frame[k] == sa.source_frame[k - 1]]
    assert rep
    for k in rep:
        assert np.array_equal(a[k], a[k - 1]) and tr.capture_times_s[k] == tr.capture_times_s[k - 1]
        assert all(t.range_m[k] == t.range_m[k - 1] and np.array_equal(t.uv[k], t.uv[k - 1]) for t in tr.tracks)
    own = sa.source_frame == np.arange(4)
    assert np.all(np.abs(tr.capture_times_s - tr.timestamps_s)[own] <= 1 / 90 + 1e-12)


def test_the_written_sequence_is_a_labelled_sequence_looming_evaluate_scores(tmp_path, capsys):
    p = HandheldRealParams(n_frames=5)
    path = write_labelled_sequence(tmp_path / "hr", "approach", 2, p)
    doc = json.loads((path / "truth.json").read_text())
    assert sorted(q.name for q in (path / "frames").iterdir()) == [f"{k:06d}.png" for k in range(5)]
    for key in ("fps", "timestamps_s", "width", "height", "focal_px", "principal_point_px", "points", "angular_velocity_rad_s"):
        assert key in doc
    assert doc["window_px"] == 96 and doc["fps"] == 30.0 and doc["focal_px"] == [526.12, 526.12]
    assert np.asarray(doc["angular_velocity_rad_s"]).shape == (5, 3)
    for q in doc["points"]:
        assert set(q) >= {"id", "uv_frame0", "uv", "range_m", "looming_per_s", "looming_raw_per_s"}
        assert q["looming_per_s"] == q["looming_raw_per_s"] and q["uv_frame0"] == q["uv"][0]
    seq = load_sequence(path)
    assert seq.n_frames == 5 and len(seq.points) == 3 and seq.camera.focal_px == pytest.approx(526.12)
    assert main(["evaluate", str(path), "--methods", "keypoint_scale", "--window-px", "96", "--mode", "both", "--json", "--no-progress"]) == 0
    rows = [r for r in json.loads(capsys.readouterr().out)["rows"] if r["method"] == "keypoint_scale"]
    assert {(r["point"], r["mode"]) for r in rows} == {(i, m) for i in range(3) for m in ("given", "tracked")}


def test_the_bench_runs_it_with_its_own_camera_and_window():
    cfg = b.BenchConfig(conditions=("handheld_real",), handheld_real=HandheldRealParams(n_frames=4, variants=("approach",)), methods=("keypoint_scale",))
    seqs = list(bench_sequences(cfg))
    assert [s.texture for s in seqs] == ["approach:foreground_edge", "approach:floor", "approach:background"]
    for s in seqs:
        assert s.camera.width == 640 and s.window_px == 96 and s.fixation_xy.shape == (4, 2) and s.frames is seqs[0].frames
        recs = b.run_sequence(s, "keypoint_scale", cfg)
        assert len(recs) == 4
        for r, L in zip(recs, s.looming_true_per_s):
            if abs(L) < 0.02:
                assert math.isnan(r["rel_err"])  # near standstill: not scored, as on the real clips
