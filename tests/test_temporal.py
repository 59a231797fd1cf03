"""The temporal filter of log range (looming.core.temporal): exact where it should be, honest about its error and lag."""

from __future__ import annotations

import math

import numpy as np
import pytest

from looming.core.kinematics import causal_looming_track
from looming.core.results import LoomingError
from looming.core.temporal import FilterConfig, LoomingFilter, filter_track


def _constant_speed(fps: float, seconds: float, R0: float = 2.0, v: float = 0.1):
    t = np.arange(int(round(fps * seconds)) + 1) / fps
    R = R0 - v * t
    return t, -np.log(R), v / R


@pytest.mark.parametrize("fps", [1.0, 10.0, 30.0])
def test_constant_closing_speed_is_followed_without_lag(fps):
    """The model's mean moves at constant closing speed, whose looming rises as the range falls: no lag
    (the prior on L weighs only at the first frames)."""
    t, y, L = _constant_speed(fps, 10.0 if fps == 1.0 else 3.0, R0=20.0 if fps == 1.0 else 2.0, v=0.5 if fps == 1.0 else 0.1)
    est, sd, lat = filter_track(t, y, 0.003)
    ok = np.isfinite(est)
    assert ok[-5:].all()
    assert np.max(np.abs(est[-5:] / L[-5:] - 1.0)) < 2e-3
    assert np.all(sd[ok] > 0) and np.all(lat[ok] >= 0)


