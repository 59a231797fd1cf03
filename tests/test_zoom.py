"""A clean rendered zoom at 30 frames/s, as a new user tries it: no start-up transient, no ripple at keyframe
renewal, the latency and uncertainty stated, and no warning before the true time to contact crosses the threshold."""

from __future__ import annotations

import numpy as np
import pytest

from looming import LoomingEstimator
from looming.synthetic import ApproachScene
from looming.video import VideoLoomingEstimator

FPS = 30.0
SPEED_MM_S = 100.0  # 1000 -> 800 mm in 2 s: looming 0.100 -> 0.125/s, time to contact 10 -> 8 s


@pytest.fixture(scope="module")
def zoom():
    scene = ApproachScene("gravel", slant_deg=0.0, start_mm=1000.0, step_mm=SPEED_MM_S / FPS, end_mm=790.0,
                          frame_period_s=1.0 / FPS, window_px=96, supersample=2)
    return list(scene.frames()), scene.camera


def _run(est, frames):
    out = []
    for f in frames:
        e = est.update(f.image, t_s=f.t_s)
        out.append((f, e))
    return out


@pytest.mark.parametrize("path", ["estimator", "video"])
def test_no_start_up_transient_no_ripple_and_honest_statements(zoom, path):
    """Targets: no valid estimate more than 10 % off in the first second, an error standard deviation
    within 2 % of the true looming over the run (measured: 0.9 % / 0.1 % and 1.8 % / 0.2 %)."""
    frames, cam = zoom
    est = LoomingEstimator(cam, 96) if path == "estimator" else VideoLoomingEstimator(cam, 96)
    res = _run(est, frames)
    rel = np.array([e.looming_per_s / f.looming_true_per_s - 1.0 for f, e in res if e.valid])
    first = np.array([e.looming_per_s / f.looming_true_per_s - 1.0 for f, e in res if e.valid and f.t_s < 1.0])
    assert rel.size >= len(frames) - 4 and first.size >= 20
    assert np.max(np.abs(first)) < 0.10
    assert np.std(rel) < 0.02
    # the stated sigma covers the truth and the latency is stated (a fraction of a second)
    hits = [abs(e.looming_per_s - f.looming_true_per_s) <= 2.0 * e.looming_std_per_s for f, e in res if e.valid]
    assert np.mean(hits) >= 0.9
    lat = [e.latency_s for _, e in res if e.valid]
    assert all(np.isfinite(lat)) and 0.0 <= np.median(lat) < 0.5


def test_no_ripple_at_keyframe_renewal(zoom):
    """The estimate does not jump when a keyframe is renewed: frame-to-frame changes at renewals are no
    larger than elsewhere (a sawtooth of std 0.013/s at 8-frame renewals before)."""
    frames, cam = zoom
    est = LoomingEstimator(cam, 96)
    res = _run(est, frames)
    L = np.array([e.looming_per_s if e.valid else np.nan for _, e in res])
    truth = np.array([f.looming_true_per_s for f, _ in res])
    d = np.diff(L - truth)
    base = [e.extras.get("baselines_s") for _, e in res]
    renewal = np.array([b is not None and min(b) < 1.5 / FPS for b in base[1:]])  # a frame right after a renewal
    ok = np.isfinite(d)
    assert renewal[ok].sum() >= 3
    assert np.max(np.abs(d[ok & renewal])) <= max(2.0 * np.max(np.abs(d[ok & ~renewal])), 0.002)


def test_no_warning_before_the_true_time_to_contact_crosses_the_threshold(zoom):
    """``warn_ttc_s=9``: the true time to contact crosses 9 s at 0.97 s (900 mm); a warning needs the
    time to contact below 9 s with confidence (L - 2 sigma > 1/9)."""
    frames, cam = zoom
    est = VideoLoomingEstimator(cam, 96, warn_ttc_s=9.0)
    first = None
    for f in frames:
        r = est.update_frame(f.image, f.t_s)
        if r.warnings and first is None:
            first = f
    assert first is not None, "no warning at all"
    assert 1.0 / first.looming_true_per_s < 9.0
