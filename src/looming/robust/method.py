"""The streaming robust method (``method="robust"``): spectra, matching, slant and causal fusion per frame."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.geometry import Camera
from ..core.kinematics import looming_from_log_scale
from ..core.options import config_from_options
from ..core.results import LoomingError, LoomingEstimate, SlantEstimate
from .config import RobustConfig
from .grid import config_grid
from .match import SpectralMatch, coarse_scale_rotation, match_spectra
from .slant import perspective_tan_slant, spectral_slant, sub_window_spectra
from .spectrum import LogPolarSpectrum, window_spectrum

__all__ = ["RobustMethod"]


@dataclass(frozen=True)
class _Past:
    """What the method keeps of one frame of the current run."""

    t_s: float
    spec: LogPolarSpectrum
    slant_rad: float
    tilt_rad: float
    slant_rate_rad_s: float | None
    motion_slant_rad: float = math.nan
    sub_specs: tuple = ()
    tan_slant_xy: tuple[float, float] = (math.nan, math.nan)
    log_range: float = 0.0  # ln(R_first / R) since the first frame of this run
    log_mean_scale: float = 0.0  # cumulative mean log magnification s0 since the first frame (ln sqrt(gamma_first / gamma))


@dataclass(frozen=True)
class _Range:
    """The log range ratio over the baseline and what the strain says of the slant."""

    ell: float
    motion_slant_rad: float
    tilt_rad: float


class RobustMethod:
    """``method="robust"``: log-polar spectral scale matching with causal fusion.

    A thin stateful shell around :func:`~looming.robust.spectrum.window_spectrum`,
    :func:`~looming.robust.slant.spectral_slant`,
    :func:`~looming.robust.match.match_spectra` and the constant-speed step of
    :mod:`looming.core.kinematics`.  Each frame (:meth:`update`) runs these steps:

    1. the frame's own spectrum (:meth:`_spectrum`; kept for later frames);
    2. the static slant, from perspective once measured, else from the texture (:meth:`_static_slant`);
    3. every ``perspective_slant_every`` frames, four half-size sub-window spectra;
    4. the reference frame (:meth:`_reference`) and the match against it, the
       newer window enlarged by the predicted magnification (:meth:`_match`);
    5. the log range ratio from the match and the slant rate (:meth:`_log_range_ratio`);
    6. the perspective slant update (:meth:`_update_perspective`);
    7. looming by the constant-speed step, confidence, diagnostics.

    An invalid frame (untextured, noise, NaN, window outside the image, no
    match) clears the history: the next valid frame starts again and the one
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
        self._persp_every = self.config.perspective_slant_every
        if self._persp_every:
            try:
                config_grid(self.window_px // 2, self.config)
            except LoomingError:
                self._persp_every = 0
        self.reset()

    def reset(self) -> None:
        self._hist: deque[_Past] = deque(maxlen=self.config.history)
        self._looming: float = math.nan
        self._rotation_rate: float = math.nan
        self._slant_prev: SlantEstimate | None = None
        self._frames = 0
        k = self._persp_every
        # per frame, the perspective measurement or NaN: the last slant_frames measurements
        self._tan_xy: deque[tuple[float, float]] = deque(maxlen=max(1, self.config.slant_frames * max(k, 1)))
        self._persp_cache: tuple[float, float] | None = None

    # -- slant ---------------------------------------------------------------
    def _fused_slant(self, t_s: float, slant_rad: float, motion_slant_rad: float, rate: float | None) -> float:
        """Mean of the recent slants, each carried to ``t_s`` by the external rate when given.

        Uses the slants from motion (rotating surface, encoder rate given) when
        the current frame has one, else the slants from texture (eq. 17).
        """
        past = list(self._hist)[:-1][-(self.config.slant_frames - 1) :] if self.config.slant_frames > 1 else []
        use_motion = math.isfinite(motion_slant_rad)
        vals = [motion_slant_rad if use_motion else slant_rad]
        r = rate if rate is not None else 0.0
        for p in past:
            v = p.motion_slant_rad if use_motion else p.slant_rad
            if math.isfinite(v):
                vals.append(v + r * (t_s - p.t_s))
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

    def _update_perspective(self, ref: _Past, gray: np.ndarray, fixation_xy: tuple[float, float], log_scale: float) -> tuple[float, float]:
        """Measure the perspective slant against ``ref`` (when it kept sub-window spectra) and
        add it to the recent measurements; returns the measurement (NaN when none)."""
        txy = (math.nan, math.nan)
        if ref.sub_specs:
            txy = perspective_tan_slant(list(ref.sub_specs), gray, fixation_xy, self.window_px, self.config, log_scale, self.camera.focal_px)
        n_finite = sum(1 for q in self._tan_xy if math.isfinite(q[0]))
        self._tan_xy.append(txy)
        if math.isfinite(txy[0]) or n_finite != sum(1 for q in self._tan_xy if math.isfinite(q[0])):
            self._persp_cache = None  # the set of measurements changed
        return txy

    # -- matching ------------------------------------------------------------
    def _reference(self, t_s: float) -> _Past:
        """The oldest past frame whose predicted magnification to now stays within
        ``max_baseline_scale`` (the frame ``history`` back at ordinary speeds; a
        shorter baseline when the image expands or turns fast)."""
        cfg = self.config
        if not math.isfinite(self._looming):
            return self._hist[0]
        lim = math.log(cfg.max_baseline_scale)
        rot_lim = cfg.max_baseline_rotation_rad
        for cand in self._hist:  # oldest first
            x = t_s - cand.t_s
            grow = abs(math.log1p(max(self._looming * x, -0.9)))
            turn = abs(self._rotation_rate * x) if math.isfinite(self._rotation_rate) else 0.0
            if grow <= lim and turn <= rot_lim:
                return cand
        return self._hist[-1]

    def _match(self, ref: _Past, spec: LogPolarSpectrum, gray: np.ndarray, fixation_xy: tuple[float, float], x: float) -> SpectralMatch | None:
        """Match ``ref`` against this frame, the window enlarged by the predicted magnification
        over the baseline ``x`` (from the last looming, or a coarse search at the start of a run,
        then refined once).  None when the enlarged window leaves the image: the plain window
        would see a smaller surface patch than the reference and bias the scale low, so no
        estimate is better than a wrong one."""
        cfg, n = self.config, self.window_px
        wmax = spec.grid.dft / n - 1e-6
        rho0 = self._rotation_rate * x if math.isfinite(self._rotation_rate) else 0.0
        if math.isfinite(self._looming):
            guesses: list[float | None] = [1.0 + self._looming * x]
        else:  # no prediction yet: a coarse search over scale and rotation, then refine
            s0, rho0 = coarse_scale_rotation(ref.spec, spec, cfg.coarse_search_log_scale)
            guesses = [math.exp(s0), None]
        m: SpectralMatch | None = None
        for g in guesses:
            ms = math.exp(m.log_scale) if (g is None and m is not None) else float(g)  # type: ignore[arg-type]
            ms = min(max(ms, cfg.min_window_scale), wmax)
            spec_b = window_spectrum(gray, fixation_xy, n, cfg, ms, check=False) if abs(ms - 1.0) > 1e-3 else spec
            if not spec_b.valid:
                return None
            rho = rho0 if (g is not None or m is None) else m.rotation_rad
            m = match_spectra(ref.spec, spec_b, math.log(ms), rho, cfg.iterations, config=cfg)
            if not m.valid:
                break
        return m

    def _log_range_ratio(self, m: SpectralMatch, rate: float | None, x: float, tilt: float) -> _Range:
        """``ln(R_ref / R_now)``: the across-tilt strain (the D_min term of NOTES.md, free of the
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
        elif cfg.use_image_slant_rate and r > cfg.strain_noise and math.isfinite(tilt):
            d_tilt = abs((tilt - psi + math.pi / 2) % math.pi - math.pi / 2)
            ell = m.log_scale - r if d_tilt < math.pi / 4 else m.log_scale + r
        else:
            ell = m.log_scale
        return _Range(ell, motion_slant, tilt)

    def _confidence(self, m: SpectralMatch, spec: LogPolarSpectrum) -> float:
        """The match's correlation above ``min_match_corr``, scaled down at low contrast."""
        cfg = self.config
        conf_match = (m.corr - cfg.min_match_corr) / (1.0 - cfg.min_match_corr)
        return float(np.clip(conf_match, 0.0, 1.0) * min(1.0, spec.contrast / (cfg.confidence_contrast_factor * cfg.min_contrast)))

    # -- the stream ----------------------------------------------------------
    def update(self, gray: np.ndarray, t_s: float, fixation_xy: tuple[float, float], slant_rate_rad_s: float | None) -> LoomingEstimate:
        cfg, n = self.config, self.window_px
        # 1. the frame's own spectrum
        spec = window_spectrum(gray, fixation_xy, n, cfg)
        if not spec.valid:
            self.reset()
            return LoomingEstimate.invalid(t_s, spec.reason, self.name, extras={"contrast": spec.contrast})
        rate = None if slant_rate_rad_s is None else float(slant_rate_rad_s)
        # 2. static slant
        slant_static, tilt, tex_slant = self._static_slant(spec)
        slant = self._fused_slant(t_s, slant_static, math.nan, rate)
        extras: dict[str, Any] = {"contrast": spec.contrast, "fine_ratio": spec.fine_ratio, "slant_texture_rad": tex_slant}
        # 3. sub-window spectra for the perspective slant, every few frames
        k_frame = self._frames
        self._frames += 1
        every = self._persp_every
        subs = tuple(sub_window_spectra(gray, fixation_xy, n, cfg)) if every and k_frame % every == 0 else ()
        if not self._hist:
            self._hist.append(_Past(t_s, spec, slant_static, tilt, rate, sub_specs=subs))
            return LoomingEstimate.invalid(t_s, "need a second frame", self.name, slant_rad=slant, tilt_rad=tilt, density=1.0, extras=extras)
        # 4. match against the reference frame
        ref = self._reference(t_s)
        x = t_s - ref.t_s
        m = self._match(ref, spec, gray, fixation_xy, x)
        self._hist.append(_Past(t_s, spec, slant_static, tilt, rate, sub_specs=subs))
        if m is None:
            return LoomingEstimate.invalid(
                t_s, "the window enlarged by the expected magnification leaves the image (fixation too near the border)",
                self.name, slant_rad=slant, tilt_rad=tilt, extras=extras,
            )
        if not m.valid or m.corr < cfg.min_match_corr:
            reason = m.reason if not m.valid else f"frames do not match (spectral correlation {m.corr:.2f} < {cfg.min_match_corr})"
            self._looming = math.nan
            self._rotation_rate = math.nan
            while len(self._hist) > 1:
                self._hist.popleft()
            return LoomingEstimate.invalid(t_s, reason, self.name, slant_rad=slant, tilt_rad=tilt, extras=extras)
        # 5. log range ratio over the baseline
        rr = self._log_range_ratio(m, rate, x, tilt)
        tilt = rr.tilt_rad
        # 6. perspective slant
        txy = (math.nan, math.nan)
        if every and not math.isfinite(rr.motion_slant_rad):
            txy = self._update_perspective(ref, gray, fixation_xy, m.log_scale)
            p_slant, p_tilt = self._perspective_slant()
            if math.isfinite(p_slant):
                slant_static, tilt = p_slant, p_tilt
                extras["tan_slant_xy"] = (math.tan(p_slant) * math.cos(p_tilt), math.tan(p_slant) * math.sin(p_tilt))
        if math.isfinite(self._perspective_slant()[0]) and not math.isfinite(rr.motion_slant_rad):
            slant = slant_static
        else:
            slant = self._fused_slant(t_s, slant_static, rr.motion_slant_rad, rate)
        # 7. looming at constant closing speed, confidence, diagnostics
        log_range = ref.log_range + rr.ell
        log_mean_scale = ref.log_mean_scale + m.log_scale
        self._hist[-1] = _Past(t_s, spec, slant_static, tilt, rate, rr.motion_slant_rad, subs, txy, log_range, log_mean_scale)
        L = looming_from_log_scale(rr.ell, x)
        self._looming = L
        self._rotation_rate = m.rotation_rad / x
        extras.update({
            "strain_pq": (round(m.strain_p, 5), round(m.strain_q, 5)), "log_scale": round(m.log_scale, 5), "corr": m.corr,
            "baseline_s": x, "log_range_ratio": rr.ell, "rotation_rad": m.rotation_rad, "range_ratio": math.exp(-log_range),
        })
        return LoomingEstimate(
            t_s=t_s, looming_per_s=L, slant_rad=slant, tilt_rad=tilt, valid=True, confidence=self._confidence(m, spec),
            density=math.exp(-log_mean_scale), method=self.name, extras=extras,
        )