def _rising(a: float, t: np.ndarray, L0: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """``y = -ln R`` and ``L`` of a motion whose looming rises at ``a`` per second beyond constant closing
    speed (``dL/dt = L^2 + a``), integrated finely (RK4)."""
    def f(v):
        return np.array([v[1], v[1] ** 2 + a])
    h, v, out, tt = 1e-3, np.array([0.0, L0]), [], 0.0
    for tk in t:
        while tt < tk - 1e-12:
            step = min(h, tk - tt)
            k1 = f(v); k2 = f(v + 0.5 * step * k1); k3 = f(v + 0.5 * step * k2); k4 = f(v + step * k3)
            v = v + step / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            tt += step
        out.append(v.copy())
    o = np.array(out)
    return o[:, 0], o[:, 1]


def test_the_stated_latency_is_the_lag_behind_a_change_of_speed():
    """A looming rising at a constant rate beyond the constant-speed model: once the filter has settled,
    the estimate trails the truth by the stated latency times that rate (to 5 %), whatever the latency
    is: a single manoeuvring model, and the two-model default once the manoeuvre is the likelier."""
    t = np.arange(61) / 30.0
    for cfg, a in ((FilterConfig(steady_process_noise=0.0, process_noise=0.3), 0.02), (FilterConfig(), 0.2)):
        y, L = _rising(a, t)
        est, _, lat = filter_track(t, y, 0.003, cfg)
        lag = (L[-1] - est[-1]) / a
        assert lag == pytest.approx(lat[-1], rel=0.05), (cfg, lag, lat[-1])
        assert lat[-1] > 0.05


def test_the_standard_error_is_calibrated_on_noisy_measurements():
    """Independent measurements against fixed keyframes with the sigma the filter is told: the truth
    within +-2 sigma in 90-99 % of 300 runs, and the spread of the error about the stated sigma."""
    rng = np.random.default_rng(0)
    t, y, L = _constant_speed(30.0, 1.5)
    errs, sds, hits = [], [], []
    for _ in range(300):
        f = LoomingFilter(FilterConfig())
        ref, y_ref = f.start(t[0]), y[0]
        for k in range(1, t.size):
            f.predict(t[k])
            f.measure(ref, y[k] - y_ref + rng.normal(0.0, 0.003), 0.003)
            if k % 10 == 0:  # a new keyframe every 10 frames: its clone carries the filter's own estimate
                ref, y_ref = f.clone(), y[k]
        errs.append(f.looming - L[-1])
        sds.append(f.std)
        hits.append(abs(f.looming - L[-1]) <= 2.0 * f.std)
    # the filter allows for a change of speed that this constant speed never makes: a little conservative
    assert np.mean(hits) >= 0.90
    assert 0.5 < np.std(errs) / np.median(sds) < 1.1


def test_a_keyframe_renewal_leaves_no_step():
    """Cloning the current frame as the new reference changes neither the estimate nor its variance."""
    t, y, _ = _constant_speed(30.0, 0.5)
    f = LoomingFilter()
    ref = f.start(t[0])
    for k in range(1, 10):
        f.predict(t[k])
        f.measure(ref, y[k] - y[0] + (0.001 if k % 2 else -0.001), 0.003)
    before = (f.looming, f.std, f.latency_s, f.log_range)
    new = f.clone()
    assert (f.looming, f.std, f.latency_s, f.log_range) == before
    f.drop(ref)
    assert f.has(new) and not f.has(ref) and (f.looming, f.std) == before[:2]
    assert f.predicted_log_range(new, t[9]) == pytest.approx(0.0, abs=1e-15)


def test_an_outlier_is_weighed_down_and_a_wild_one_rejected():
    t, y, L = _constant_speed(30.0, 1.0)
    clean, _, _ = filter_track(t, y, 0.003)
    bad = y.copy()
    bad[20] += 0.02  # 7 sigma: weighed down by Huber
    est, _, _ = filter_track(t, bad, 0.003)
    assert abs(est[-1] - clean[-1]) < 0.01
    f = LoomingFilter()
    ref = f.start(0.0)
    f.predict(1 / 30)
    f.measure(ref, 0.003, 0.003)
    f.predict(2 / 30)
    f.measure(ref, 5.0, 0.003)  # far beyond reject_sigma
    assert f.n_rejected == 1 and f.n_measurements == 1 and abs(f.looming) < 0.5


def test_the_estimate_is_supported_only_once_its_standard_error_is_small():
    f = LoomingFilter(FilterConfig(max_valid_std_per_s=0.05))
    ref = f.start(0.0)
    f.predict(1 / 30)
    f.measure(ref, 0.003, 0.003)
    assert not f.supported and f.std > 0.05  # one frame at 30 Hz: 0.003 over 1/30 s says little
    for k in range(2, 12):
        f.predict(k / 30)
        f.measure(ref, 0.003 * k, 0.003)
    assert f.supported and f.std <= 0.05


def test_the_models_weigh_by_how_well_they_predict():
    """A steady approach favours the steady model; a sudden change of speed the manoeuvring one."""
    t = np.arange(120) / 30.0
    v = np.where(t < 2.0, 0.1, 0.4)
    R = 2.0 - np.concatenate([[0.0], np.cumsum(v[1:] * np.diff(t))])
    y = -np.log(R)
    f = LoomingFilter()
    ref, y_ref = f.start(t[0]), y[0]
    probs = []
    for k in range(1, t.size):
        f.predict(t[k])
        f.measure(ref, y[k] - y_ref, 0.001)
        if k % 6 == 0:
            ref, y_ref = f.clone(), y[k]
        probs.append(f.model_probabilities)
    steady_before = probs[55][0]
    manoeuvre_after = max(p[1] for p in probs[60:75])
    assert steady_before > 0.8 and manoeuvre_after > 0.5


def test_causal_looming_track_is_the_filter_on_a_track_and_checks_its_arguments():
    t, y, L = _constant_speed(10.0, 4.0)
    est, sd, lat = causal_looming_track(t, y)
    np.testing.assert_array_equal(est, filter_track(t, y, 0.003, None, 3)[0])
    assert abs(est[-1] / L[-1] - 1.0) < 2e-3
    with pytest.raises(LoomingError, match="differ in length"):
        causal_looming_track(t, y[:-1])
    with pytest.raises(LoomingError, match="max_lag"):
        causal_looming_track(t, y, max_lag=0)
    with pytest.raises(LoomingError, match="sigma"):
        causal_looming_track(t, y, sigma=0.0)
    gaps = y.copy()
    gaps[5:8] = np.nan
    g, _, _ = causal_looming_track(t, gaps)
    assert np.isnan(g[5:8]).all() and np.isfinite(g[-1])


def test_filter_config_and_use_errors():
    for bad in ({"process_noise": 0.0}, {"huber_sigma": 3.0, "reject_sigma": 2.0}, {"max_clones": 0}, {"switch_rate_per_s": -1.0}):
        with pytest.raises(LoomingError):
            FilterConfig(**bad)
    f = LoomingFilter()
    with pytest.raises(LoomingError, match="before start"):
        f.predict(0.0)
    f.start(1.0)
    with pytest.raises(LoomingError, match="time went back"):
        f.predict(0.5)
    assert math.isnan(f.measure(99, 0.0, 0.003))  # an unknown reference
    assert math.isnan(f.measure(0, math.nan, 0.003)) and math.isnan(f.predicted_log_range(99, 1.0))
