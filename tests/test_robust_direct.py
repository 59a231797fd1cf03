"""The direct refinement of the robust method, its track fit and the off-axis correction, against exact truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from looming import Camera, LoomingEstimator
from looming.core.kinematics import fit_looming_track
from looming.core.results import LoomingError
from looming.robust.config import RobustConfig
from looming.robust.direct import direct_log_scale, direct_template
from looming.synthetic.scenes import FreeCameraScene
from looming.synthetic.textures import load_texture

CFG = RobustConfig()


def _texture_image(name: str, size: int = 320, seed_px: int = 0) -> np.ndarray:
    img = load_texture(name).image
    return np.ascontiguousarray(img[seed_px : seed_px + size, seed_px : seed_px + size])


def _magnified(img: np.ndarray, m: float, centre: tuple[float, float], rot_rad: float = 0.0, shift=(0.0, 0.0)) -> np.ndarray:
    """``img`` magnified by ``m`` (and turned) about ``centre``, then shifted: b(c + s + m R (x - c)) = a(x),
    by quintic B-spline interpolation (not the cubic one under test, and not OpenCV's bicubic,
    which moves content 1.36 times too far near whole-pixel positions)."""
    from scipy import ndimage

    c, s = math.cos(rot_rad), math.sin(rot_rad)
    a = np.array([[m * c, -m * s], [m * s, m * c]])
    t = np.array(centre) + np.array(shift) - a @ np.array(centre)
    ai = np.linalg.inv(a)  # output pixel x -> input a^-1 (x - t), in (row, col) order for ndimage
    mat = ai[::-1, ::-1]
    off = -(ai @ t)[::-1]
    return ndimage.affine_transform(np.asarray(img, np.float64), mat, offset=off, order=5, mode="mirror").astype(np.float32)


@pytest.mark.parametrize("texture", ["gravel", "brick", "grass"])
@pytest.mark.parametrize("m", [1.01, 1.05, 0.97])
def test_direct_alignment_recovers_a_known_magnification(texture, m):
    a = _texture_image(texture)
    c = (160.0, 160.0)
    b = _magnified(a, m, c, rot_rad=0.01, shift=(0.4, -0.3))
    tpl = direct_template(a, c, 64, CFG)
    assert tpl is not None
    # the spectral start is off by 1 % of scale and the rotation is not given
    s, corr = direct_log_scale(tpl, b, (c[0] + 0.4, c[1] - 0.3), math.log(m) + 0.01, 0.0, CFG)
    assert corr > 0.95
    assert abs(s - math.log(m)) < 5e-4, (s, math.log(m))


def test_direct_alignment_refuses_a_window_with_too_little_structure():
    """Four small dots in 64 px (the blobs texture at its own pixels): the robust weights keep too
    little of the structure, so the refinement gives up (the spectral value then stands)."""
    a = _texture_image("blobs")
    c = (160.0, 160.0)
    b = _magnified(a, 1.05, c)
    s, corr = direct_log_scale(direct_template(a, c, 64, CFG), b, c, math.log(1.05) + 0.01, 0.0, CFG)
    assert math.isnan(s) or abs(s - math.log(1.05)) < 1e-3


def test_tukey_weights_reduce_the_pull_of_a_background_that_moves_otherwise():
    """A third of the window (one side) is a background that does not move.  Once the two motions
    differ by a few pixels (10 % magnification), Tukey's weights drop most of it: measured -6 %
    against -29 % with soft weights.  (At 2 to 4 % they still read 23 to 28 % low: a documented
    limit, docs/robust.md.)"""
    a = _texture_image("gravel")
    bg = _texture_image("grass")
    c = (160.0, 160.0)
    m = 1.1
    fa, fb = a.copy(), _magnified(a, m, c)
    side = slice(160 + 11, None)  # the right third of a 64 px window and beyond
    fa[:, side], fb[:, side] = bg[:, side], bg[:, side]
    s, _ = direct_log_scale(direct_template(fa, c, 64, CFG), fb, c, math.log(m), 0.0, CFG)
    soft = RobustConfig(direct_tukey=100.0)
    s_soft, _ = direct_log_scale(direct_template(fa, c, 64, soft), fb, c, math.log(m), 0.0, soft)
    assert abs(s / math.log(m) - 1) < 0.1, s
    assert abs(s_soft / math.log(m) - 1) > 0.2, s_soft


def test_direct_alignment_gives_nan_outside_the_image():
    a = _texture_image("gravel")
    assert direct_template(a, (10.0, 160.0), 64, CFG) is None
    tpl = direct_template(a, (160.0, 160.0), 64, CFG)
    s, corr = direct_log_scale(tpl, a, (300.0, 160.0), 0.0, 0.0, CFG)
    assert math.isnan(s) and math.isnan(corr)


@pytest.mark.parametrize("offset", [0.0, 3.7])
def test_track_fit_is_exact_at_constant_closing_speed(offset):
    t = np.arange(6) * 0.1
    R = 8.0 - 1.2 * t
    y = np.log(R[0] / R) + offset
    L, beta, w = fit_looming_track(t, y, t[-1])
    assert L == pytest.approx(1.2 / R[-1], rel=1e-9)
    # an outlier frame counts less (Huber)
    y2 = y.copy()
    y2[3] += 0.02
    L2, _, w2 = fit_looming_track(t, y2, t[-1])
    assert w2[3] < 1.0 and abs(L2 - 1.2 / R[-1]) < 0.05 * 1.2 / R[-1]


def test_track_fit_constant_acceleration_is_exact_while_braking():
    t = np.arange(7) * 0.1
    R = 8.0 - 1.5 * t + 0.5 * 0.8 * t**2  # braking: the closing speed falls
    y = np.log(R[0] / R)
    v_now = 1.5 - 0.8 * t[-1]
    L, beta, _ = fit_looming_track(t, y, t[-1], model="constant_acceleration", noise_floor=1e-9)
    assert L == pytest.approx(v_now / R[-1], rel=1e-6)
    L_cs, _, _ = fit_looming_track(t, y, t[-1])
    assert abs(L_cs - v_now / R[-1]) > 1e-3  # the constant-speed fit lags


def test_track_fit_needs_two_frames():
    assert math.isnan(fit_looming_track([0.0], [0.0], 0.0)[0])
    assert math.isnan(fit_looming_track([0.0, 0.1], [np.nan, 0.01], 0.1)[0])
    with pytest.raises(ValueError):
        fit_looming_track([0.0, 0.1], [0.0], 0.1)


def _off_axis_run(correction: bool) -> float:
    """A camera approaching a fronto-parallel plane along a heading 12 degrees off the fixated
    point: the point drifts from the principal point to about 60 px off axis, the window is cut
    there (no virtual rotation).  Median relative error against the Euclidean range's looming."""
    sc = FreeCameraScene("gravel", heading_deg=12.0, drift_dir_deg=20.0, start_mm=1000.0, end_mm=700.0, step_mm=20.0,
                         camera=Camera(640, 480, 700.0), supersample=2)
    est = LoomingEstimator(sc.camera, 64, method="robust", off_axis_correction=correction)
    errs = []
    for f in sc.frames():
        e = est.update(f.image, f.t_s, fixation_xy=f.point_xy)
        if e.valid and f.index >= 3:
            errs.append(abs(e.looming_per_s - f.looming_true_per_s) / f.looming_true_per_s)
    return float(np.median(errs))


