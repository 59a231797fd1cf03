"""Tests of ``method="robust"`` (looming.robust): answers known from rendered ground truth.

Sequences are short (1000 -> 700 mm, 16 frames) and most are rendered with
2 x 2 supersampling to keep the file under its 90 s budget; the full suite
with every texture is ``benchmarks/robust_suite.py``.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from conftest import brodatz_or_skip

from looming import Camera, LoomingError, LoomingEstimator, relative_scale
from looming.core.geometry import plane_from_slant_tilt
from looming.core.kinematics import looming_from_log_range_ratios
from looming.robust import RobustConfig, RobustMethod, match_spectra, spectral_slant, window_spectrum
from looming.robust.grid import _packed_from_half
from looming.synthetic.render import render_plane
from looming.synthetic.scenes import ApproachScene
from looming.synthetic.textures import load_texture

CAM = Camera(512, 512, 800.0)
C = CAM.principal_point


def _frames(texture, slant_deg=0.0, rotation=0.0, end_mm=700.0, supersample=2):
    scene = ApproachScene(texture, slant_deg=slant_deg, rotation_deg_per_step=rotation, end_mm=end_mm, supersample=supersample)
    return scene, list(scene.frames())


_CACHE: dict = {}


def frames(*args, **kw):
    key = (args, tuple(sorted(kw.items())))
    if key not in _CACHE:
        _CACHE[key] = _frames(*args, **kw)
    return _CACHE[key]


def run(scene_frames, method="robust", transform=None, **options):
    scene, fr = scene_frames
    est = LoomingEstimator(CAM, 200, method=method, **options)
    out = []
    for f in fr:
        img = f.image if transform is None else transform(f.index, f.image)
        e = est.update(img, f.t_s, slant_rate_rad_s=f.slant_rate_rad_s)
        out.append((f, e))
    return out


def rel_errors(results):
    return np.array([abs(e.looming_per_s - f.looming_true_per_s) / f.looming_true_per_s for f, e in results if e.valid])


def rotate_about(img, angle_deg, center=C):
    M = cv2.getRotationMatrix2D(center, angle_deg, 1.0)
    return cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


# --- pure functions -----------------------------------------------------------------


@pytest.mark.parametrize("d", [16, 64, 256])
def test_packed_dft_power_matches_numpy_fft(d):
    """Two implementations agree: the power read from OpenCV's packed DFT squared and numpy's FFT."""
    z = np.random.default_rng(0).random((d, d)).astype(np.float32)
    a = cv2.dft(z).astype(np.float64)
    ref = np.abs(np.fft.fft2(z.astype(np.float64))) ** 2
    np.testing.assert_allclose((_packed_from_half(d) @ (a * a).ravel()).reshape(d, d // 2), ref[:, : d // 2], rtol=1e-4, atol=1e-2)


def test_constant_speed_fusion_is_exact():
    """R_{k-j} = R_k + v x_j, so e^{ell_j} - 1 = L_k x_j exactly (no half-frame lag)."""
    r_now, v = 400.0, 20.0
    x = np.array([1.0, 2.0, 4.0])
    ell = np.log((r_now + v * x) / r_now)
    assert looming_from_log_range_ratios(x, ell) == pytest.approx(v / r_now, rel=1e-12)


def _fractal_sheet(seed=0, n=1024, lam_min_px=12.0):
    """A band-limited random texture with a 1/f amplitude spectrum (no scale of its own)."""
    rng = np.random.default_rng(seed)
    k = np.hypot(*np.meshgrid(np.fft.fftfreq(n), np.fft.fftfreq(n)))
    filt = ((k <= 1 / lam_min_px) & (k >= 1 / 400.0)) / np.maximum(k, 1e-9)
    t = np.real(np.fft.ifft2(np.fft.fft2(rng.standard_normal((n, n))) * filt))
    return (0.5 + 0.15 * t / t.std()).astype(np.float32)


def _zoom(sheet, m, size=300, px=4.0):
    """The sheet seen at magnification ``m`` about its centre, 4 sheet pixels per image pixel.

    The sheet holds no wavelength under 12 of its pixels (3 image pixels), so cubic
    interpolation at these sample points is exact to well under a grey level: an
    exact zoom with no renderer in the loop."""
    c = (sheet.shape[1] - 1) / 2.0
    s = px / m
    A = np.array([[s, 0, c - s * (size - 1) / 2], [0, s, c - s * (size - 1) / 2]])
    return cv2.warpAffine(sheet, A, (size, size), flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP)


@pytest.mark.parametrize("m", [1.02, 1.1, 1.25])
def test_spectrum_shift_is_log_magnification(m):
    """An exact zoom by ``m`` shifts the log-polar spectrum by ``ln m`` (eq. in the module docstring).

    The zoomed frame's window is enlarged by ``m`` so that both see the same patch.
    On this scale-free texture the errors seen are under 0.001 in ``ln m``; the
    tolerance 0.003 is 15 % of the per-step log-magnification at 1000 mm.
    """
    cfg = RobustConfig()
    sheet = _fractal_sheet()
    c = (149.5, 149.5)
    a = window_spectrum(_zoom(sheet, 1.0), c, 200, cfg)
    b = window_spectrum(_zoom(sheet, m), c, 200, cfg, min(m, 1.27))
    res = match_spectra(a, b, init_log_scale=0.8 * math.log(m))  # a prediction 20 % off
    assert res.valid and res.corr > 0.9
    assert res.log_scale == pytest.approx(math.log(m), abs=0.003)
    assert abs(res.rotation_rad) < 0.01  # a tenth of the 5.6 deg orientation step


def test_slant_of_blobs_from_one_frame():
    """Eq. (17) over all directions: 45 deg slant, tilt 90 deg, on the isotropic blobs, within 3 deg."""
    tex = load_texture("blobs")
    img = render_plane(CAM, tex, plane_from_slant_tilt(700.0, math.radians(45), math.radians(90)), roi=(140, 140, 372, 372))
    s = spectral_slant(window_spectrum(img, C, 200))
    assert s.valid
    assert math.degrees(s.slant_rad) == pytest.approx(45.0, abs=3.0)
    assert math.degrees(s.tilt_rad) == pytest.approx(90.0, abs=5.0)


# --- relative_scale -----------------------------------------------------------------


@pytest.fixture(scope="module")
def blobs_pair_frames():
    tex = load_texture("blobs")
    roi = (20, 20, 492, 492)
    r0 = 800.0
    return {m: render_plane(CAM, tex, plane_from_slant_tilt(r0 / m), roi=roi, supersample=2) for m in (1.0, 1.02, 1.5, 2.0)}


@pytest.mark.parametrize("m", [1.02, 1.5, 2.0])
def test_relative_scale_fronto_parallel(blobs_pair_frames, m):
    """Target: within 2 % of the true magnification from 1.02 to 2 (seen: 0.1 %)."""
    s = relative_scale(blobs_pair_frames[1.0], blobs_pair_frames[m], CAM)
    assert s.valid, s.reason
    assert s.scale == pytest.approx(m, rel=0.02)
    inv = relative_scale(blobs_pair_frames[m], blobs_pair_frames[1.0], CAM)
    assert inv.valid and inv.scale == pytest.approx(1.0 / m, rel=0.02)


def _coarse_by_loop(spec_a, spec_b, max_log_scale=0.8):
    """The coarse search written as a scan over the scale shifts (its first implementation)."""
    g = spec_b.grid
    qb = spec_b.q[:, g.band] - spec_b.q[:, g.band].mean()
    ub, n_o = g.u[g.band], g.phi.size
    best = (-np.inf, 0.0, 0.0)
    for sh in np.arange(-max_log_scale, max_log_scale + 1e-9, 0.5 * g.du):
        x = (ub + sh - g.u[0]) / g.du
        ok = (x >= 0) & (x <= g.u.size - 1)
        if ok.sum() < 0.5 * ub.size:
            continue
        xi = np.clip(x[ok], 0, g.u.size - 1 - 1e-9)
        x0 = np.floor(xi).astype(np.intp)
        fx = xi - x0
        qa = spec_a.q[:, x0] * (1 - fx) + spec_a.q[:, np.minimum(x0 + 1, g.u.size - 1)] * fx
        qa = qa - qa.mean()
        qbb = qb[:, ok] - qb[:, ok].mean()
        cc = np.fft.irfft(np.conj(np.fft.rfft(qa, axis=0)) * np.fft.rfft(qbb, axis=0), n=n_o, axis=0).sum(axis=1)
        den = math.sqrt(float((qa * qa).sum() * (qbb * qbb).sum())) or 1.0
        r = int(np.argmax(cc))
        if cc[r] / den > best[0]:
            best = (cc[r] / den, float(sh), r * math.pi / n_o)
    return best[1], (best[2] if best[2] <= math.pi / 2 else best[2] - math.pi)


@pytest.mark.parametrize("m", [1.02, 1.5, 2.0])
def test_coarse_search_finds_the_magnification_as_a_scan_would(blobs_pair_frames, m):
    """The batched coarse search: within a step of ln m, and the scan's answer to the bit, both ways."""
    from looming.robust.match import coarse_scale_rotation

    a = window_spectrum(blobs_pair_frames[1.0], C, 200)
    b = window_spectrum(blobs_pair_frames[m], C, 200)
    for x, y, truth in ((a, b, math.log(m)), (b, a, -math.log(m))):
        s0, rho = coarse_scale_rotation(x, y)
        assert (s0, rho) == _coarse_by_loop(x, y)
        assert abs(s0 - truth) <= 0.5 * a.grid.du + 1e-9 and abs(rho) < 0.1


