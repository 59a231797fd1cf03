"""Re-fixation: a point that leaves the view is replaced (a new segment) and the frames stay valid; the old
point is re-acquired first while it can come back; segments in the CSV, the JSON and the plot's series."""

from __future__ import annotations

import csv
import json
import math

import cv2
import numpy as np
import pytest

from looming.cli import main
from looming.core.geometry import Camera
from looming.synthetic.render import to_uint8
from looming.synthetic.scenes import FreeCameraScene
from looming.video import VideoLoomingEstimator
from looming.video.plots import series_with_gaps
from looming.video.points import WINDOW_LEAVES

CAM = Camera(240, 180, 220.0)
#: yawing 40 degrees while approaching 1000 -> 400 mm: the starting point drifts out of the 240 px view by frame 25
LEAVING = FreeCameraScene(texture="gravel", camera=CAM, yaw_deg=40.0, start_mm=1000.0, step_mm=15.0, end_mm=400.0, supersample=1)


@pytest.fixture(scope="module")
def leaving():
    frames = list(LEAVING.frames())
    assert frames[-1].point_xy[0] < 0 < frames[0].point_xy[0]  # the surface point does leave the view
    return frames


def _err(e, f) -> float:
    """The relative error against the truth of whatever surface point is fixated: the one seen at the tracked pixel."""
    true = LEAVING.looming_at_pixel(f.t_s, e.extras["fixation_xy"])
    return abs(e.looming_per_s - true) / true


def _run(frames, refixate: bool):
    est = VideoLoomingEstimator(CAM, method="robust", fixation=frames[0].point_xy, refixate=refixate)
    out = [est.update(f.image, f.t_s) for f in frames]
    errs = [_err(e, f) for e, f in zip(out, frames) if e.valid]
    return out, float(np.mean([e.valid for e in out])), float(np.median(errs))


def test_refixation_keeps_frames_valid_with_the_error_unchanged(leaving):
    on, valid_on, err_on = _run(leaving, True)
    off, valid_off, err_off = _run(leaving, False)
    # measured: 95.1 % valid (39 of 41: the first frame and the one where the new point starts), median error 1.0 %
    # (each new point starts its temporal filter afresh); without re-fixation 48.8 % valid (every frame after the
    # window reached the border), 0.4 %
    assert valid_on >= 0.90
    assert valid_off < 0.60
    assert err_on < 0.03
    # the frames both measure are the same point's, measured the same; after the re-fixation the new points read
    # 3.8 % (2.4 % without the keypoint stream; 7.7 % when descriptor-matched keypoints were fused uncorrected for the turn)
    both = [k for k, (a, b) in enumerate(zip(on, off)) if a.valid and b.valid]
    assert len(both) >= 15 and all(on[k].looming_per_s == off[k].looming_per_s for k in both)
    after = [k for k, (a, b) in enumerate(zip(on, off)) if a.valid and not b.valid]
    assert len(after) >= 15 and float(np.median([_err(on[k], leaving[k]) for k in after])) < 0.05
    segments = [e.extras["segment"] for e in on]
    assert segments == sorted(segments) and segments[-1] >= 1  # numbered in order, at least one new point
    starts = [e for a, e in zip(on, on[1:]) if e.extras["segment"] != a.extras["segment"]]
    assert all(e.extras["refixated"] == WINDOW_LEAVES and e.reason == "need a second frame" for e in starts)
    # without: today's behaviour, the one point kept (its window at the border, then lost for good)
    assert all(e.extras["segment"] == 0 for e in off) and (off[-1].reason == WINDOW_LEAVES or off[-1].reason.startswith("fixation lost"))


def _occluded(k: int, blank: tuple[int, ...]):
    scene = FreeCameraScene(texture="gravel", camera=CAM, yaw_deg=6.0, start_mm=1000.0, step_mm=20.0, end_mm=1000.0 - 20.0 * (k - 1), supersample=1)
    frames = list(scene.frames())
    return [(np.full_like(f.image, 0.4) if f.index in blank else f.image, f) for f in frames]


def test_the_old_point_is_reacquired_first_then_replaced():
    frames = _occluded(12, blank=(4, 7, 8, 9))
    est = VideoLoomingEstimator(CAM, method="robust", fixation=frames[0][1].point_xy, reacquire_frames=2)
    out = [est.update(img, f.t_s) for img, f in frames]
    seg = [e.extras["segment"] for e in out]
    # one blank frame: the old point comes back (same segment, on the true point again)
    assert out[4].reason.startswith("fixation lost") and seg[:7] == [0] * 7
    assert math.dist(out[6].extras["fixation_xy"], frames[6][1].point_xy) < 1.0
    # three blank frames: two of re-acquisition, then a new point is sought (none in a blank frame) and found after it
    assert seg[7:] == [0, 0, 1, 1, 1] and out[9].reason.startswith("no textured window to fixate")
    assert out[10].reason == "need a second frame" and out[10].extras["refixated"].startswith("fixation lost")
    assert out[11].valid


def _folder(tmp_path, frames):
    d = tmp_path / "frames"
    d.mkdir()
    for f in frames:
        cv2.imwrite(str(d / f"f{f.index}.png"), to_uint8(f.image))
    return d


def test_cli_numbers_segments_and_no_refixate_keeps_todays_behaviour(leaving, tmp_path, capsys):
    d = _folder(tmp_path, leaving[::2])  # every other frame: the drift per frame doubles, the point leaves sooner
    x, y = leaving[0].point_xy
    base = ["estimate", str(d), "--fps", "0.5", "--focal-px", "220", "--fixation", f"{x},{y}", "--no-progress"]
    assert main([*base, "--json-out", str(tmp_path / "on.json"), "--csv", str(tmp_path / "on.csv")]) == 0
    assert main([*base, "--no-refixate", "--json-out", str(tmp_path / "off.json")]) == 0
    on, off = (json.loads((tmp_path / f"{k}.json").read_text()) for k in ("on", "off"))
    assert on["summary"]["segments"] >= 2 and off["summary"]["segments"] == 1
    assert on["summary"]["valid_fraction"] > off["summary"]["valid_fraction"] + 0.3
    rows = list(csv.DictReader((tmp_path / "on.csv").open()))
    assert [int(r["segment"]) for r in rows] == [f["segment"] for f in on["frames"]]
    assert "fixation segments" in capsys.readouterr().out
    # the plot's series: a gap (NaN) where the segment changes, so no line joins two surface points
    t, L = series_with_gaps(on["frames"])
    change = next(i for i, f in enumerate(on["frames"]) if f["segment"] == 1)
    assert np.isnan(L[change]) and len(t) == len(on["frames"]) + on["summary"]["segments"] - 1