def test_off_axis_window_reads_the_range_not_the_depth():
    err_on = _off_axis_run(True)
    err_off = _off_axis_run(False)
    assert err_on < 0.01, err_on
    assert err_off > 2 * err_on, (err_off, err_on)


def test_the_direct_refinement_is_used_where_it_agrees_and_each_frame_meets_several_keyframes():
    from looming.synthetic.scenes import ApproachScene

    sc = ApproachScene("gravel", window_px=64, end_mm=860.0, supersample=2)
    frames = list(sc.frames())
    for options, direct in (({}, True), ({"direct_refine": False}, False)):
        est = LoomingEstimator(sc.camera, 64, method="robust", **options)
        out = [est.update(f.image, f.t_s, slant_rate_rad_s=0.0) for f in frames]
        assert out[0].extras.get("direct") is None and {e.extras["direct"] for e in out[1:]} == {direct}, options
        # after the first renewals every frame is matched against several keyframes (up to max_keyframes)
        matches = [e.extras["matches"] for e in out[1:]]
        assert matches[0] == 1 and max(matches) >= 2 and max(matches) <= est.method.config.max_keyframes
        assert all(e.valid and np.isfinite(e.looming_std_per_s) and e.latency_s >= 0 for e in out[1:])


def test_a_large_template_keeps_the_pixels_with_the_most_information():
    a = _texture_image("gravel")
    tpl = direct_template(a, (160.0, 160.0), 96, CFG)
    assert tpl.t.shape == (96, 96) and tpl.sel is not None and tpl.tv.size == CFG.direct_max_pixels
    assert np.all(np.diff(tpl.sel) > 0) and tpl.jt.shape == (6, CFG.direct_max_pixels)
    assert direct_template(a, (160.0, 160.0), 64, CFG).sel is None  # 4,096 pixels: all of them
    b = _magnified(a, 1.03, (160.0, 160.0))
    s, corr = direct_log_scale(tpl, b, (160.0, 160.0), math.log(1.03) - 0.005, 0.0, CFG)
    assert abs(s - math.log(1.03)) < 5e-4 and corr > 0.95