def test_coarse_search_on_a_fine_grid_runs_in_batches_with_the_same_answer(blobs_pair_frames):
    """n_orient = n_log_radius = 64: the shifts go in several batches (bounded memory), the scan's answer."""
    from looming.robust.match import coarse_scale_rotation

    cfg = RobustConfig(n_orient=64, n_log_radius=64)
    a = window_spectrum(blobs_pair_frames[1.0], C, 200, cfg)
    b = window_spectrum(blobs_pair_frames[1.5], C, 200, cfg)
    assert coarse_scale_rotation(a, b) == _coarse_by_loop(a, b)
    assert abs(coarse_scale_rotation(a, b)[0] - math.log(1.5)) <= 0.5 * a.grid.du + 1e-9


def test_relative_scale_invariances(blobs_pair_frames):
    """Gain and offset, a roll of the camera about its axis, a shift of a few pixels: same magnification."""
    a, b = blobs_pair_frames[1.0], blobs_pair_frames[1.5]
    base = relative_scale(a, b, CAM).scale
    variants = {
        "gain_offset": 0.55 * b + 0.3,
        "roll_25deg": rotate_about(b, 25.0),
        "shift_3px": np.roll(b, (3, -2), axis=(0, 1)),
    }
    for name, bb in variants.items():
        s = relative_scale(a, bb, CAM)
        assert s.valid, (name, s.reason)
        assert s.scale == pytest.approx(base, rel=0.01), name


