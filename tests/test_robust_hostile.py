"""Hostile calls of ``looming.robust``'s public names (the public-API fuzzer's reproducing calls).

Each bad argument raises a one-line :class:`LoomingError` before any work is done; the helpers the fuzzer
reached (spectra, slant) are no longer in ``__all__``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import looming.robust as robust
from looming import Camera
from looming.core.results import LoomingError
from looming.robust import RobustConfig, RobustMethod, relative_scale

CAM = Camera(128, 96, 150.0)


def _one_line(exc: pytest.ExceptionInfo) -> None:
    msg = str(exc.value)
    assert msg and "\n" not in msg, msg


def test_public_surface() -> None:
    assert sorted(robust.__all__) == ["RobustConfig", "RobustMethod", "relative_scale"]
    # the internals stay importable for the benchmarks and tests
    from looming.robust import match_spectra, perspective_tan_slant, spectral_slant, window_spectrum  # noqa: F401
    from looming.robust.direct import direct_log_scale, direct_template  # noqa: F401
    for mod in ("direct", "grid", "match", "slant", "spectrum"):
        assert getattr(robust, mod).__all__ == []


@pytest.mark.parametrize("kw", [
    {"consensus_offset": (1,)}, {"consensus_offset": [0.2]}, {"consensus_offset": "0.2"},
    {"coarse_search_log_scale": math.inf}, {"coarse_search_log_scale": 1e300}, {"coarse_search_log_scale": math.nan},
    {"max_scale_divergence": math.inf}, {"max_scale_divergence": -1.0},
    {"turning_axis_tolerance_rad": math.inf}, {"min_wavelength_px": math.inf}, {"dft_pad": (1.28,)},
    {"max_baseline_scale": 1e308}, {"slant_rate_evidence": math.inf}, {"confidence_contrast_factor": math.inf},
    {"perspective_min_log_scale": math.inf}, {"blur_sigma_px": math.inf}, {"min_spectral_overlap": None},
    {"direct_tolerance": math.nan}, {"n_orient": 32.0}, {"iterations": 2**70},
])
def test_config_field_refused(kw: dict) -> None:
    with pytest.raises(LoomingError) as exc:
        RobustConfig(**kw)
    _one_line(exc)


def test_config_defaults_unchanged() -> None:
    RobustConfig()  # the defaults pass
    RobustConfig(consensus_offset=0.0, coarse_search_log_scale=0.5, max_scale_divergence=2.0, blur_sigma_px=1.5)


@pytest.mark.parametrize("window_px", [2147483648, 10**18, [], 64.0, "64", None, True, 8, 97])
def test_method_window_px_refused(window_px) -> None:
    with pytest.raises(LoomingError) as exc:
        RobustMethod(CAM, window_px)
    _one_line(exc)


def test_method_camera_refused() -> None:
    with pytest.raises(LoomingError) as exc:
        RobustMethod(None, 64)  # type: ignore[arg-type]
    _one_line(exc)


def test_method_valid_window() -> None:
    m = RobustMethod(CAM, 64)
    assert m.window_px == 64 and isinstance(m.window_px, int)
    assert RobustMethod(CAM, np.int64(96)).window_px == 96


@pytest.mark.parametrize("method", [np.zeros((3, 3)), None, 1, ["robust"], "paper"])
def test_relative_scale_method_refused(method) -> None:
    a = np.zeros((96, 128), np.uint8)
    with pytest.raises(LoomingError) as exc:
        relative_scale(a, a, CAM, method=method, window_px=64)
    _one_line(exc)


def test_relative_scale_flat_is_invalid() -> None:
    a = np.full((96, 128), 0.5, np.float32)
    est = relative_scale(a, a, CAM, window_px=64)
    assert not est.valid and est.reason


def test_internals_bounded() -> None:
    """The helpers the fuzzer reached, now internal, still refuse unbounded work in one line."""
    from looming.robust.slant import perspective_tan_slant, spectral_slant
    from looming.robust.spectrum import window_spectrum

    rng = np.random.default_rng(0)
    gray = rng.random((96, 128)).astype(np.float32)
    cfg = RobustConfig()
    with pytest.raises(LoomingError) as exc:
        window_spectrum(gray, (64.0, 48.0), 2147483648)
    _one_line(exc)
    spec = window_spectrum(gray, (64.0, 48.0), 64)
    with pytest.raises(LoomingError) as exc:
        spectral_slant(spec, iterations=2**70)
    _one_line(exc)
    subs = [spec] * 4
    with pytest.raises(LoomingError) as exc:
        perspective_tan_slant(subs, gray, (64.0, 48.0), 10**9, cfg, 0.1, 150.0)
    _one_line(exc)


def test_config_deep_list_and_numpy_ints() -> None:
    deep: list = []
    for _ in range(10_000):
        deep = [deep]
    with pytest.raises(LoomingError) as exc:
        RobustConfig(direct_refine=deep)
    _one_line(exc)
    cfg = RobustConfig(slant_rate_frames=np.uint8(255), max_keyframes=np.int64(3))
    assert type(cfg.slant_rate_frames) is int and type(cfg.max_keyframes) is int
    RobustMethod(CAM, 64, config=cfg)


def test_update_arguments_refused() -> None:
    m = RobustMethod(CAM, 64)
    gray = np.zeros((96, 128), np.float32)
    for args in [(1.0, 0.0, (64.0, 48.0), None), ("", 0.0, (64.0, 48.0), None), (gray, math.inf, (64.0, 48.0), None),
                 (gray, 0.1, (64.0, 48.0), 10**300), (gray, 0.1, "xy", None), (np.zeros((10, 10), np.float32), 0.1, (64.0, 48.0), None)]:
        with pytest.raises(LoomingError) as exc:
            m.update(*args)
        _one_line(exc)
    with pytest.raises(LoomingError) as exc:
        m.update(gray, 0.1, (64.0, 48.0), None, angular_velocity_rad_s=(1.0, 2.0))
    _one_line(exc)


@pytest.mark.parametrize("opts", [{"confidence_contrast_factor": 5e-324}, {"min_contrast": 0.0}, {"min_match_corr": 1.0}])
def test_confidence_at_the_ends_of_its_options_is_finite(opts):
    """The confidence divides by the contrast of full confidence and by 1 - min_match_corr: at the ends of their
    ranges (a factor that underflows to 0, no contrast floor, a correlation floor of 1) it is finite, in [0, 1]
    (fuzz seed 2860 of benchmarks/fuzz.py --public --seed 23 raised ZeroDivisionError)."""
    from looming import LoomingEstimator
    from looming.synthetic.scenes import ApproachScene

    scene = ApproachScene("gravel", end_mm=880.0, step_mm=20.0)
    frames = list(scene.frames())
    if opts.get("min_match_corr") == 1.0:  # only a frame identical to its keyframe correlates at 1
        frames = [frames[0], frames[0], *frames[1:]]
    est = LoomingEstimator(scene.camera, 64, method="robust", **opts)
    out = [est.update(f.image, float(k)) for k, f in enumerate(frames)]
    assert all(0.0 <= e.confidence <= 1.0 and np.isfinite(e.confidence) for e in out)
    if opts.get("min_match_corr") != 1.0:
        assert sum(e.valid for e in out) >= 3
