"""Geometry and the exact renderer against independent references."""

import cv2
import numpy as np
import pytest

from looming import Camera, CameraPose, LoomingError, plane_from_slant_tilt
from looming.core.geometry import (
    homography_image_from_plane,
    looming_from_range_fn,
    range_along_ray_mm,
    rotation_about_axis,
    slant_at_ray_rad,
)
from looming.synthetic.render import CameraEffects, render_plane
from looming.synthetic.textures import load_texture


def _general_pose():
    R = rotation_about_axis([0.3, -0.5, 0.8], 0.35)
    return CameraPose(R_cam_from_world=R, center_world=np.array([40.0, -25.0, -60.0]))


@pytest.mark.parametrize("slant_deg,tilt_deg", [(0, 0), (30, 90), (45, 20), (60, 200)])
def test_homography_matches_cv2_project_points(slant_deg, tilt_deg):
    cam = Camera(640, 480, 750.0, cx=317.3, cy=245.9)
    plane = plane_from_slant_tilt(900.0, np.radians(slant_deg), np.radians(tilt_deg), spin_rad=0.4)
    pose = _general_pose()
    H = homography_image_from_plane(cam, plane, pose)
    rng = np.random.default_rng(1)
    st = rng.uniform(-150, 150, (50, 2))
    pts3 = plane.point(st[:, 0], st[:, 1])
    rvec, tvec = pose.rvec_tvec
    ref, _ = cv2.projectPoints(pts3.reshape(-1, 1, 3), rvec, tvec, cam.K, None)
    h = np.c_[st, np.ones(len(st))] @ H.T
    ours = h[:, :2] / h[:, 2:]
    assert np.max(np.abs(ours - ref.reshape(-1, 2))) < 1e-6


def test_plane_geometry_ground_truth():
    cam = Camera(512, 512, 800.0)
    plane = plane_from_slant_tilt(1000.0, np.radians(30), np.radians(90))
    assert range_along_ray_mm(cam, plane) == pytest.approx(1000.0)
    assert slant_at_ray_rad(cam, plane) == pytest.approx(np.radians(30))
    # the surface recedes along the tilt direction (+y in the image for tilt 90 deg)
    below = range_along_ray_mm(cam, plane, xy=(255.5, 355.5))
    above = range_along_ray_mm(cam, plane, xy=(255.5, 155.5))
    assert below > 1000.0 > above
    # constant closing speed v: L = v / R exactly (eq. 1)
    assert looming_from_range_fn(lambda t: 1000.0 - 20.0 * t, 10.0) == pytest.approx(20.0 / 800.0, rel=1e-8)


def test_camera_rejects_bad_intrinsics():
    with pytest.raises(ValueError, match="focal_px"):
        Camera(64, 64, -5.0)
    with pytest.raises(ValueError, match="width"):
        Camera(0, 64, 100.0)


# Tolerances: a 4x4 box rule integrates exactly wherever the bilinear texture
# is linear within a sub-cell; only sub-cells that straddle a texel boundary
# (a slope discontinuity) err, by at most (1/8) |slope jump| h^2 with h = 1/4 px.
# On the blobs texture (edges 1 px wide in texture pixels, magnified here) that
# bounds a pixel's error near 0.02 and averages far below 0.002.  When the
# texture is minified (0.1 mm/px at 1000 mm: 12.5 texels per pixel) the 4x
# sampler reads a pre-filtered mip level instead, whose 2x2 box pre-filter is
# wider than the exact footprint: pixels differ by up to ~0.04 and 0.006 on average.
@pytest.mark.parametrize(
    "mm_per_px,range_mm,mean_tol,max_tol",
    [(0.5, 1000.0, 0.002, 0.02), (0.5, 400.0, 0.002, 0.02), (0.1, 1000.0, 0.01, 0.06)],
)
def test_render_agrees_with_16x_supersampled_reference(mm_per_px, range_mm, mean_tol, max_tol):
    cam = Camera(128, 128, 800.0)
    tex = load_texture("blobs").with_scale(mm_per_px)
    plane = plane_from_slant_tilt(range_mm, np.radians(40), 0.7)
    a = render_plane(cam, tex, plane, supersample=4)
    b = render_plane(cam, tex, plane, supersample=16)
    d = np.abs(a - b)
    assert d.mean() < mean_tol and d.max() < max_tol


