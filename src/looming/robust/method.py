"""The streaming robust method (``method="robust"``): keyframe matching, slant and a temporal filter per frame."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..core.geometry import Camera, rotation_fixating
from ..core.image import check_frame, extract_window
from ..core.keypoints import KeypointConfig, detect_keypoints, make_detector, to_uint8_window, tracked_scale
from ..core.options import config_from_options
from ..core.results import LoomingError, LoomingEstimate, SlantEstimate
from ..core.temporal import FilterConfig, LoomingFilter
from ..core.validate import MAX_ABS_TIME_S, check_int, check_optional_angular_velocity, check_real, check_xy
from .config import RobustConfig
from .direct import DirectTemplate, direct_log_scale, direct_template
from .grid import config_grid
from .match import SpectralMatch, coarse_scale_rotation, match_spectra
from .slant import perspective_tan_slant, spectral_slant, sub_window_spectra
from .spectrum import LogPolarSpectrum, window_spectrum

__all__ = ["RobustMethod"]

#: The keypoint stream's pair measurement (``fuse_keypoints``): the ``keypoint_scale`` baseline's defaults.
_KEYPOINTS = KeypointConfig()



@dataclass(frozen=True)
class _Keyframe:
    """A reference the new frames are matched against, until it is given up."""

    t_s: float
    ref_id: int  # its clone in the temporal filter
    specs: tuple[LogPolarSpectrum | None, ...]  # the main window's spectrum, then the consensus windows' (None: outside)
    sub_specs: tuple = ()  # the perspective slant's half-size sub-window spectra
    log_mean_scale: float = 0.0  # cumulative mean log magnification s0 (ln sqrt(gamma_first / gamma_key))
    xy: tuple[float, float] = (math.nan, math.nan)  # the fixation point in the keyframe
    direct: DirectTemplate | None = None  # its window for the direct refinement
    cam_R: np.ndarray | None = None  # the camera's orientation (from the gyro, relative to the run's start), if known
    keypoints: tuple | None = None  # its window's keypoints for the keypoint stream (None: none, or the stream is off)


@dataclass(frozen=True)
class _Range:
    """The log range ratio over the baseline and what the strain says of the slant."""

    ell: float
    motion_slant_rad: float
    tilt_rad: float


@dataclass(frozen=True)
class _Measurement:
    """One frame's match against one keyframe."""

    key: _Keyframe
    match: SpectralMatch
    spec: LogPolarSpectrum
    ell: float  # ln(R_key / R_now)
    sigma: float
    direct: bool
    gyro: float  # the weight of the readout across the translation's image direction (the gyro's) against the mean
    strain_rate: tuple[float, float]  # the anisotropic strain over the baseline / its length (1/s)
    range_: _Range
    spectral_log_scale: float
    direct_corr: float
    slant: tuple[float, float, float, float]  # (static slant, tilt, slant from texture, fused slant) seen in this frame


def _hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _rotation(rotvec: np.ndarray) -> np.ndarray:
    """``exp([rotvec]x)`` (Rodrigues)."""
    th = float(np.linalg.norm(rotvec))
    if th < 1e-12:
        return np.eye(3) + _hat(rotvec)
    k = _hat(rotvec / th)
    return np.eye(3) + math.sin(th) * k + (1.0 - math.cos(th)) * (k @ k)


