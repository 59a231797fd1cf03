"""Reliability of the command line: one-line usage errors, outputs that would overwrite an input,
a video that ends early, NaN frames, and signals (SIGTERM, two Ctrl-C) that must not lose the JSON."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from looming import Camera, VideoLoomingEstimator
from looming.cli import main
from looming.video.estimator import NON_FINITE_FRAME

ENV = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


@pytest.fixture(scope="module")
def video(tmp_path_factory) -> Path:
    """400 frames of a slowly magnifying blurred-noise texture, MJPG in AVI (readable when cut short)."""
    rng = np.random.default_rng(3)
    tex = cv2.GaussianBlur((rng.random((300, 300)) * 255).astype(np.uint8), (0, 0), 1.5)
    path = tmp_path_factory.mktemp("rel") / "v.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (160, 120))
    for i in range(400):
        s = 1.0 + 0.002 * i
        m = np.float32([[s, 0, 80 - 150 * s], [0, s, 60 - 150 * s]])
        w.write(cv2.cvtColor(cv2.warpAffine(tex, m, (160, 120), flags=cv2.INTER_LINEAR), cv2.COLOR_GRAY2BGR))
    w.release()
    return path


@pytest.mark.parametrize("argv", [
    ["experiment", "approach", "--window-px", "abc"],
    ["bench", "--threads", "0"],
    ["estimate"],
    ["evaluate"],
    ["simulate", "--seed", "abc"],
    ["no-such-command"],
    ["estimate", "--no-such-option", "x"],
])
def test_usage_errors_are_one_line_and_exit_2(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err


@pytest.mark.parametrize("flag", ["--csv", "--json-out", "--overlay", "--plot"])
def test_an_output_that_is_the_input_video_is_refused_and_the_video_kept(video, tmp_path, capsys, flag):
    before = video.read_bytes()
    assert main(["estimate", str(video), "--hfov-deg", "60", flag, str(video), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "is the input video" in err and err.count("\n") == 1
    assert video.read_bytes() == before


def test_two_outputs_on_one_file_are_refused(video, tmp_path, capsys):
    out = tmp_path / "a.out"
    assert main(["estimate", str(video), "--csv", str(out), "--json-out", str(out), "--no-progress"]) == 2
    assert "one file" in capsys.readouterr().err and not out.exists()


def test_a_video_that_ends_before_its_stated_frames_warns(video, tmp_path, capsys):
    cut = tmp_path / "cut.avi"
    data = video.read_bytes()
    cut.write_bytes(data[: len(data) // 4])
    js = tmp_path / "cut.json"
    assert main(["estimate", str(cut), "--hfov-deg", "60", "--json-out", str(js), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "warning: the video ended after" in err and "its container states 400" in err
    doc = json.loads(js.read_text())
    n = len(doc["frames"])
    assert 0 < n < 400 and doc["summary"]["ended_early"] == {"frames": n, "stated_frames": 400}


def test_non_finite_pixels_make_every_point_invalid_without_disturbing_the_next_frames():
    rng = np.random.default_rng(0)
    cam = Camera.from_hfov(160, 120, 60.0)
    tex = cv2.GaussianBlur(rng.random((120, 160)).astype(np.float32), (0, 0), 1.2)
    tex = (tex - tex.min()) / np.ptp(tex)
    a, b = VideoLoomingEstimator(cam, 64, grid=(1, 2)), VideoLoomingEstimator(cam, 64, grid=(1, 2))
    for i in range(4):
        bad = tex.copy()
        bad[5:9, 5:9] = np.nan if i % 2 else np.inf
        ra = a.update_frame(tex, 0.1 * i)
        if i == 2:  # b sees a NaN frame in between, at its own time
            rb_bad = b.update_frame(bad, 0.1 * i - 0.05)
            assert not rb_bad.primary.valid and rb_bad.primary.reason == NON_FINITE_FRAME
            assert rb_bad.points and all(p.reason == NON_FINITE_FRAME for p in rb_bad.points)
        rb = b.update_frame(tex, 0.1 * i)
        # the skipped frame changed nothing: the same estimates as without it
        assert (ra.primary.valid, ra.primary.reason) == (rb.primary.valid, rb.primary.reason)


def _start(video: Path, tmp_path: Path) -> tuple[subprocess.Popen, Path, Path]:
    csv, js = tmp_path / "s.csv", tmp_path / "s.json"
    p = subprocess.Popen([sys.executable, "-m", "looming", "estimate", str(video), "--hfov-deg", "60", "--csv", str(csv),
                          "--json-out", str(js), "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    t0 = time.monotonic()
    while not (csv.exists() and csv.read_text().count("\n") > 3):
        assert p.poll() is None, p.communicate()
        assert time.monotonic() - t0 < 120, "no frames written in two minutes"
        time.sleep(0.01)
    return p, csv, js


@pytest.mark.parametrize("sigs,code,word", [
    ((signal.SIGTERM,), 143, "terminated"),
    ((signal.SIGINT, signal.SIGINT), 130, "interrupted"),  # two Ctrl-C 3 ms apart: the JSON complete all the same
])
def test_signals_leave_the_csv_and_the_json_with_the_same_frames(video, tmp_path, sigs, code, word):
    p, csv, js = _start(video, tmp_path)
    for s in sigs:
        p.send_signal(s)
        time.sleep(0.003)
    _, err = p.communicate(timeout=120)
    assert p.returncode == code, err
    assert err.count("\n") == 1 and err.startswith(f"{word} after ") and "Traceback" not in err, err
    rows = csv.read_text().splitlines()[1:]
    doc = json.loads(js.read_text())
    assert len(doc["frames"]) == len(rows) > 0
    assert doc["summary"]["complete"] is False and doc["summary"]["error"] == word
