"""The README's Python examples run as written."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_has_python_examples():
    assert len(_python_blocks()) >= 2


@pytest.fixture(scope="module")
def my_video(tmp_path_factory) -> Path:
    """The video the examples read: a short rendered free camera, as an MP4 (rendered once)."""
    from looming.synthetic.render import to_uint8
    from looming.synthetic.scenes import FreeCameraScene

    path = tmp_path_factory.mktemp("readme") / "my_video.mp4"
    scene = FreeCameraScene(texture="brick", yaw_deg=10.0, end_mm=860.0)
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (scene.camera.width, scene.camera.height))
    for f in scene.frames():
        vw.write(cv2.cvtColor(to_uint8(f.image), cv2.COLOR_GRAY2BGR))
    vw.release()
    return path


@pytest.mark.parametrize("i", range(len(_python_blocks())))
def test_readme_example_runs(i, tmp_path, monkeypatch, capsys, request):
    from looming.synthetic.scenes import FreeCameraScene

    code = _python_blocks()[i]
    monkeypatch.chdir(tmp_path)
    if "my_video.mp4" in code:
        (tmp_path / "my_video.mp4").symlink_to(request.getfixturevalue("my_video"))
    if "camera.yaml" in code:  # the calibration the example reads: the rendered camera's, as OpenCV writes it
        fs = cv2.FileStorage("camera.yaml", cv2.FILE_STORAGE_WRITE)
        fs.write("camera_matrix", FreeCameraScene().camera.K)
        fs.write("distortion_coefficients", np.zeros((1, 5)))
        fs.release()
    exec(compile(code, f"README.md python block {i}", "exec"), {"__name__": "__readme__"})
    out = capsys.readouterr().out
    assert out.strip(), "the example printed nothing"
    if "relative_scale" in code:
        scale, valid = out.split()[:2]
        assert valid == "True" and abs(float(scale) / 1.25 - 1) < 0.02
    elif "gymnasium" in code:
        assert "False False" in out  # neither terminated nor truncated after one step
    elif "ApproachScene" in code:  # the estimates it prints are close to the truth it prints
        pairs = re.findall(r"L = ([0-9.]+)/s \(true ([0-9.]+)\)", out)
        assert len(pairs) >= 4
        assert all(abs(float(a) / float(b) - 1) < 0.05 for a, b in pairs)
    elif "update_frame" in code:  # the looming map: six cells a line, most of them measured
        lines = out.splitlines()[1:]  # the first frame measures nothing yet
        assert lines and all(line.count("L = ") + line.count("--") == 6 for line in lines)
        # measured: 40 of 48 (the pan moves the scene 22 px a frame: the left column's points are replaced often)
        assert sum(line.count("L = ") for line in lines) >= 0.7 * 6 * len(lines)
    else:
        assert np.sum(["L = " in line for line in out.splitlines()]) >= 3
