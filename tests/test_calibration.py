"""Calibration files (OpenCV FileStorage YAML/XML/JSON, ROS camera_info) parsed and applied: a distorted
rendering measured through its calibration gives the undistorted rendering's looming."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from looming import LoomingError
from looming.cli import main
from looming.core.geometry import Camera
from looming.synthetic.render import to_uint8
from looming.synthetic.scenes import FreeCameraScene
from looming.video import CameraCalibration, VideoLoomingEstimator, load_calibration

K = np.array([[221.5, 0.0, 118.7], [0.0, 218.5, 90.2], [0.0, 0.0, 1.0]])
DIST = np.array([-0.3, 0.08, 0.001, -0.0005, 0.0])


def _opencv_file(path: Path, K: np.ndarray, dist: np.ndarray, size: tuple[int, int] | None = (240, 180)) -> Path:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    if size is not None:
        fs.write("image_width", size[0])
        fs.write("image_height", size[1])
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", dist.reshape(1, -1))
    fs.release()
    return path


def _ros_file(path: Path, K: np.ndarray, dist: np.ndarray, model: str = "plumb_bob") -> Path:
    def mat(a, rows, cols):
        return f"  rows: {rows}\n  cols: {cols}\n  data: [{', '.join(repr(float(v)) for v in np.ravel(a))}]\n"

    path.write_text(
        "image_width: 240\nimage_height: 180\ncamera_name: test_cam\n"
        f"camera_matrix:\n{mat(K, 3, 3)}distortion_model: {model}\ndistortion_coefficients:\n{mat(dist, 1, dist.size)}"
        f"rectification_matrix:\n{mat(np.eye(3), 3, 3)}projection_matrix:\n{mat(np.c_[K, np.zeros(3)], 3, 4)}"
    )
    return path


@pytest.mark.parametrize("kind", ["opencv.yaml", "opencv.xml", "opencv.json", "ros.yaml"])
def test_every_kind_of_file_parses_to_the_same_calibration(kind, tmp_path):
    p = tmp_path / kind.replace("opencv.", "cam.").replace("ros.", "ros_cam.")
    _ros_file(p, K, DIST) if kind.startswith("ros") else _opencv_file(p, K, DIST)
    cal = load_calibration(p)
    assert (cal.width, cal.height) == (240, 180)
    np.testing.assert_allclose(cal.K, K, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cal.dist, DIST, rtol=0, atol=1e-12)
    cam = cal.camera  # the ideal camera it is measured in
    assert cam.focal_px == pytest.approx(math.sqrt(221.5 * 218.5)) and cam.principal_point == (118.7, 90.2)


def test_ros_message_form_and_no_size(tmp_path):
    # `rostopic echo` of a CameraInfo: flat K and D lists, lower-case in ROS 2
    p = tmp_path / "info.yaml"
    p.write_text(f"height: 180\nwidth: 240\ndistortion_model: plumb_bob\nd: {DIST.tolist()}\nk: {K.ravel().tolist()}\n")
    cal = load_calibration(p)
    np.testing.assert_allclose(cal.K, K)
    np.testing.assert_allclose(cal.dist, DIST)
    no_size = load_calibration(_opencv_file(tmp_path / "nosize.yml", K, DIST, size=None))
    assert no_size.width is None and no_size.for_size(240, 180).camera.width == 240


def test_calibration_scales_to_a_resized_video_and_refuses_a_cropped_one(tmp_path):
    cal = load_calibration(_opencv_file(tmp_path / "c.yml", K, DIST))
    half = cal.for_size(120, 90)
    assert half.fx == pytest.approx(110.75) and half.principal_point == pytest.approx(((118.7 + 0.5) / 2 - 0.5, (90.2 + 0.5) / 2 - 0.5))
    np.testing.assert_allclose(half.dist, DIST)  # in normalised coordinates: unchanged
    with pytest.raises(LoomingError, match="another aspect ratio"):
        cal.for_size(240, 240)
    moved = cal.with_principal_point(120.0, 88.0)
    assert moved.principal_point == (120.0, 88.0) and moved.fx == cal.fx


def test_bad_calibration_files(tmp_path):
    (tmp_path / "junk.yaml").write_text("this: [is, not\n  a calibration")
    (tmp_path / "nomat.yaml").write_text("image_width: 240\nimage_height: 180\n")
    (tmp_path / "fish.yaml").write_text(_ros_file(tmp_path / "f.yaml", K, DIST[:4], "equidistant").read_text())
    (tmp_path / "short.yaml").write_text("camera_matrix:\n  rows: 2\n  cols: 2\n  data: [1, 0, 0, 1]\n")
    for name, msg in [("missing.yaml", "no such calibration file"), ("junk.yaml", "cannot read calibration"),
                      ("nomat.yaml", "no camera matrix"), ("fish.yaml", "'equidistant' is not supported"),
                      ("short.yaml", "has 4 numbers")]:
        with pytest.raises(LoomingError, match=msg):
            load_calibration(tmp_path / name)


# -- a distorted rendering ---------------------------------------------------------
CAM = Camera(240, 180, 220.0)
LENS = (-0.3, 0.08, 0.0, 0.0, 0.0)
MOTION = dict(texture="gravel", camera=CAM, yaw_deg=14.0, heading_deg=4.0, start_mm=1000.0, step_mm=45.0, end_mm=550.0, supersample=1)


@pytest.fixture(scope="module")
def lens_frames():
    """The same approach (1000 -> 550 mm, yawing 14 degrees) through a pinhole and through a barrel lens."""
    return list(FreeCameraScene(**MOTION).frames()), list(FreeCameraScene(**MOTION, distortion=LENS).frames())


def _series(frames, camera) -> tuple[np.ndarray, VideoLoomingEstimator]:
    est = VideoLoomingEstimator(camera, 64, "robust", fixation=frames[0].point_xy)
    out = []
    for f in frames:
        e = est.update(f.image, f.t_s)
        out.append(e.looming_per_s if e.valid else math.nan)
        assert not e.valid or math.dist(e.extras["fixation_xy"], f.point_xy) < 2.0  # tracked in the distorted frame
    return np.array(out), est


def test_distorted_rendering_gives_the_undistorted_result(lens_frames):
    pinhole, distorted = lens_frames
    # the point drifts 42 px from the centre; the lens shrinks the image there by 2 % and at the window's edges by up to 10 %
    assert math.dist(distorted[-1].point_xy, pinhole[-1].point_xy) > 0.4
    ref, _ = _series(pinhole, CAM)
    cal, est = _series(distorted, CameraCalibration(CAM.width, CAM.height, CAM.K, np.array(LENS)))
    raw, _ = _series(distorted, CAM)
    assert np.isfinite(cal[1:]).all() and np.isfinite(ref[1:]).all()
    assert est.last_result.primary.extras["window_quad"].shape == (32, 2)  # the window's outline, bent by the lens
    truth = np.array([f.looming_true_per_s for f in pinhole])
    d_cal = np.abs(cal[1:] - ref[1:]) / ref[1:]
    d_raw = np.abs(raw[1:] - ref[1:]) / ref[1:]
    # measured: through the calibration within 0.24 % (median) and 1.6 % (worst) of the pinhole's series;
    # ignoring the lens 2.4 % and 6.2 %
    assert np.median(d_cal) < 0.005 and d_cal.max() < 0.025
    assert np.median(d_raw) > 4 * np.median(d_cal)
    # against the truth: 0.58 % through the calibration, 0.71 % for the pinhole
    err = lambda s: np.median(np.abs(s[1:] - truth[1:]) / truth[1:])  # noqa: E731
    assert err(cal) < err(ref) + 0.005


def test_cli_reads_the_calibration_and_says_so(lens_frames, tmp_path, capsys):
    _, distorted = lens_frames
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, f in enumerate(distorted[:5]):
        cv2.imwrite(str(folder / f"{i:03d}.png"), to_uint8(f.image))
    calib = _ros_file(tmp_path / "lens.yaml", CAM.K, np.array(LENS))
    args = ["estimate", str(folder), "--fps", "1", "--calibration", str(calib), "--window-px", "64", "--json", "--no-progress",
            "--fixation", f"{distorted[0].point_xy[0]},{distorted[0].point_xy[1]}"]
    assert main(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["summary"]["calibration"]["distortion"] == pytest.approx(list(LENS))
    assert doc["summary"]["focal_px"] == pytest.approx(220.0) and sum(f["valid"] for f in doc["frames"]) == 4
    assert main([*args, "--focal-px", "220"]) == 2
    assert "--calibration or --focal-px" in capsys.readouterr().err