def test_relative_scale_bad_input(blobs_pair_frames):
    a = blobs_pair_frames[1.0]
    bad = {"nan": np.full_like(a, np.nan), "zero": np.zeros_like(a), "constant": np.full_like(a, 0.4)}
    for name, b in bad.items():
        s = relative_scale(a, b, CAM)
        assert not s.valid and s.reason and not math.isfinite(s.scale), name
    with pytest.raises(LoomingError):
        relative_scale(a, a[:100], CAM)
    with pytest.raises(LoomingError):
        relative_scale(a, a, CAM, method="paper")


# --- the streaming method on rendered approaches -------------------------------------


@pytest.mark.parametrize("texture,slant", [("blobs", 0.0), ("gravel", 45.0), ("brick", 30.0)])
def test_approach_accuracy(texture, slant):
    """Target 5 % median relative error per row (seen on these rows: about 1 %); the paper's method is worse."""
    fr = frames(texture, slant)
    err = rel_errors(run(fr))
    assert err.size == len(fr[1]) - 1  # only the first frame lacks a predecessor
    assert np.median(err) < 0.05
    assert np.percentile(err, 90) < 0.10
    assert np.median(err) < np.median(rel_errors(run(fr, "paper")))


def _slant_mae(res, slant_deg):
    return np.mean([abs(math.degrees(e.slant_rad) - slant_deg) for f, e in res if e.valid])


