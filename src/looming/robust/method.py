"""The streaming robust method (``method="robust"``): keyframe matching, slant and a temporal model per frame."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..core.geometry import Camera
from ..core.kinematics import fit_looming, fit_looming_track, looming_from_log_scale
from ..core.options import config_from_options
from ..core.results import LoomingError, LoomingEstimate, SlantEstimate
from .config import RobustConfig
from .direct import DirectTemplate, direct_log_scale, direct_template
from .grid import config_grid
from .match import SpectralMatch, coarse_scale_rotation, match_spectra
from .slant import perspective_tan_slant, spectral_slant, sub_window_spectra
from .spectrum import LogPolarSpectrum, window_spectrum

__all__ = ["RobustMethod"]


@dataclass(frozen=True)
class _Keyframe:
    """The reference every new frame is matched against, until it is renewed."""

    t_s: float
    specs: tuple[LogPolarSpectrum | None, ...]  # the main window's spectrum, then the consensus windows' (None: outside)
    sub_specs: tuple = ()  # the perspective slant's half-size sub-window spectra
    log_range: float = 0.0  # ln(R_first / R_key) since the first frame of the run
    log_mean_scale: float = 0.0  # cumulative mean log magnification s0 (ln sqrt(gamma_first / gamma_key))
    n_frames: int = 0  # frames of the run up to the keyframe
    xy: tuple[float, float] = (math.nan, math.nan)  # the fixation point in the keyframe
    direct: DirectTemplate | None = None  # its window for the direct refinement


@dataclass(frozen=True)
class _Range:
    """The log range ratio over the baseline and what the strain says of the slant."""

    ell: float
    motion_slant_rad: float
    tilt_rad: float


class RobustMethod:
    """``method="robust"``: log-polar spectral scale matching against a keyframe, with a temporal model.

    A thin stateful shell around :func:`~looming.robust.spectrum.window_spectrum`,
    :func:`~looming.robust.slant.spectral_slant`,
    :func:`~looming.robust.match.match_spectra` and
    :func:`~looming.core.kinematics.fit_looming`.  Each frame (:meth:`update`):

    1. the spectrum of the window enlarged by the magnification predicted since
       the keyframe, so that both see the same surface patch (:meth:`_spectra`);
       for windows below ``consensus_below_px``, also of four diagonal
       neighbours (the consensus windows);
    2. the static slant, from perspective once measured, else from the texture (:meth:`_static_slant`);
    3. the match against the keyframe (:meth:`_match`; a coarse search at the
       start of a run), the median log scale over the consensus windows;
    4. the log range ratio from the match and the slant rate (:meth:`_log_range_ratio`),
       the image's slant rate only when the strain gives evidence of turning (:meth:`_turning_evidence`);
    5. the temporal model: the looming at the newest frame fitted to the last
       ``fusion_pairs`` matches (:func:`~looming.core.kinematics.fit_looming`);
    6. the keyframe renewed when it is ``history`` frames old or the next frame
       would leave the matcher's reach (:meth:`_renew_keyframe`), the
       perspective slant measured then.

    An invalid frame (untextured, noise, NaN, window outside the image, no
    match) clears the run: the next valid frame starts again and the one
    after it gives an estimate.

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
        self.config = config_from_options(RobustConfig, self.name, config, options)
        self.camera, self.window_px = camera, int(window_px)
        config_grid(self.window_px, self.config)
        # The perspective slant needs half-size windows that can hold the band.
        self._persp = self.config.perspective_slant_every > 0
        if self._persp:
            try:
                config_grid(self.window_px // 2, self.config)
            except LoomingError:
                self._persp = False
        self._direct = self.config.direct_refine and self.window_px < self.config.direct_below_px
        o = self.config.consensus_offset
        self._offsets: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
        if self.window_px < self.config.consensus_below_px and o > 0:
            self._offsets += ((o, o), (-o, o), (o, -o), (-o, -o))
        self.reset()

    def reset(self) -> None:
        cfg = self.config
        self._key: _Keyframe | None = None
        self._last_t: float | None = None
        self._looming: float = math.nan
        self._rotation_rate: float = math.nan
        self._slant_prev: SlantEstimate | None = None
        self._slants: deque[tuple[float, float, float]] = deque(maxlen=cfg.slant_frames)  # (t, static, from motion)
        self._tan_xy: deque[tuple[float, float]] = deque(maxlen=cfg.slant_frames)  # perspective measurements
        self._persp_cache: tuple[float, float] | None = None
        self._pairs: deque[tuple[float, float, float]] = deque(maxlen=cfg.fusion_pairs)  # (t_key, t, ell)
        self._track: deque[tuple[float, float, bool]] = deque(maxlen=cfg.fusion_frames)  # (t, ln(R_first / R), matched directly)
        self._strain_rates: deque[tuple[float, float]] = deque(maxlen=cfg.slant_rate_frames)
        self._frames_since_key = 0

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

    # -- matching ------------------------------------------------------------
    def _predicted(self, t_s: float) -> tuple[float | None, float]:
        """Magnification and rotation predicted from the keyframe to ``t_s`` (None: no prediction yet)."""
        assert self._key is not None
        x = t_s - self._key.t_s
        rho = self._rotation_rate * x if math.isfinite(self._rotation_rate) else 0.0
        if not math.isfinite(self._looming):
            return None, rho
        return max(1.0 + self._looming * x, 0.1), rho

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

    def _match(self, specs: list[LogPolarSpectrum | None], scale: float, rho0: float) -> SpectralMatch:
        """The main window's match against the keyframe; its log scale replaced by the median over
        the consensus windows that match."""
        cfg = self.config
        assert self._key is not None
        m = match_spectra(self._key.specs[0], specs[0], math.log(scale), rho0, cfg.iterations, config=cfg)
        max_u = None
        if m.valid and cfg.fit_blur and abs(m.blur[0]) + math.hypot(m.blur[1], m.blur[2]) > cfg.blur_cut and cfg.blurred_min_wavelength_frac > 0:
            # the blur changed strongly between the frames: match again without the band's finest part
            max_u = math.log(1.0 / cfg.blurred_min_wavelength_frac)
            m2 = match_spectra(self._key.specs[0], specs[0], m.log_scale, m.rotation_rad, cfg.iterations, config=cfg, max_u=max_u)
            if m2.valid and m2.corr > m.corr:  # the coarser band agrees better: the fine scales were blurred
                m = m2
            else:  # the fine scales did not blur (e.g. the texture itself changed): keep the whole band
                max_u = None
        if not m.valid or len(self._offsets) == 1:
            return m
        scales = [m.log_scale]
        for ref, sp in zip(self._key.specs[1:], specs[1:]):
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
        """``ln(R_key / R_now)``: the across-tilt strain (the D_min term of NOTES.md, free of the
        change of foreshortening), i.e. the corrected eq. (13) in integrated form."""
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
        conf_match = (m.corr - cfg.min_match_corr) / (1.0 - cfg.min_match_corr)
        return float(np.clip(conf_match, 0.0, 1.0) * min(1.0, spec.contrast / (cfg.confidence_contrast_factor * cfg.min_contrast)))

    # -- keyframes -----------------------------------------------------------
    def _new_keyframe(self, gray: np.ndarray, fixation_xy: tuple[float, float], t_s: float, log_range: float, log_mean_scale: float,
                      n_frames: int, plain: list[LogPolarSpectrum | None] | None = None) -> None:
        """Make this frame the keyframe: its plain spectra (reused when given) and, with the
        perspective slant on, its sub-window spectra."""
        specs = plain if plain is not None else self._spectra(gray, fixation_xy, 1.0)
        subs = tuple(sub_window_spectra(gray, fixation_xy, self.window_px, self.config)) if self._persp else ()
        tpl = direct_template(gray, fixation_xy, self.window_px, self.config) if self._direct else None
        self._key = _Keyframe(t_s, tuple(specs), subs, log_range, log_mean_scale, n_frames, (float(fixation_xy[0]), float(fixation_xy[1])), tpl)
        if n_frames == 0:  # the start of a run: the track's first frame
            self._track.clear()
            self._track.append((t_s, 0.0, True))

    def _renew_due(self, t_s: float, corr: float) -> bool:
        """Whether the next frame (one interval on) would be too old, too magnified or too
        turned to match against the keyframe, or the match has lost correlation (the
        surface's pattern itself changes: shorter baselines then)."""
        cfg, key = self.config, self._key
        assert key is not None
        if corr < cfg.renew_below_corr:
            return True
        dt = t_s - (self._last_t if self._last_t is not None else key.t_s)
        x_next = t_s + dt - key.t_s
        if self._frames_since_key >= (cfg.direct_history if self._direct else cfg.history):
            return True
        if math.isfinite(self._looming) and abs(math.log1p(max(self._looming * x_next, -0.9))) > min(math.log(cfg.max_baseline_scale), cfg.renew_log_scale):
            return True
        return math.isfinite(self._rotation_rate) and abs(self._rotation_rate * x_next) > cfg.max_baseline_rotation_rad

    # -- the stream ----------------------------------------------------------
    def update(self, gray: np.ndarray, t_s: float, fixation_xy: tuple[float, float], slant_rate_rad_s: float | None,
               angular_velocity_rad_s: tuple[float, float, float] | None = None) -> LoomingEstimate:
        cfg, n = self.config, self.window_px
        rate = None if slant_rate_rad_s is None else float(slant_rate_rad_s)
        # 1. the spectra, enlarged by the magnification predicted since the keyframe
        if self._key is None:
            scale, rho0 = 1.0, 0.0
        else:
            pred, rho0 = self._predicted(t_s)
            scale = 1.0 if pred is None else pred
        wmax = config_grid(n, cfg).dft / n - 1e-6
        scale = min(max(scale, cfg.min_window_scale), wmax)
        if abs(scale - 1.0) <= 1e-3:
            scale = 1.0
        specs = self._spectra(gray, fixation_xy, scale)
        spec = specs[0]
        assert spec is not None
        if not spec.valid:
            reason = spec.reason
            if self._key is not None and scale != 1.0 and reason == "window leaves the image":
                # the plain window would see a smaller surface patch than the keyframe and
                # bias the scale low, so no estimate is better than a wrong one
                reason = "the window enlarged by the expected magnification leaves the image (fixation too near the border)"
            self.reset()
            return LoomingEstimate.invalid(t_s, reason, self.name, extras={"contrast": spec.contrast})
        # 2. static slant
        slant_static, tilt, tex_slant = self._static_slant(spec)
        slant = self._fused_slant(t_s, slant_static, math.nan, rate)
        extras: dict[str, Any] = {"contrast": spec.contrast, "fine_ratio": spec.fine_ratio, "slant_texture_rad": tex_slant}
        if self._key is None:
            self._new_keyframe(gray, fixation_xy, t_s, 0.0, 0.0, 0, specs if scale == 1.0 else None)
            self._frames_since_key = 0
            self._slants.append((t_s, slant_static, math.nan))
            self._last_t = t_s
            return LoomingEstimate.invalid(t_s, "need a second frame", self.name, slant_rad=slant, tilt_rad=tilt, density=1.0, extras=extras)
        # 3. match against the keyframe (a coarse search, then a refinement, at the start of a run)
        key = self._key
        x = t_s - key.t_s
        if not math.isfinite(self._looming):
            s0, rho0 = coarse_scale_rotation(key.specs[0], spec, cfg.coarse_search_log_scale)
            scale = min(max(math.exp(s0), cfg.min_window_scale), wmax)
            specs = self._spectra(gray, fixation_xy, scale)
            spec = specs[0]
            if not spec.valid:
                self.reset()
                return LoomingEstimate.invalid(t_s, "the window enlarged by the expected magnification leaves the image "
                                               "(fixation too near the border)", self.name, slant_rad=slant, tilt_rad=tilt, extras=extras)
        m = self._match(specs, scale, rho0)
        if not m.valid or m.corr < cfg.min_match_corr:
            reason = m.reason if not m.valid else f"frames do not match (spectral correlation {m.corr:.2f} < {cfg.min_match_corr})"
            # start again from this frame
            self.reset()
            self._new_keyframe(gray, fixation_xy, t_s, 0.0, 0.0, 0)
            self._frames_since_key = 0
            self._last_t = t_s
            return LoomingEstimate.invalid(t_s, reason, self.name, slant_rad=slant, tilt_rad=tilt, extras=extras)
        # 3b. the direct refinement of the log scale, where it agrees with the spectrum
        spectral_log_scale, direct_corr, direct = m.log_scale, math.nan, False
        if key.direct is not None:
            s_dir, direct_corr = direct_log_scale(key.direct, gray, fixation_xy, m.log_scale, m.rotation_rad, cfg)
            if math.isfinite(s_dir) and direct_corr >= cfg.direct_min_corr and abs(s_dir - m.log_scale) <= cfg.direct_max_change:
                m, direct = replace(m, log_scale=s_dir), True
        # 4. log range ratio over the baseline; off the principal point, from depths to ranges
        self._strain_rates.append((m.strain_p / x, m.strain_q / x))
        rr = self._log_range_ratio(m, rate, x, slant, tilt)
        tilt = rr.tilt_rad
        ell = rr.ell - (self.camera.log_sec(fixation_xy) - self.camera.log_sec(key.xy) if cfg.off_axis_correction else 0.0)
        log_range = key.log_range + ell
        # 5. the temporal model: the newest pair alone, then fitted over the recent frames (or pairs)
        L_pair = looming_from_log_scale(ell, x)
        self._pairs.append((key.t_s, t_s, ell))
        self._track.append((t_s, log_range, direct))
        L = L_pair
        use_track = cfg.fusion_source == "track" or (cfg.fusion_source == "auto" and all(q[2] for q in self._track))
        if use_track:
            if len(self._track) >= 2:
                L_fit, _, _ = fit_looming_track([q[0] for q in self._track], [q[1] for q in self._track], t_s, cfg.fusion_model, cfg.fusion_outlier_sigma, recency=cfg.fusion_recency)
                if math.isfinite(L_fit):
                    L = L_fit
        elif len(self._pairs) > 1:
            L_fit, _, _ = fit_looming(list(self._pairs), t_s, cfg.fusion_model, cfg.fusion_outlier_sigma, recency=cfg.fusion_recency)
            if math.isfinite(L_fit):
                L = L_fit
        self._looming = L
        self._rotation_rate = m.rotation_rad / x
        log_mean_scale = key.log_mean_scale + m.log_scale
        self._frames_since_key += 1
        # 6. renew the keyframe when due; measure the perspective slant against the old one then
        txy = (math.nan, math.nan)
        renew = self._renew_due(t_s, m.corr)
        # the perspective slant: at every renewal, and every frame until there are three measurements
        early = sum(1 for q in self._tan_xy if math.isfinite(q[0])) < 3
        if self._persp and key.sub_specs and not math.isfinite(rr.motion_slant_rad) and (renew or early):
            txy = perspective_tan_slant(list(key.sub_specs), gray, fixation_xy, n, cfg, m.log_scale, self.camera.focal_px)
            if math.isfinite(txy[0]) or renew:
                self._tan_xy.append(txy)
                self._persp_cache = None
        if renew:
            self._new_keyframe(gray, fixation_xy, t_s, log_range, log_mean_scale, key.n_frames + self._frames_since_key)
            self._frames_since_key = 0
        p_slant, p_tilt = self._perspective_slant()
        if math.isfinite(p_slant) and not math.isfinite(rr.motion_slant_rad):
            slant_static, tilt, slant = p_slant, p_tilt, p_slant
            extras["tan_slant_xy"] = (math.tan(p_slant) * math.cos(p_tilt), math.tan(p_slant) * math.sin(p_tilt))
        else:
            slant = self._fused_slant(t_s, slant_static, rr.motion_slant_rad, rate)
        self._slants.append((t_s, slant_static, rr.motion_slant_rad))
        self._last_t = t_s
        extras.update({
            "strain_pq": (round(m.strain_p, 5), round(m.strain_q, 5)), "log_scale": round(m.log_scale, 5), "corr": m.corr,
            "baseline_s": x, "log_range_ratio": ell, "log_scale_spectral": round(spectral_log_scale, 5), "direct_corr": direct_corr, "fusion": "track" if use_track else "pairs", "rotation_rad": m.rotation_rad, "range_ratio": math.exp(-log_range),
            "looming_pair_per_s": L_pair, "fused_pairs": len(self._pairs), "blur_change": m.blur,
        })
        return LoomingEstimate(
            t_s=t_s, looming_per_s=L, slant_rad=slant, tilt_rad=tilt, valid=True, confidence=self._confidence(m, spec),
            density=math.exp(-log_mean_scale), method=self.name, extras=extras,
        )