def test_direct_functions_refuse_non_finite_input():
    a = _texture_image("gravel")
    assert direct_template(a, (math.nan, 160.0), 64, CFG) is None
    tpl = direct_template(a, (160.0, 160.0), 64, CFG)
    for args in (((160.0, math.nan), 0.0, 0.0), ((160.0, 160.0), math.nan, 0.0), ((160.0, 160.0), 800.0, 0.0), ((160.0, 160.0), 0.0, math.inf)):
        s, corr = direct_log_scale(tpl, a, *args, CFG)
        assert math.isnan(s) and math.isnan(corr), args


def test_direct_refinement_is_used_below_direct_below_px_only():
    cam = Camera(512, 512, 800.0)
    small = LoomingEstimator(cam, 64, method="robust").method
    large = LoomingEstimator(cam, 200, method="robust").method
    assert small._direct and not large._direct
    # every window but the 200 px default (on KITTI at 128 px the spectrum alone read 22.5 %, with it 11.9 %)
    assert all(LoomingEstimator(cam, w, method="robust").method._direct for w in (96, 128, 160, 199))
    assert LoomingEstimator(cam, 200, method="robust:direct_below_px=256").method._direct
    with pytest.raises(LoomingError, match="max_keyframes"):
        RobustConfig(max_keyframes=0)


@pytest.mark.parametrize("texture", ["gravel", "grass"])
@pytest.mark.parametrize("m", [1.005, 1.01])
def test_direct_alignment_is_unbiased_at_the_small_magnifications_of_a_fast_camera(texture, m):
    """Exactly rendered (box-integrated) planes 0.5-1 % apart in range, the change of one or a few
    frames at 30 Hz: the B-spline sampling reads the magnification within 3 % of itself (OpenCV's
    bicubic kernel, which moves content 1.36 times too far near whole-pixel positions, read these
    pairs 7-15 % low)."""
    from looming.core.geometry import plane_from_slant_tilt
    from looming.synthetic.render import render_plane

    cam = Camera(256, 256, 400.0)
    tex = load_texture(texture)
    a = render_plane(cam, tex, plane_from_slant_tilt(1000.0), supersample=4)
    b = render_plane(cam, tex, plane_from_slant_tilt(1000.0 / m), supersample=4)
    c = (127.5, 127.5)
    s, corr = direct_log_scale(direct_template(a, c, 64, CFG), b, c, math.log(m), 0.0, CFG)
    assert corr > 0.95
    assert abs(s / math.log(m) - 1.0) < 0.03, (s, math.log(m))


def test_adaptive_noise_inflates_a_stream_whose_innovations_are_too_large():
    """``adaptive_noise_memory_s``: a stream whose normalised innovations run at 3 sigma gets its sigma
    inflated about threefold, and the inflation fades once they are back at 1 sigma."""
    m = LoomingEstimator(Camera(256, 256, 400.0), 64, method="robust", adaptive_noise_memory_s=1.0).method
    decay = math.exp(-(1 / 30) / 1.0)
    for _ in range(60):
        m._note_innovation("direct", 3.0, decay)
    assert 8.0 < m._z2["direct"] < 9.0 + 1e-9 and m._z2["spectral"] == 1.0
    for _ in range(300):
        m._note_innovation("direct", 1.0, decay)
    assert m._z2["direct"] < 1.1
    m._note_innovation("direct", math.nan, decay)  # a measurement not used leaves it
    assert m._z2["direct"] < 1.1