def test_slant_from_texture_blobs_45():
    """Eq. (17) over all directions, stream (texture slant only): target 3 deg on an isotropic texture."""
    assert _slant_mae(run(frames("blobs", 45.0), perspective_slant_every=0), 45.0) < 3.0


def test_slant_from_perspective_on_anisotropic_brick():
    """The brick wall is far from isotropic (its texture slant is 10-18 deg off); the gradient of the
    magnification across the window needs only homogeneity: within 3 deg (seen: 1.7 deg), and the
    tilt within 10 deg (seen: 6 deg on this short, 2 x 2 supersampled run)."""
    fr = frames("brick", 30.0)
    res = run(fr)
    assert _slant_mae(res, 30.0) < 3.0
    tilts = [math.degrees(e.tilt_rad) for f, e in res[6:] if e.valid]
    assert np.median(np.abs(np.array(tilts) - 90.0)) < 10.0


def test_rotating_surface_with_encoder_rate():
    """Fig. 14 case: tilted 30 deg, turning 1 deg per step, slant rate from the "encoder": target 8 %."""
    brodatz_or_skip()
    fr = frames("D4", 30.0, rotation=-1.0)
    err = rel_errors(run(fr))
    assert np.median(err) < 0.08


def test_brightness_shift_and_roll_invariance():
    """A gain and offset changing every frame, a 3 px jitter and a steady camera roll leave the looming as it is."""
    fr = frames("gravel", 0.0)
    ref = np.array([e.looming_per_s for _, e in run(fr)][1:])
    rng = np.random.default_rng(1)
    gains = rng.uniform(0.6, 1.2, 64)
    shifts = rng.integers(-3, 4, (64, 2))
    transforms = {
        "gain_offset": lambda k, im: gains[k] * im + 0.1 * (1 - gains[k]),
        "jitter": lambda k, im: np.roll(im, tuple(shifts[k]), axis=(0, 1)),
        "roll_1deg_per_frame": lambda k, im: rotate_about(im, 1.0 * k),
        "rolled_30deg": lambda k, im: rotate_about(im, 30.0),
    }
    for name, tf in transforms.items():
        res = run(fr, transform=tf)
        err = rel_errors(res)
        assert err.size == len(fr[1]) - 1, name
        assert np.median(err) < 0.05, name
        got = np.array([e.looming_per_s for _, e in res][1:])
        assert np.median(np.abs(got / ref - 1)) < 0.03, name


@pytest.mark.parametrize(
    "name,make",
    [
        ("constant", lambda rng: np.full(CAM.shape, 0.6, np.float32)),
        ("zero", lambda rng: np.zeros(CAM.shape, np.float32)),
        ("nan", lambda rng: np.full(CAM.shape, np.nan, np.float32)),
        ("noise", lambda rng: rng.random(CAM.shape).astype(np.float32)),
        ("weak_noise", lambda rng: (0.5 + 0.02 * rng.standard_normal(CAM.shape)).astype(np.float32)),
    ],
)
def test_bad_windows_are_invalid_with_a_reason(name, make):
    rng = np.random.default_rng(3)
    est = LoomingEstimator(CAM, 200, method="robust")
    for k in range(4):
        e = est.update(make(rng), float(k))
        assert not e.valid and e.reason and not math.isfinite(e.looming_per_s), (name, k, e)
        assert e.to_dict()["looming_per_s"] is None