def test_render_fronto_parallel_is_a_scaled_texture():
    """At slant 0 the image is the texture scaled by f * mm_per_px / R: compare with cv2.resize(INTER_AREA)."""
    tex = load_texture("gravel")
    cam = Camera(64, 64, 800.0)
    R = 800.0 * tex.mm_per_px * 2.0  # exactly 2 texture px per image px (minified by 2)
    img = render_plane(cam, tex, plane_from_slant_tilt(R), supersample=4)
    h, w = tex.image.shape
    ref = cv2.resize(tex.image, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    c = (h // 2 - 1) // 2
    crop = ref[c - 31 : c + 33, c - 31 : c + 33]
    assert np.abs(img - crop).mean() < 0.01


def test_roi_and_effects():
    cam = Camera(96, 96, 800.0)
    tex = load_texture("blobs")
    plane = plane_from_slant_tilt(700.0)
    full = render_plane(cam, tex, plane)
    part = render_plane(cam, tex, plane, roi=(20, 30, 70, 80), background=0.25)
    assert np.allclose(part[30:80, 20:70], full[30:80, 20:70])
    assert np.all(part[:30] == 0.25)
    e = render_plane(cam, tex, plane, effects=CameraEffects(gain=0.5, offset=0.1))
    assert np.allclose(e, np.clip(0.5 * full + 0.1, 0, 1), atol=1e-6)
    noisy = render_plane(cam, tex, plane, effects=CameraEffects(noise_sigma=8 / 255, clip=False), rng=3)
    assert np.std(noisy - full) == pytest.approx(8 / 255, rel=0.1)
    with pytest.raises(LoomingError):
        render_plane(cam, tex, plane, supersample=0)


@pytest.mark.parametrize("s", [2, 3, 4, 5, 7, 8])
def test_block_mean_is_numpys_mean_to_the_bit(s):
    """The renderer's pixel means (strided float32 sums in NumPy's order) equal NumPy's mean exactly."""
    from looming.synthetic.render import _block_mean

    rng = np.random.default_rng(s)
    for h, w in ((1, 1), (1, 2), (3, 1), (7, 300), (40, 41)):
        acc = (rng.random((h * s, w * s)) * rng.choice([1e-3, 1.0, 1e3], size=(h * s, w * s))).astype(np.float32)
        assert np.array_equal(_block_mean(acc, h, s, w), acc.reshape(h, s, w, s).mean(axis=(1, 3)))
    zeros = np.full((2 * s, 3 * s), -0.0, np.float32)  # (NumPy's sums start from +0: the sign of zero too)
    assert np.array_equal(np.signbit(_block_mean(zeros, 2, s, 3)), np.signbit(zeros.reshape(2, s, 3, s).mean(axis=(1, 3))))


@pytest.mark.parametrize("distortion", [None, (-0.2, 0.05, 0.001, -0.001)])
def test_bands_of_rows_give_the_whole_rectangles_numbers(monkeypatch, distortion):
    """Rendered in bands of rows (texture magnified near, minified far, in one frame) or in one piece:
    the same numbers, to the bit."""
    import looming.synthetic.render as render

    cam = Camera(160, 120, 400.0)
    tex = load_texture("blobs")
    plane = plane_from_slant_tilt(250.0, np.radians(72.0), np.radians(80.0))  # rows of mip levels 0, and 0 and 1
    kw = dict(roi=(5, 3, 150, 117), distortion=distortion, effects=CameraEffects(blur_sigma_px=0.8, noise_sigma=0.01), rng=4)
    monkeypatch.setattr(render, "_BAND_SUBSAMPLES", 1)  # one row per band
    banded = render_plane(cam, tex, plane, **kw)
    monkeypatch.setattr(render, "_BAND_SUBSAMPLES", 1 << 40)  # one band
    whole = render_plane(cam, tex, plane, **kw)
    assert np.array_equal(banded, whole) and np.ptp(whole) > 0.2


from hypothesis import assume, given, settings
from hypothesis import strategies as st


@settings(max_examples=60, deadline=None)
@given(
    range_mm=st.floats(100.0, 5000.0),
    slant_deg=st.floats(0.0, 80.0),
    tilt_deg=st.floats(-180.0, 180.0),
    dx=st.floats(-200.0, 200.0),
    dy=st.floats(-200.0, 200.0),
)
def test_off_axis_density_law(range_mm, slant_deg, tilt_deg, dx, dy):
    """NOTES.md's corrected eq. (6): a surface patch dA images to dA cos(theta') |p|^3 / (R^2 f),
    checked against the homography's Jacobian at any pixel (fronto-parallel: the same everywhere)."""
    cam = Camera(512, 512, 800.0)
    plane = plane_from_slant_tilt(range_mm, np.radians(slant_deg), np.radians(tilt_deg))
    xy = (cam.cx + dx, cam.cy + dy)
    # The law is about rays that meet the plane in front of the camera; near grazing
    # (cos theta' -> 0) the image of a patch is infinite and there is nothing to compare.
    assume(float(plane.normal @ cam.ray_cam(xy)) > 0.05)
    H = homography_image_from_plane(cam, plane)
    R = range_along_ray_mm(cam, plane, xy=xy)
    theta_p = slant_at_ray_rad(cam, plane, xy=xy)
    # Jacobian of the image-from-plane map at the plane point seen at xy
    Hinv = np.linalg.inv(H)
    s = Hinv @ np.array([xy[0], xy[1], 1.0])
    s = s[:2] / s[2]
    h = H @ np.array([s[0], s[1], 1.0])
    J = (H[:2, :2] * h[2] - np.outer(h[:2], H[2, :2])) / h[2] ** 2
    p = np.array([dx, dy, cam.focal_px])
    want = np.cos(theta_p) * np.linalg.norm(p) ** 3 / (R**2 * cam.focal_px)
    assert abs(np.linalg.det(J)) == pytest.approx(want, rel=1e-6)


def test_distorted_rendering_is_undone_by_opencvs_own_undistortion():
    """Two implementations agree: rendering through the lens (its inverse, iterated) and OpenCV's
    forward lens model (``initUndistortRectifyMap``) undoing it give back the pinhole rendering."""
    cam = Camera(240, 180, 220.0)
    dist = np.array([-0.3, 0.08, 0.001, -0.001, 0.0])
    tex = load_texture("gravel")
    plane = plane_from_slant_tilt(700.0, np.radians(20), 0.3)
    pinhole = render_plane(cam, tex, plane, supersample=3)
    distorted = render_plane(cam, tex, plane, supersample=3, distortion=dist)
    mx, my = cv2.initUndistortRectifyMap(cam.K, dist, None, cam.K, (cam.width, cam.height), cv2.CV_32FC1)
    undone = cv2.remap(distorted, mx, my, cv2.INTER_CUBIC)
    c = (slice(20, 160), slice(25, 215))  # away from the corners, where the undistorted view needs pixels beyond the frame
    blur = lambda im: cv2.GaussianBlur(im, (0, 0), 1.0)  # noqa: E731 - compare above the resampling's finest detail
    # measured 0.0020; with k1 10 % off (-0.27) it is 0.0084, and the distortion itself (up to 9.5 px here) gives 0.095
    assert np.abs(blur(undone)[c] - blur(pinhole)[c]).mean() < 0.004
    assert np.abs(distorted[c] - pinhole[c]).mean() > 0.08
    # the centre does not move: OpenCV's distortion is centred on the principal point
    from looming.core.geometry import undistort_pixels

    np.testing.assert_allclose(undistort_pixels(np.array([[cam.cx, cam.cy]]), cam.K, dist), [[cam.cx, cam.cy]], atol=1e-9)
