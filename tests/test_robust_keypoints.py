"""The default method's keypoint stream (``RobustConfig.fuse_keypoints``) against exact truth.

Each keyframe pair is measured again by the keyframe's SIFT keypoints tracked into the frame
(:func:`looming.core.keypoints.tracked_scale`) and fused where the window has corners to track; where
it has none the stream stays out and the spectral and direct measurements stand alone.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from looming import LoomingEstimator
from looming.baselines.keypoint_scale import KeypointScaleConfig, keypoint_log_scale
from looming.core.keypoints import KeypointConfig, detect_keypoints, keypoint_scale, to_uint8_window, tracked_scale
from looming.core.results import LoomingError
from looming.robust.config import RobustConfig
from looming.synthetic.scenes import ApproachScene, FreeCameraScene


def _run(scene, window_px: int, **opts):
    est = LoomingEstimator(scene.camera, window_px, method="robust", **opts)
    out = []
    for f in scene.frames():
        e = est.update(f.image, t_s=f.t_s, fixation_xy=getattr(f, "point_xy", None))
        out.append((f, e))
    return out


def _median_rel(run) -> float:
    err = [abs(e.looming_per_s / f.looming_true_per_s - 1) for f, e in run if e.valid]
    assert len(err) >= 0.7 * (len(run) - 1)
    return float(np.median(err))


@pytest.mark.parametrize("texture,bound", [("gravel", 0.01), ("brick", 0.05)])
def test_the_stream_is_used_on_textured_windows_and_keeps_the_estimate_exact(texture, bound):
    """A rendered approach (64 px window, the KITTI lead car's, slant 30 deg): the keypoint stream measures
    every pair, and the estimate stays within a point of the one without it (measured, median relative
    error with / without: gravel 0.77 % / 0.20 %, brick 0.92 % / 3.35 %; on exact renderings the direct
    alignment of gravel is the more precise, on real footage the keypoints help: docs/robust.md)."""
    scene = ApproachScene(texture, slant_deg=30.0, end_mm=800.0, step_mm=10.0)
    fused, plain = _run(scene, 64), _run(scene, 64, fuse_keypoints=False)
    used = [e.extras["keypoint_matches"] for _, e in fused if e.valid]
    assert np.mean([u > 0 for u in used]) > 0.9, used
    assert all(e.extras["keypoint_matches"] == 0 for _, e in plain if e.valid)
    r_fused, r_plain = _median_rel(fused), _median_rel(plain)
    assert r_fused < bound and r_fused < r_plain + 0.01, (r_fused, r_plain)


def test_a_window_without_corners_leaves_the_stream_out(tmp_path):
    """A smooth grating has no corners to match: no pair is measured by keypoints, and the estimate
    is the spectral and direct one, exactly as with the stream off."""
    import cv2

    y, x = np.mgrid[0:512, 0:512]
    grating = 0.5 + 0.4 * np.sin(2 * np.pi * x / 11.0)
    cv2.imwrite(str(tmp_path / "grating.png"), (grating * 255).astype(np.uint8))
    scene = ApproachScene(str(tmp_path / "grating.png"), slant_deg=0.0, end_mm=900.0, step_mm=20.0)
    fused, plain = _run(scene, 96), _run(scene, 96, fuse_keypoints=False)
    valid = [e for _, e in fused if e.valid]
    assert len(valid) >= len(fused) // 2 and all(e.extras["keypoint_matches"] == 0 for e in valid)
    assert [e.looming_per_s for _, e in fused] == [e.looming_per_s for _, e in plain]


def test_a_free_camera_keeps_its_accuracy_with_the_stream():
    """The rendered free camera (yawing while it approaches, the window moving over the image): the
    keypoint windows follow the fixation as the spectral ones do (measured: 3.78 % with, 3.29 % without)."""
    scene = FreeCameraScene(texture="gravel", yaw_deg=10.0, end_mm=800.0)
    fused, plain = _run(scene, 64), _run(scene, 64, fuse_keypoints=False)
    used = [e.extras["keypoint_matches"] for _, e in fused if e.valid]
    assert used and min(used) > 0
    assert _median_rel(fused) < 0.05 and _median_rel(fused) < _median_rel(plain) + 0.01


def test_the_options_are_checked():
    with pytest.raises(LoomingError, match="fuse_keypoints must be True or False"):
        RobustConfig(fuse_keypoints="yes")
    with pytest.raises(LoomingError, match="keypoint_noise"):
        RobustConfig(keypoint_noise=0.0)
    with pytest.raises(LoomingError, match="keypoint_noise"):
        RobustConfig(keypoint_noise=math.inf)
    assert RobustConfig().fuse_keypoints is True and RobustConfig().keypoint_noise == 0.003


def test_tracked_keypoints_read_a_known_magnification_and_never_a_silent_zero():
    """:func:`tracked_scale`: a keyframe's keypoints tracked into a frame 1000 -> 960 mm nearer read its
    magnification; a flat keyframe, or a frame the points cannot be tracked into, gives no scale."""
    scene = ApproachScene("gravel", end_mm=960.0, step_mm=40.0)
    frames = [f.image.astype(np.float32) for f in scene.frames()]
    c, n, m = 256, 96, 32
    pa, pb = (np.ascontiguousarray(f[c - n // 2 - m : c + n // 2 + m, c - n // 2 - m : c + n // 2 + m]) for f in frames)
    cfg = KeypointConfig()
    key = detect_keypoints(pa, n, cfg, with_image=True)
    k = tracked_scale(key, to_uint8_window(pb), cfg)
    assert k.valid and k.log_scale == pytest.approx(math.log(1000.0 / 960.0), abs=0.002) and 0 < k.std < 0.01
    flat = detect_keypoints(np.full_like(pa, 0.5), n, cfg, with_image=True)
    none = tracked_scale(flat, to_uint8_window(pb), cfg)
    assert not none.valid and math.isnan(none.log_scale) and "too few SIFT keypoints" in none.reason
    noise = np.random.default_rng(0).integers(0, 256, pb.shape).astype(np.uint8)
    lost = tracked_scale(key, noise, cfg)
    assert not lost.valid and "too few" in lost.reason


def test_the_pair_measurement_is_the_baseline_s_and_never_a_silent_zero():
    """One pair measurement for both: the baseline's ``keypoint_log_scale`` is
    :func:`looming.core.keypoints.keypoint_scale` as a ScaleStep; too few keypoints give no scale."""
    scene = ApproachScene("gravel", end_mm=960.0, step_mm=40.0)
    frames = [f.image.astype(np.float32) for f in scene.frames()]
    c, n, m = 256, 96, 32
    pa, pb = (np.ascontiguousarray(f[c - n // 2 - m : c + n // 2 + m, c - n // 2 - m : c + n // 2 + m]) for f in frames)
    cfg = KeypointConfig()
    a, b = detect_keypoints(pa, n, cfg, with_image=True), detect_keypoints(pb, n, cfg, with_image=True)
    k = keypoint_scale(a, b, cfg)
    step = keypoint_log_scale(a, b, KeypointScaleConfig())
    assert k.valid and step.valid and step.log_scale == k.log_scale
    assert k.log_scale == pytest.approx(math.log(1000.0 / 960.0), abs=0.004)
    flat = np.full_like(pa, 0.5)
    none = keypoint_scale(detect_keypoints(flat, n, cfg, with_image=True), b, cfg)
    assert not none.valid and math.isnan(none.log_scale) and "too few SIFT keypoints" in none.reason
    assert isinstance(KeypointScaleConfig(), KeypointConfig) and KeypointScaleConfig().scheme == "constant_speed"


def test_a_large_window_leaves_the_stream_out():
    """At and above ``keypoint_below_px`` (128) the spectrum and the alignment see texels enough, and the
    median of the inliers' ratios would read a part of a slanted surface's varying magnification."""
    scene = ApproachScene("gravel", slant_deg=45.0, end_mm=900.0, step_mm=20.0)
    big = _run(scene, 200)
    assert all(e.extras["keypoint_matches"] == 0 for _, e in big if e.valid)
    small = _run(scene, 96)
    assert any(e.extras["keypoint_matches"] > 0 for _, e in small if e.valid)


def test_a_turning_surface_s_keypoint_reading_carries_the_strain_correction():
    """A surface turning 1 deg a frame with the encoder's rate (fig. 14's case) at 96 px: the mean scale of
    the keypoints is biased as the spectrum's is, by the strain of the turn; the pair's correction is carried
    over, so the stream keeps the estimate (measured: 1.47 % with, 0.69 % without; the descriptor-matched keypoints
    uncorrected read 8.8 %)."""
    scene = ApproachScene("gravel", slant_deg=30.0, rotation_deg_per_step=-1.0, end_mm=800.0, step_mm=20.0)
    fr = list(scene.frames())

    def run(**opts):
        est = LoomingEstimator(scene.camera, 96, method="robust", **opts)
        out = [(f, est.update(f.image, f.t_s, slant_rate_rad_s=f.slant_rate_rad_s)) for f in fr]
        return out

    fused, plain = run(), run(fuse_keypoints=False)
    assert np.mean([e.extras["keypoint_matches"] > 0 for _, e in fused if e.valid]) > 0.9
    assert _median_rel(fused) < 0.03 and _median_rel(fused) < _median_rel(plain) + 0.01, (_median_rel(fused), _median_rel(plain))