def test_recovers_after_bad_frames():
    fr = frames("blobs", 0.0)
    est = LoomingEstimator(CAM, 200, method="robust")
    for f in fr[1]:
        img = np.full(CAM.shape, np.nan, np.float32) if f.index in (5, 6) else f.image
        e = est.update(img, f.t_s)
        if f.index in (5, 6, 7):
            assert not e.valid
        elif f.index >= 8:
            assert e.valid and abs(e.looming_per_s / f.looming_true_per_s - 1) < 0.05


def test_options_and_config_errors():
    with pytest.raises(LoomingError, match="unknown option"):
        LoomingEstimator(CAM, 200, method="robust", treshold=3)
    with pytest.raises(LoomingError):
        RobustConfig(max_keyframes=0)
    with pytest.raises(LoomingError):
        RobustConfig(keyframe_log_scale=0.0)
    m = RobustMethod(CAM, 100, max_keyframes=3)
    assert m.config.max_keyframes == 3 and m.name == "robust"


def test_cli_experiment_approach_robust(capsys):
    from looming.cli import main

    rc = main(["experiment", "approach", "--texture", "blobs", "--method", "robust", "--end-mm", "900", "--no-figures", "--json"])  # the figures: test_cli_experiment.py
    assert rc == 0
    out = capsys.readouterr().out
    assert '"robust"' in out and "median_rel_err" in out


def test_blurred_noisy_camera_with_known_blur():
    """A 1.5 px Gaussian defocus and 4/255 noise: with the blur declared, the band stops where the
    blur leaves a quarter of the power and the rest is whitened (seen: under 1 %)."""
    from looming.synthetic.render import CameraEffects

    scene = ApproachScene("gravel", end_mm=700.0, supersample=2, effects=CameraEffects(blur_sigma_px=1.5, noise_sigma=4 / 255))
    res = run((scene, list(scene.frames())), blur_sigma_px=1.5)
    assert np.median(rel_errors(res)) < 0.05


def test_density_scales_as_range():
    """The reported density is the relative linear texture density (D_min of NOTES.md): R / R_first."""
    scene, fr = frames("blobs", 0.0)
    res = run((scene, fr))
    for f, e in res[1:]:
        assert e.density == pytest.approx(f.range_mm / fr[0].range_mm, rel=0.02)


def _render_fronto(tex, R, spin_rad=0.0):
    from looming.synthetic.render import render_plane

    cam = Camera(512, 512, 800.0)
    return render_plane(cam, tex, plane_from_slant_tilt(R, 0.0, 0.0, spin_rad=spin_rad), roi=(116, 116, 396, 396))


@pytest.mark.parametrize("step_mm,roll_deg", [(100.0, 0.0), (20.0, 5.0)])
def test_large_steps_and_fast_roll(step_mm, roll_deg):
    """11-25 % expansion per frame, or a 5 degree roll per frame: the baseline shrinks to keep
    the spectra within reach (measured: 0.3 % and 2.5 % median on gravel and blobs in `looming bench`)."""
    from looming.synthetic.textures import load_texture

    tex = load_texture("gravel")
    cam = Camera(512, 512, 800.0)
    est = LoomingEstimator(cam, 200, method="robust")
    errs = []
    n = int(round(600.0 / step_mm)) + 1 if roll_deg == 0 else 12
    for k in range(n):
        R = 1000.0 - step_mm * k
        e = est.update(_render_fronto(tex, R, math.radians(roll_deg * k)), float(k))
        if e.valid:
            errs.append(abs(e.looming_per_s - step_mm / R) / (step_mm / R))
    assert len(errs) >= n - 2
    assert float(np.median(errs)) < 0.05