class RobustMethod:
    """``method="robust"``: log-polar spectral scale matching against keyframes, with a temporal filter.

    A stateful shell around :func:`~looming.robust.spectrum.window_spectrum`,
    :func:`~looming.robust.slant.spectral_slant`,
    :func:`~looming.robust.match.match_spectra`,
    :func:`~looming.robust.direct.direct_log_scale` and
    :class:`~looming.core.temporal.LoomingFilter`.  Each frame (:meth:`update`):

    1. against each live keyframe (the last ``max_keyframes``): the spectrum of
       the window enlarged by the magnification the filter predicts since it,
       so that both see the same surface patch; the match (a coarse search at
       the start of a run), the median log scale over the consensus windows
       below ``consensus_below_px``, and the direct refinement below
       ``direct_below_px`` (:meth:`_measure`);
    2. the static slant, from perspective once measured, else from the texture (:meth:`_static_slant`);
    3. each match's log range ratio, from the match and the slant rate
       (:meth:`_log_range_ratio`, the image's slant rate only on evidence of
       turning, :meth:`_turning_evidence`), less the camera rotation's part off
       the principal point; with a gyro, the scale across the image direction
       of the camera's translation (:meth:`_gyro_readout`);
    4. the temporal filter: the matches fused with their baselines, the
       looming with its standard error and latency; the stated uncertainty also
       holds what the change of foreshortening can do to the mean scale (half
       the anisotropic strain rate) unless a gyro resolved it;
    5. the newest keyframe renewed once the next frame's magnification or
       rotation from it would pass ``keyframe_log_scale`` or the matcher's
       reach, or its match lost correlation (:meth:`_renew_due`); the
       perspective slant measured then.

    No estimate is given until the filter's standard error is below
    ``max_valid_std_per_s`` (the start of a run).  A frame that matches no
    keyframe (untextured, noise, NaN, window outside the image) clears the
    run: the next valid frame starts again.

    Parameters
    ----------
    camera : Camera
    window_px : int
    config : RobustConfig, optional
    **options
        :class:`RobustConfig` fields, when ``config`` is not given.
    """

    name = "robust"

    def __init__(self, camera: Camera, window_px: int, config: RobustConfig | None = None, **options: Any) -> None:
        if not isinstance(camera, Camera):
            raise LoomingError(f"camera must be a looming.Camera, got {type(camera).__name__}")
        window_px = check_int("window_px", window_px, 16, min(4096, camera.width, camera.height))
        self.config = config_from_options(RobustConfig, self.name, config, options)
        self.camera, self.window_px = camera, window_px
        config_grid(self.window_px, self.config)
        # The perspective slant needs half-size windows that can hold the band.
        self._persp = self.config.perspective_slant_every > 0
        if self._persp:
            try:
                config_grid(self.window_px // 2, self.config)
            except LoomingError:
                self._persp = False
        self._direct = self.config.direct_refine and self.window_px < self.config.direct_below_px
        self._fuse_kp = self.config.fuse_keypoints and self.window_px < self.config.keypoint_below_px
        self._detector = make_detector(_KEYPOINTS) if self._fuse_kp else None
        o = self.config.consensus_offset
        self._offsets: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
        if self.window_px < self.config.consensus_below_px and o > 0:
            self._offsets += ((o, o), (-o, o), (o, -o), (-o, -o))
        cfg = self.config
        self._filter_config = FilterConfig(process_noise=cfg.process_noise, steady_process_noise=cfg.steady_process_noise,
                                           switch_rate_per_s=cfg.switch_rate_per_s, max_valid_std_per_s=cfg.max_valid_std_per_s,
                                           max_valid_rel_std=cfg.max_valid_rel_std,
                                           max_clones=max(cfg.max_keyframes, 1) + 1)
        self.reset()

    def reset(self) -> None:
        cfg = self.config
        self._keys: list[_Keyframe] = []  # oldest first
        self._filter = LoomingFilter(self._filter_config)
        self._last_t: float | None = None
        self._looming: float = math.nan
        self._rotation_rate: float = math.nan
        self._slant_prev: SlantEstimate | None = None
        self._slants: deque[tuple[float, float, float]] = deque(maxlen=cfg.slant_frames)  # (t, static, from motion)
        self._tan_xy: deque[tuple[float, float]] = deque(maxlen=cfg.slant_frames)  # perspective measurements
        self._persp_cache: tuple[float, float] | None = None
        self._strain_rates: deque[tuple[float, float]] = deque(maxlen=cfg.slant_rate_frames)
        self._strain_mean: np.ndarray | None = None  # running mean of the anisotropic strain rate (1/s)
        self._cam_R: np.ndarray | None = None  # the camera's orientation from the gyro, relative to the run's start
        self._last_gyro: np.ndarray | None = None
        self._fc_S = np.zeros((3, 3))  # running second moments of (strain p, strain q, innovation)
        self._fc_n = 0.0
        self._z2 = {"direct": 1.0, "spectral": 1.0, "keypoint": 1.0}  # running mean squared normalised innovation per measurement stream
        self._z2_w = {"direct": 0.0, "spectral": 0.0, "keypoint": 0.0}

    # -- slant ---------------------------------------------------------------
    def _fused_slant(self, t_s: float, slant_rad: float, motion_slant_rad: float, rate: float | None) -> float:
        """Mean of the recent slants, each carried to ``t_s`` by the external rate when given.

        Uses the slants from motion (rotating surface, encoder rate given) when
        the current frame has one, else the slants from texture (eq. 17).
        """
        use_motion = math.isfinite(motion_slant_rad)
        vals = [motion_slant_rad if use_motion else slant_rad]
        r = rate if rate is not None else 0.0
        for t, static, motion in list(self._slants)[-(self.config.slant_frames - 1) :] if self.config.slant_frames > 1 else []:
            v = motion if use_motion else static
            if math.isfinite(v):
                vals.append(v + r * (t_s - t))
        vals = [v for v in vals if math.isfinite(v)]
        return float(np.clip(np.mean(vals), 0.0, self.config.max_slant_rad)) if vals else math.nan

    def _perspective_slant(self) -> tuple[float, float]:
        """Slant and tilt from the median of the recent perspective measurements (NaN if none)."""
        if self._persp_cache is None:
            pts = [q for q in self._tan_xy if math.isfinite(q[0])]
            if not pts:
                self._persp_cache = (math.nan, math.nan)
            else:
                tx, ty = np.median(np.array(pts), axis=0)
                self._persp_cache = (math.atan(math.hypot(tx, ty)), math.atan2(ty, tx) % math.pi)
        return self._persp_cache

    def _static_slant(self, spec: LogPolarSpectrum) -> tuple[float, float, float]:
        """``(slant, tilt, slant from texture)``: from perspective once measured, else from
        the texture's anisotropy (warm-started from the previous frame)."""
        p_slant, p_tilt = self._perspective_slant()
        if math.isfinite(p_slant):
            self._slant_prev = None
            return p_slant, p_tilt, math.nan
        prev = self._slant_prev
        sl = spectral_slant(spec, iterations=1 if prev is not None else 3, init=prev)
        self._slant_prev = sl if sl.valid else None
        return sl.slant_rad, sl.tilt_rad, sl.slant_rad

    def _turning_evidence(self, slant_rad: float) -> bool:
        """Whether the image says the surface turns: the mean of the recent anisotropic strain
        rates is ``slant_rate_evidence`` standard errors from zero (noise averages out, turning
        does not), and the surface is slanted at least ``min_turning_slant_rad`` (a turn of a
        nearly fronto-parallel surface strains it by ``tan(theta) dtheta / 2``: almost nothing,
        so strain seen there is not turning)."""
        cfg = self.config
        if len(self._strain_rates) < 3 or not (math.isfinite(slant_rad) and slant_rad >= cfg.min_turning_slant_rad):
            return False
        a = np.array(self._strain_rates)
        mean = a.mean(axis=0)
        se = a.std(axis=0, ddof=1) / math.sqrt(len(a))
        return float(np.hypot(mean[0], mean[1])) >= cfg.slant_rate_evidence * max(float(np.hypot(se[0], se[1])), 1e-12)

    # -- geometry ------------------------------------------------------------
    def _derotated(self, key: _Keyframe) -> tuple[float, float] | None:
        """Where the keyframe's fixation point would be in this frame had the camera only turned
        (the gyro's rotation since the keyframe); None without a gyro."""
        if key.cam_R is None or self._cam_R is None:
            return None
        cam = self.camera
        f = cam.focal_px
        r = (self._cam_R @ key.cam_R.T) @ np.array([(key.xy[0] - cam.cx) / f, (key.xy[1] - cam.cy) / f, 1.0])
        if not r[2] > 0:
            return None
        return (cam.cx + f * r[0] / r[2], cam.cy + f * r[1] / r[2])

    def _off_axis_log_scale(self, key: _Keyframe, xy_now: tuple[float, float]) -> float:
        """The mean log magnification that the window's move off the principal point alone gives
        (0 without the off-axis correction): ``1.5 ln(sec theta' / sec theta_key)`` for the part of
        the move the camera's rotation makes (the image of a solid angle grows as ``sec^3``;
        exact), ``ln(sec theta_now / sec theta')`` for the part its translation makes (a surface
        facing the optical axis: the depth ratio, not the range ratio); without a gyro the whole
        move counts as translation."""
        if not self.config.off_axis_correction:
            return 0.0
        ls = self.camera.log_sec
        mid = self._derotated(key)
        if mid is None:
            return ls(xy_now) - ls(key.xy)
        return 1.5 * (ls(mid) - ls(key.xy)) + (ls(xy_now) - ls(mid))

    def _virtual_jacobian(self, xy: tuple[float, float]) -> np.ndarray:
        """The 2 x 2 Jacobian at ``xy`` of the map from image pixels to the pixels of the camera
        turned to fixate ``xy`` (:func:`looming.core.geometry.rotation_fixating`)."""
        cam = self.camera
        R = rotation_fixating(cam, xy)
        f = cam.focal_px
        r = np.array([(xy[0] - cam.cx) / f, (xy[1] - cam.cy) / f, 1.0])
        p = R @ r  # along the new optical axis: (0, 0, |r|)
        # d(virtual normalised)/d(normalised) = (R[:2, :2] * p2 - p[:2] R[2, :2]) / p2^2, evaluated at p = (0, 0, p2)
        return R[:2, :2] / p[2]

    def _gyro_readout(self, key: _Keyframe, A: np.ndarray | None, m: SpectralMatch, xy_now: tuple[float, float]) -> float:
        """``ln(R_key / R_now)`` as the scale across the image direction of the camera's translation
        (the gyro removes the rotation from the point's image motion; what is left is the
        translation's), which the change of the surface's foreshortening does not touch
        (module docstring of :mod:`looming.robust`); NaN when it cannot be read.

        ``A`` is the direct refinement's affine (image pixels of the keyframe to the frame's),
        taken into the two virtually fixated views; without it the spectral strain stands in.
        """
        derot = self._derotated(key)
        if derot is None:
            return math.nan
        d = np.array([xy_now[0] - derot[0], xy_now[1] - derot[1]])  # the translation's image displacement
        if not float(np.hypot(*d)) >= self.config.gyro_min_translation_px:
            return math.nan
        j_now = self._virtual_jacobian(xy_now)
        u = j_now @ d
        w = np.array([-u[1], u[0]]) / float(np.hypot(*u))  # across the translation, in the current virtual view
        if A is not None:
            av = j_now @ A @ np.linalg.inv(self._virtual_jacobian(key.xy))
            return float(math.log(np.linalg.norm(av.T @ w)))
        # the spectrum's directional scale s(phi) = s0 + p cos 2phi + q sin 2phi (image axes)
        phi = math.atan2(w[1], w[0])
        return m.log_scale + m.strain_p * math.cos(2 * phi) + m.strain_q * math.sin(2 * phi) - self._off_axis_log_scale(key, xy_now)

    # -- matching ------------------------------------------------------------
    def _spectra(self, gray: np.ndarray, fixation_xy: tuple[float, float], scale: float) -> list[LogPolarSpectrum | None]:
        """The main window's spectrum (checked for texture and noise) and the consensus windows'
        (None where they leave the image), each enlarged by ``scale`` about the fixation point."""
        cfg, n = self.config, self.window_px
        out: list[LogPolarSpectrum | None] = []
        for i, (ox, oy) in enumerate(self._offsets):
            c = (fixation_xy[0] + ox * n * scale, fixation_xy[1] + oy * n * scale)
            sp = window_spectrum(gray, c, n, cfg, scale, check=i == 0)
            out.append(sp if (i == 0 or sp.valid) else None)
        return out

    def _match(self, key: _Keyframe, specs: list[LogPolarSpectrum | None], scale: float, rho0: float) -> SpectralMatch:
        """The main window's match against ``key``; its log scale replaced by the median over
        the consensus windows that match."""
        cfg = self.config
        m = match_spectra(key.specs[0], specs[0], math.log(scale), rho0, cfg.iterations, config=cfg)
        max_u = None
        if m.valid and cfg.fit_blur and abs(m.blur[0]) + math.hypot(m.blur[1], m.blur[2]) > cfg.blur_cut and cfg.blurred_min_wavelength_frac > 0:
            # the blur changed strongly between the frames: match again without the band's finest part
            max_u = math.log(1.0 / cfg.blurred_min_wavelength_frac)
            m2 = match_spectra(key.specs[0], specs[0], m.log_scale, m.rotation_rad, cfg.iterations, config=cfg, max_u=max_u)
            if m2.valid and m2.corr > m.corr:  # the coarser band agrees better: the fine scales were blurred
                m = m2
            else:  # the fine scales did not blur (e.g. the texture itself changed): keep the whole band
                max_u = None
        if not m.valid or len(self._offsets) == 1:
            return m
        scales = [m.log_scale]
        for ref, sp in zip(key.specs[1:], specs[1:]):
            if ref is None or sp is None:
                continue
            # the neighbours give only their log scale: one warm-started step, no strain or blur terms
            mc = match_spectra(ref, sp, m.log_scale, m.rotation_rad, 2, anisotropic=False, config=cfg, blur=False, max_u=max_u)
            if mc.valid and mc.corr >= cfg.min_match_corr:
                scales.append(mc.log_scale)
        if len(scales) < 3:
            return m
        return SpectralMatch(float(np.median(scales)), m.strain_p, m.strain_q, m.rotation_rad, m.gain, m.corr, True)

    def _log_range_ratio(self, m: SpectralMatch, rate: float | None, x: float, slant_rad: float, tilt: float) -> _Range:
        """``ln(R_key / R_now)`` in the image's own geometry: the across-tilt strain (the D_min
        term of NOTES.md, free of the change of foreshortening), i.e. the corrected eq. (13) in
        integrated form."""
        cfg = self.config
        r = math.hypot(m.strain_p, m.strain_q)
        psi = (0.5 * math.atan2(m.strain_q, m.strain_p)) % math.pi  # direction of the largest strain
        motion_slant = math.nan
        if rate is not None:
            # The slant turns by delta over the baseline: the along-tilt strain differs
            # from the across-tilt one by ln(cos th_now / cos th_ref) ~ -tan(th) delta, whose
            # sign is known from the encoder, so the across-tilt strain is s0 + sign(rate) r.
            delta = rate * x
            ell = m.log_scale + (math.copysign(r, rate) if rate != 0.0 else 0.0)
            if abs(delta) >= cfg.min_motion_slant_change_rad:
                motion_slant = float(np.clip(math.atan(2.0 * r / abs(delta)) + 0.5 * delta, 0.0, cfg.max_slant_rad))
                # turning away (delta > 0) compresses along the tilt: the least strain is along it
                tilt = psi if delta < 0 else (psi + math.pi / 2) % math.pi
        elif (cfg.use_image_slant_rate and r > cfg.strain_noise and math.isfinite(tilt)
              and min(d_tilt := abs((tilt - psi + math.pi / 2) % math.pi - math.pi / 2), math.pi / 2 - d_tilt) <= cfg.turning_axis_tolerance_rad
              and self._turning_evidence(slant_rad)):
            # a turning surface strains the texture along (or across) its tilt
            ell = m.log_scale - r if d_tilt < math.pi / 4 else m.log_scale + r
        else:
            ell = m.log_scale
        return _Range(ell, motion_slant, tilt)

    def _confidence(self, m: SpectralMatch, spec: LogPolarSpectrum) -> float:
        """The match's correlation above ``min_match_corr``, scaled down at low contrast."""
        cfg = self.config
        conf_match = (m.corr - cfg.min_match_corr) / (1.0 - cfg.min_match_corr) if cfg.min_match_corr < 1.0 else 1.0
        full = cfg.confidence_contrast_factor * cfg.min_contrast  # the contrast of full confidence (0: any)
        return float(np.clip(conf_match, 0.0, 1.0) * (min(1.0, spec.contrast / full) if full > 0 else 1.0))

    def _measure(self, key: _Keyframe, gray: np.ndarray, t_s: float, fixation_xy: tuple[float, float], rate: float | None,
                 slant_seen: tuple[float, float, float, float] | None, gyro: bool, first: bool) -> _Measurement | str:
        """The frame's match against ``key``, or the reason it has none.  ``slant_seen`` is the
        frame's slant as already measured (None: measure it here, from this window's spectrum)."""
        cfg, n = self.config, self.window_px
        x = t_s - key.t_s
        wmax = config_grid(n, cfg).dft / n - 1e-6
        rot = self._off_axis_log_scale(key, fixation_xy)
        rho0 = self._rotation_rate * x if math.isfinite(self._rotation_rate) else 0.0
        if first:
            scale = 1.0
        else:
            scale = math.exp(self._filter.predicted_log_range(key.ref_id, t_s) + rot)
        scale = min(max(scale, cfg.min_window_scale), wmax)
        if abs(scale - 1.0) <= 1e-3:
            scale = 1.0
        specs = self._spectra(gray, fixation_xy, scale)
        spec = specs[0]
        assert spec is not None
        if not spec.valid:
            if scale != 1.0 and spec.reason == "window leaves the image":
                # the plain window would see a smaller surface patch than the keyframe and
                # bias the scale low, so no estimate is better than a wrong one
                return "the window enlarged by the expected magnification leaves the image (fixation too near the border)"
            return spec.reason
        if first:
            s0, rho0 = coarse_scale_rotation(key.specs[0], spec, cfg.coarse_search_log_scale)
            scale = min(max(math.exp(s0), cfg.min_window_scale), wmax)
            specs = self._spectra(gray, fixation_xy, scale)
            spec = specs[0]
            if not spec.valid:
                return "the window enlarged by the expected magnification leaves the image (fixation too near the border)"
        if slant_seen is None:
            slant_static, tilt, tex_slant = self._static_slant(spec)
            slant_seen = (slant_static, tilt, tex_slant, self._fused_slant(t_s, slant_static, math.nan, rate))
        slant, tilt = slant_seen[3], slant_seen[1]
        m = self._match(key, specs, scale, rho0)
        if not m.valid or m.corr < cfg.min_match_corr:
            return m.reason if not m.valid else f"frames do not match (spectral correlation {m.corr:.2f} < {cfg.min_match_corr})"
        # the direct refinement of the log scale, where it agrees with the spectrum
        spectral_log_scale, direct_corr, direct, A, kept = m.log_scale, math.nan, False, None, math.nan
        if key.direct is not None:
            s_dir, direct_corr, A_dir, kept = direct_log_scale(key.direct, gray, fixation_xy, m.log_scale, m.rotation_rad, cfg, return_affine=True)
            if math.isfinite(s_dir) and direct_corr >= cfg.direct_min_corr and abs(s_dir - m.log_scale) <= cfg.direct_max_change:
                m, direct, A = replace(m, log_scale=s_dir), True, A_dir
        rr = self._log_range_ratio(m, rate, x, slant, tilt)
        ell = rr.ell - rot
        if A is not None:
            # the strain of the affine in the virtually fixated views: half the log ratio of its singular values
            av = self._virtual_jacobian(fixation_xy) @ A @ np.linalg.inv(self._virtual_jacobian(key.xy))
            sym = 0.5 * (av + av.T) / math.sqrt(max(abs(float(np.linalg.det(av))), 1e-12))
            strain = (0.5 * float(sym[0, 0] - sym[1, 1]), float(sym[0, 1]))
        else:
            strain = (m.strain_p, m.strain_q)
        gyro_weight = 0.0
        if gyro and rate is None:
            g = self._gyro_readout(key, A, m, fixation_xy)
            if math.isfinite(g) and abs(g - ell) <= cfg.direct_max_change:
                # the readout across the translation has no foreshortening bias (at most the strain r) but
                # more noise: weigh it by how much bias the mean could carry
                r2 = strain[0] ** 2 + strain[1] ** 2
                gyro_weight = r2 / (r2 + cfg.gyro_noise ** 2)
                ell += gyro_weight * (g - ell)
        sigma = cfg.direct_noise if direct else cfg.spectral_noise
        sigma = math.hypot(sigma, gyro_weight * cfg.gyro_noise)  # the readout across the translation is the noisier
        return _Measurement(key, m, spec, ell, sigma, direct, gyro_weight, (strain[0] / x, strain[1] / x), rr, spectral_log_scale, direct_corr,
                            slant_seen)

    def _foreshortening(self, meas: list[_Measurement], t_s: float) -> list[_Measurement]:
        """The measurements with the change of foreshortening taken out, as far as the run has shown it.

        The mean scale of a slanted patch is biased by ``p cos 2 tau + q sin 2 tau`` (``(p, q)`` the
        pair's anisotropic strain, ``tau`` the surface's tilt; Cipolla and Blake 1992), while the range
        changes smoothly: so the part of the filter's innovations that follows the strain's frame-to-frame
        changes gives ``c = (cos 2 tau, sin 2 tau)``.  A running least-squares fit of the innovations on
        the strain (time constant ``foreshortening_memory_s``) estimates ``c``; it is used shrunk by its
        evidence, ``z^2 / (z^2 + 9)`` with ``z`` its t-statistic, and clipped to ``|c| <= 1``."""
        cfg = self.config
        dt = t_s - (self._last_t if self._last_t is not None else t_s)
        lam = math.exp(-max(dt, 0.0) / cfg.foreshortening_memory_s)
        S = self._fc_S * lam
        n = self._fc_n * lam
        for q in meas:
            pred = self._filter.predicted_log_range(q.key.ref_id, t_s)
            if not math.isfinite(pred):
                continue
            x = t_s - q.key.t_s
            a = np.array([q.strain_rate[0] * x, q.strain_rate[1] * x, q.ell - pred])
            S = S + np.outer(a, a)
            n += 1.0
        self._fc_S, self._fc_n = S, n
        A, b = S[:2, :2], S[:2, 2]
        det = float(np.linalg.det(A))
        if n < 6 or not det > 1e-18:
            return meas
        c = np.linalg.solve(A, b)
        res = max(float(S[2, 2] - b @ c), 0.0) / max(n - 2.0, 1.0)
        se2 = res * np.diag(np.linalg.inv(A))
        z2 = float(c @ c) / max(float(se2.mean()), 1e-30)
        g = z2 / (z2 + 9.0)
        norm = float(np.hypot(*c))
        cu = g * (c / norm if norm > 1.0 else c)
        return [replace(q, ell=q.ell - (cu[0] * q.strain_rate[0] + cu[1] * q.strain_rate[1]) * (t_s - q.key.t_s)) for q in meas]

    def _fuse_keypoints(self, meas: list[_Measurement], gray: np.ndarray, fixation_xy: tuple[float, float], rate: float | None,
                        decay: float) -> int:
        """Each pair measured again by its keyframe's keypoints tracked into this frame (``fuse_keypoints``:
        :func:`looming.core.keypoints.tracked_scale`), where the keyframe has corners enough and enough of
        them track, into the filter with ``keypoint_noise`` (or their own standard error, where larger);
        the number of pairs measured so."""
        cfg = self.config
        # The pair's own corrections carried over: the off-axis move, and with an encoder's slant rate the strain
        # term of the turning surface.  Where the image's own evidence of turning corrected the pair's reading,
        # the keypoints' mean scale is biased as the uncorrected reading is: it stays out (docs/robust.md).
        pairs = [(q, q.range_.ell - q.match.log_scale) for q in meas if q.key.keypoints is not None]
        pairs = [(q, turn) for q, turn in pairs if rate is not None or turn == 0.0]
        img = self._keypoint_image(gray, fixation_xy) if pairs else None
        if img is None:
            return 0
        n = 0
        for q, turn in pairs:
            k = tracked_scale(q.key.keypoints, img, _KEYPOINTS)
            if not k.valid:
                continue
            ell_kp = k.log_scale + turn - self._off_axis_log_scale(q.key, fixation_xy)
            inflate = math.sqrt(max(1.0, self._z2["keypoint"])) if cfg.adaptive_noise_memory_s > 0 else 1.0
            sigma = max(cfg.keypoint_noise, k.std) if math.isfinite(k.std) else cfg.keypoint_noise
            z = self._filter.measure(q.key.ref_id, ell_kp, sigma * inflate)
            self._note_innovation("keypoint", z * inflate, decay)
            n += 1
        return n

    def _note_innovation(self, kind: str, z: float, decay: float) -> None:
        """A running mean of a measurement stream's squared normalised innovation (at its nominal
        sigma): where it stays above 1 the stream is noisier than its sigma says (the direct
        alignment following a second layer of the window, say), and its sigma is inflated by its
        square root (an adaptive measurement noise, Mehra 1970)."""
        if not math.isfinite(z):
            return
        w = self._z2_w[kind] * decay + 1.0
        self._z2[kind] = (self._z2[kind] * self._z2_w[kind] * decay + min(z * z, 100.0)) / w
        self._z2_w[kind] = w

    # -- keyframes -----------------------------------------------------------
    def _new_keyframe(self, gray: np.ndarray, fixation_xy: tuple[float, float], t_s: float, log_mean_scale: float,
                      plain: list[LogPolarSpectrum | None] | None = None) -> None:
        """Make this frame a keyframe: its plain spectra (reused when given), its clone in the
        filter and, with the perspective slant on, its sub-window spectra."""
        specs = plain if plain is not None else self._spectra(gray, fixation_xy, 1.0)
        subs = tuple(sub_window_spectra(gray, fixation_xy, self.window_px, self.config)) if self._persp else ()
        tpl = direct_template(gray, fixation_xy, self.window_px, self.config) if self._direct else None
        kps = self._keypoints(gray, fixation_xy) if self._fuse_kp else None
        ref = self._filter.start(t_s) if not self._filter.started else self._filter.clone()
        key = _Keyframe(t_s, ref, tuple(specs), subs, log_mean_scale, (float(fixation_xy[0]), float(fixation_xy[1])), tpl,
                        None if self._cam_R is None else self._cam_R.copy(), kps)
        self._keys.append(key)
        while len(self._keys) > self.config.max_keyframes:
            self._filter.drop(self._keys.pop(0).ref_id)

    def _keypoint_image(self, gray: np.ndarray, fixation_xy: tuple[float, float]) -> np.ndarray | None:
        """The window with its margin as the 8-bit image the keypoint stream reads (None when it leaves the image)."""
        patch = extract_window(gray, fixation_xy, self.window_px, int(_KEYPOINTS.margin_px))
        return None if patch is None else to_uint8_window(patch)

    def _keypoints(self, gray: np.ndarray, fixation_xy: tuple[float, float]) -> tuple | None:
        """A keyframe's keypoints for the keypoint stream (:func:`looming.core.keypoints.detect_keypoints`,
        with the 8-bit window they are tracked from); None when the window's margin leaves the image."""
        patch = extract_window(gray, fixation_xy, self.window_px, int(_KEYPOINTS.margin_px))
        if patch is None:
            return None
        return detect_keypoints(np.ascontiguousarray(patch, dtype=np.float32), self.window_px, _KEYPOINTS, self._detector, with_image=True)

    def _out_of_reach(self, key: _Keyframe, t_s: float) -> bool:
        """Whether the magnification or rotation from ``key`` to ``t_s`` is beyond the matcher's reach."""
        cfg = self.config
        ell = self._filter.predicted_log_range(key.ref_id, t_s)
        if math.isfinite(ell) and abs(ell) > math.log(cfg.max_baseline_scale):
            return True
        return math.isfinite(self._rotation_rate) and abs(self._rotation_rate * (t_s - key.t_s)) > cfg.max_baseline_rotation_rad

    def _renew_due(self, t_s: float, corr: float) -> bool:
        """Whether the next frame (one interval on) would be too magnified or turned from the
        newest keyframe, past ``keyframe_log_scale`` or the matcher's reach, or the match has
        lost correlation (the surface's pattern itself changes: shorter baselines then)."""
        cfg, key = self.config, self._keys[-1]
        if corr < cfg.renew_below_corr:
            return True
        dt = t_s - (self._last_t if self._last_t is not None else key.t_s)
        x_next = t_s + dt - key.t_s
        ell_next = self._filter.predicted_log_range(key.ref_id, t_s + dt)
        limit = cfg.direct_keyframe_log_scale if self._direct else cfg.keyframe_log_scale
        if math.isfinite(ell_next) and abs(ell_next) > min(math.log(cfg.max_baseline_scale), limit):
            return True
        return math.isfinite(self._rotation_rate) and abs(self._rotation_rate * x_next) > cfg.max_baseline_rotation_rad

    def _integrate_gyro(self, t_s: float, w: tuple[float, float, float] | None) -> None:
        """The camera's orientation since the run's start from the gyro (None once a frame of the
        run lacks a reading: the keyframes after it then carry none)."""
        if w is None:
            self._cam_R, self._last_gyro = None, None
            return
        wv = np.asarray(w, dtype=float)
        if not self._keys:  # the first frame of a run
            self._cam_R = np.eye(3)
        elif self._cam_R is not None and self._last_gyro is not None and self._last_t is not None:
            dt = t_s - self._last_t
            # a static direction d in camera coordinates evolves as d' = -w x d: R_now = exp(-[w dt]x) R_last
            self._cam_R = _rotation(-0.5 * (wv + self._last_gyro) * dt) @ self._cam_R
        else:
            self._cam_R = None
        self._last_gyro = wv

    # -- the stream ----------------------------------------------------------
    def update(self, gray: np.ndarray, t_s: float, fixation_xy: tuple[float, float], slant_rate_rad_s: float | None,
               angular_velocity_rad_s: tuple[float, float, float] | None = None) -> LoomingEstimate:
        check_frame(gray, self.camera.shape, "gray")
        if gray.ndim != 2:
            raise LoomingError(f"gray must be a 2-D grey frame (0..1), got shape {gray.shape}")
        t_s = check_real("t_s", t_s, -MAX_ABS_TIME_S, MAX_ABS_TIME_S)
        fixation_xy = check_xy("fixation_xy", fixation_xy)
        if slant_rate_rad_s is not None:
            slant_rate_rad_s = check_real("slant_rate_rad_s", slant_rate_rad_s, -1e3, 1e3)
        angular_velocity_rad_s = check_optional_angular_velocity("angular_velocity_rad_s", angular_velocity_rad_s)
        cfg = self.config
        rate = None if slant_rate_rad_s is None else float(slant_rate_rad_s)
        self._integrate_gyro(t_s, angular_velocity_rad_s)
        plain = self._spectra(gray, fixation_xy, 1.0) if not self._keys else None
        if plain is not None:
            spec0 = plain[0]
            assert spec0 is not None
            if not spec0.valid:
                self.reset()
                return LoomingEstimate.invalid(t_s, spec0.reason, self.name, extras={"contrast": spec0.contrast})
            slant_static, tilt, tex_slant = self._static_slant(spec0)
            slant = self._fused_slant(t_s, slant_static, math.nan, rate)
            self._new_keyframe(gray, fixation_xy, t_s, 0.0, plain)
            self._slants.append((t_s, slant_static, math.nan))
            self._last_t = t_s
            return LoomingEstimate.invalid(t_s, "need a second frame", self.name, slant_rad=slant, tilt_rad=tilt, density=1.0,
                                           extras={"contrast": spec0.contrast, "fine_ratio": spec0.fine_ratio, "slant_texture_rad": tex_slant})
        # 1. the matches against the live keyframes, the newest first (it measures the frame's slant)
        first = not math.isfinite(self._looming)
        self._filter.predict(t_s)
        newest = self._keys[-1]
        meas: list[_Measurement] = []
        reason = ""
        for key in reversed(self._keys):
            if key is not newest and self._out_of_reach(key, t_s):
                self._keys.remove(key)  # an older keyframe the matcher cannot reach any more: give it up
                self._filter.drop(key.ref_id)
                continue
            r = self._measure(key, gray, t_s, fixation_xy, rate, meas[0].slant if meas else None, angular_velocity_rad_s is not None,
                              first and key is newest)
            if isinstance(r, str):
                if key is newest:
                    reason = r
                    break
                self._keys.remove(key)  # an older keyframe out of reach: give it up
                self._filter.drop(key.ref_id)
                continue
            meas.append(r)
        if not meas:
            # the newest keyframe does not match: start again from this frame
            self.reset()
            self._integrate_gyro(t_s, angular_velocity_rad_s)
            plain = self._spectra(gray, fixation_xy, 1.0)
            p0 = plain[0]
            assert p0 is not None
            if p0.valid:
                self._new_keyframe(gray, fixation_xy, t_s, 0.0, plain)
                self._last_t = t_s
            return LoomingEstimate.invalid(t_s, reason or "frames do not match", self.name, extras={"contrast": p0.contrast})
        slant_static, tilt, tex_slant, slant = meas[0].slant
        extras: dict[str, Any] = {"slant_texture_rad": tex_slant}
        best = meas[0]
        m, spec = best.match, best.spec
        x = t_s - newest.t_s
        # 2. the filter
        learn = cfg.foreshortening_memory_s > 0 and rate is None and angular_velocity_rad_s is None
        if learn:
            meas = self._foreshortening(meas, t_s)
        am = cfg.adaptive_noise_memory_s
        decay = math.exp(-max(t_s - (self._last_t if self._last_t is not None else t_s), 0.0) / am) if am > 0 else 0.0
        for q in meas:
            kind = "direct" if q.direct else "spectral"
            inflate = math.sqrt(max(1.0, self._z2[kind])) if am > 0 else 1.0
            z = self._filter.measure(q.key.ref_id, q.ell, q.sigma * inflate)
            self._note_innovation(kind, z * inflate, decay)
            if self.config.fuse_spectral and q.direct:
                # the spectrum's own reading of the same pair: partly independent errors (texture statistics,
                # not pixel alignment), so the two together are better than either alone
                inflate = math.sqrt(max(1.0, self._z2["spectral"])) if am > 0 else 1.0
                z = self._filter.measure(q.key.ref_id, q.ell - (q.match.log_scale - q.spectral_log_scale), self.config.spectral_noise * inflate)
                self._note_innovation("spectral", z * inflate, decay)
        n_keypoint = 0
        if self._fuse_kp:
            n_keypoint = self._fuse_keypoints(meas, gray, fixation_xy, rate, decay)
        self._strain_rates.append((m.strain_p / x, m.strain_q / x))
        L, std = self._filter.looming, self._filter.std
        self._looming = L
        self._rotation_rate = m.rotation_rad / x
        # what the change of foreshortening can do to the mean scale: half the anisotropic strain rate
        # (a running mean of the strain rate vector, so that its noise averages out)
        sr = np.array(best.strain_rate)
        dt_last = t_s - (self._last_t if self._last_t is not None else newest.t_s)
        a = 1.0 if cfg.ambiguity_memory_s <= 0 or self._strain_mean is None else min(1.0, dt_last / cfg.ambiguity_memory_s)
        self._strain_mean = sr if self._strain_mean is None else (1.0 - a) * self._strain_mean + a * sr
        ambiguity = 0.0 if rate is not None else (1.0 - best.gyro) * 0.5 * float(np.hypot(*self._strain_mean))
        std_total = math.sqrt(std * std + ambiguity * ambiguity)
        log_mean_scale = newest.log_mean_scale + m.log_scale
        # the match against the oldest live keyframe: the longest baseline, the most turn (the slant from
        # motion, a turning surface with an encoder rate) and magnification (the perspective slant) to see
        oldest = max(meas, key=lambda q: t_s - q.key.t_s)
        rr = oldest.range_ if math.isfinite(oldest.range_.motion_slant_rad) else best.range_
        tilt = rr.tilt_rad
        # 3. renew the keyframe when due; measure the perspective slant against the old one then
        txy = (math.nan, math.nan)
        renew = self._renew_due(t_s, m.corr)
        early = sum(1 for q in self._tan_xy if math.isfinite(q[0])) < 3
        if self._persp and oldest.key.sub_specs and not math.isfinite(rr.motion_slant_rad) and (renew or early):
            txy = perspective_tan_slant(list(oldest.key.sub_specs), gray, fixation_xy, self.window_px, cfg, oldest.match.log_scale,
                                        self.camera.focal_px)
            if math.isfinite(txy[0]) or renew:
                self._tan_xy.append(txy)
                self._persp_cache = None
        if renew:
            self._new_keyframe(gray, fixation_xy, t_s, log_mean_scale)
        p_slant, p_tilt = self._perspective_slant()
        if math.isfinite(p_slant) and not math.isfinite(rr.motion_slant_rad):
            slant_static, tilt, slant = p_slant, p_tilt, p_slant
            extras["tan_slant_xy"] = (math.tan(p_slant) * math.cos(p_tilt), math.tan(p_slant) * math.sin(p_tilt))
        else:
            slant = self._fused_slant(t_s, slant_static, rr.motion_slant_rad, rate)
        self._slants.append((t_s, slant_static, rr.motion_slant_rad))
        self._last_t = t_s
        extras.update({
            "contrast": spec.contrast, "fine_ratio": spec.fine_ratio,
            "strain_pq": (round(m.strain_p, 5), round(m.strain_q, 5)), "log_scale": round(m.log_scale, 5), "corr": m.corr,
            "baseline_s": x, "log_range_ratio": best.ell, "log_scale_spectral": round(best.spectral_log_scale, 5), "direct_corr": best.direct_corr,
            "rotation_rad": m.rotation_rad, "range_ratio": math.exp(-self._filter.log_range), "matches": len(meas),
            "baselines_s": [round(t_s - q.key.t_s, 6) for q in meas], "direct": best.direct, "gyro_readout": best.gyro, "keypoint_matches": n_keypoint,
            "looming_filter_std_per_s": std, "foreshortening_std_per_s": ambiguity, "blur_change": m.blur,
        })
        if not self._filter.supported:
            return LoomingEstimate.invalid(
                t_s, f"the fit is not yet supported (standard error {std:.3f}/s > {max(cfg.max_valid_std_per_s, cfg.max_valid_rel_std * abs(L)):.3f}/s)", self.name,
                slant_rad=slant, tilt_rad=tilt, density=math.exp(-log_mean_scale), extras=extras)
        return LoomingEstimate(
            t_s=t_s, looming_per_s=L, slant_rad=slant, tilt_rad=tilt, valid=True, confidence=self._confidence(m, spec),
            density=math.exp(-log_mean_scale), method=self.name, extras=extras, looming_std_per_s=std_total,
            latency_s=self._filter.latency_s,
        )
