"""Knobs of the robust method, in one frozen dataclass."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..core.options import config_from_options
from ..core.results import LoomingError
from ..core.validate import check_ranges, short_repr

__all__ = ["RobustConfig"]


@dataclass(frozen=True)
class RobustConfig:
    """Knobs of the robust method (defaults are the ones the benchmarks use).

    Attributes
    ----------
    min_wavelength_px : float
        Finest wavelength used (px).  Finer scales are fixed by the camera's
        blur and the pixel grid; 4 px keeps the pixel's box blur below 20 %.
    max_wavelength_frac : float
        Coarsest wavelength as a fraction of the window side (0.1: a 200 px
        window uses wavelengths up to 20 px).  Coarser scales span only a few
        DFT cells, where the fixed window's own spectral spread pins the
        shift toward 0 (with 0.25 the shifts came out 5-10 % short).
    n_log_radius : int
        Log-polar samples along ``u = ln(frequency)`` over the band.
    n_orient : int
        Directions over ``[0, pi)``.
    dft_pad : float
        DFT side as a multiple of the window side (> 1 leaves room for a
        window enlarged by the expected magnification).
    keyframe_log_scale : float
        The newest keyframe is renewed (the current frame becomes one) once the
        log magnification since it would pass this at the next frame: the
        baseline adapts to the evidence, a few frames at 10 Hz on a car closing
        in, many at 30 Hz on a slow hand-held approach, none while standing still.
        This one for the spectrum alone, whose error hardly grows with the
        baseline (a long one: ln 1.16, eight frames of the paper's 1 Hz approach
        at 1000 mm) ...
    direct_keyframe_log_scale : float
        ... and this one where the direct refinement runs (windows below
        ``direct_below_px``), whose error grows with the baseline as the view of a
        real object changes (3 %: 10 frames of a hand-held approach at 0.1/s and
        30 Hz, 2 to 4 frames of KITTI's car).
    max_keyframes : int
        Every frame is matched against each of the last this many keyframes
        (baselines from one to about two keyframe spacings), and the matches are
        fused by the temporal filter (:mod:`looming.core.temporal`).
    max_baseline_scale, max_baseline_rotation_rad : float
        A keyframe is renewed (or an older one given up) when the predicted
        magnification (or image rotation) from it would exceed these: large
        steps and fast roll keep the two spectra within the matcher's reach.
    iterations : int
        Gauss-Newton iterations per match.
    min_contrast : float
        Minimum RMS contrast in the band, relative to the mean brightness,
        for the window to count as textured.
    max_fine_ratio : float
        A window whose mean spectral power per DFT cell at wavelengths finer
        than ``min_wavelength_px`` exceeds this multiple of the band's is taken
        as pixel noise (white noise: 1; the suite's textures: below 0.15).
    blur_sigma_px : float
        Known Gaussian blur of the camera (px, standard deviation), divided out
        of the spectrum.  A blur fixed in the image pulls the measured shift
        toward zero (1.5 px of unmodelled blur: 12-16 % low); 0 assumes only
        the pixel's own box blur, which the 4 px band limit keeps small.
    min_match_corr : float
        Minimum correlation between the matched log-spectra of two frames.
    use_image_slant_rate : bool
        Without an external slant rate, take ``dtheta/dt`` from the image
        (across-tilt strain) when the image gives evidence of turning
        (``slant_rate_evidence``); False takes ``dtheta/dt = 0`` always.
    slant_rate_evidence : float
        The image's slant rate enters eq. (13) only when the mean anisotropic
        strain rate of the last ``slant_rate_frames`` matches is this many
        standard errors from zero (a surface that really turns strains the
        texture the same way frame after frame; noise does not).  Without the
        test the strain's noise goes straight into the looming (on real
        footage it doubled the error).
    slant_rate_frames : int
        Matches over which that evidence is gathered.
    slant_frames : int
        Number of recent slant estimates averaged (each carried forward by the
        encoder's rate when given) for the reported slant; with the
        perspective slant, the number of its recent measurements whose median
        is reported.
    strain_noise : float
        Anisotropic strain (``hypot(p, q)``, log units over the baseline)
        below which the surface is taken as not turning when no external
        slant rate is given.
    perspective_slant_every : int
        Every this many frames, measure the slant of a translating surface
        from the gradient of the magnification across the window
        (:func:`perspective_tan_slant`; needs only a homogeneous texture, not
        an isotropic one) and report the median of the recent measurements
        instead of the slant from the texture's anisotropy.  Each measurement
        costs 8 half-size spectra and 4 matches (about 1.5 frames' worth);
        0 turns it off.
    min_motion_slant_change_rad : float
        With an external slant rate, the slant is measured from motion (the
        anisotropic strain against the known slant change, independent of
        the texture's isotropy) when the slant changes by at least this much
        over the baseline; otherwise from the texture.
    fit_blur : bool
        Fit a change of blur between the two frames beside the scale (a
        Gaussian-like, anisotropic MTF difference; :func:`looming.robust.match.match_spectra`):
        motion blur and defocus that vary from frame to frame no longer read as
        a change of scale.
    renew_below_corr : float
        The keyframe is also renewed when a match's spectral correlation falls
        below this (0: never for that reason).
    blur_cut : float
        When the fitted change of blur lowers (or raises) the log power at the
        band's finest frequency by more than this between the two frames (a
        motion-blurred or defocused frame), the match is done again without the
        band's finest part: only wavelengths from ``blurred_min_wavelength_frac``
        of the window up (when that leaves a usable band).  On the hand-held bench
        condition this took the error from 4.7 % to 1.6 %, with no effect where
        the blur does not change (fitted change below 0.05 on the standard
        frames, about 0.2 where the texture itself changes).
    blurred_min_wavelength_frac : float
        See ``blur_cut``: N/33, wavelengths from 6 px in a 200 px window.
    spectral_outlier_sigma : float
        In the spectral fit, log-spectrum samples whose residual exceeds this many
        robust standard deviations are down-weighted (Huber); 0 is plain least squares.
    consensus_offset : float
        Windows smaller than ``consensus_below_px`` are matched together with
        four diagonal neighbours offset by this fraction of the window, and
        the median of the five log scales is taken: one part of a small window
        filled by background or a reflection then cannot pull the estimate.
    consensus_below_px : int
        Window size below which the consensus windows are used (they cost four
        more matches; in a large window the background weighs less).
    min_turning_slant_rad : float
        The image's slant rate is used only on surfaces slanted at least this
        much (``_turning_evidence``).
    turning_axis_tolerance_rad : float
        ... and only when the strain's principal axis lies within this of the
        tilt or across it (a turn strains the texture along its tilt).
    max_slant_rad : float
        Every slant the method reports is clipped to ``[0, max_slant_rad]``
        (83 degrees: beyond it ``tan(theta)`` turns noise into nonsense).
    min_window_scale : float
        The window enlarged by the predicted magnification is never shrunk
        below this fraction of its side (a receding surface).
    coarse_search_log_scale : float
        The first pair of a run is registered by an exhaustive search over
        ``|ln m| <= coarse_search_log_scale`` and every rotation before refining.
    max_scale_divergence : float
        A Gauss-Newton match whose log scale moves further than this from its
        start is taken as diverged (invalid).
    min_spectral_overlap : float
        A match needs at least this share of the band of b to fall on a's grid.
    perspective_min_log_scale : float
        The perspective slant is measured only once the window's log
        magnification since the reference reaches this (below it the gradient
        of the magnification is noise).
    confidence_contrast_factor : float
        Confidence falls linearly below ``confidence_contrast_factor *
        min_contrast``.
    direct_below_px : int
        The direct refinement runs for windows smaller than this: every window
        but the 200 px default (on KITTI's lead car the refinement took the error
        from 14.8 to 7.0 % at 64 px and from 22.5 to 11.9 % at 128 px with the
        true track).  At 200 px the spectrum alone is accurate on the rendered
        suite, and the refinement would follow a background that fills most of
        the window (the bench's small target: 12-39 % low with it, 1-14 %
        without); ``direct_below_px=256`` turns it on there (the rendered
        suite's translation rows 0.0-0.5 % instead of 0.4-1.5 %).
    direct_refine : bool
        Refine each match's log scale by a photometric affine alignment of the
        keyframe's window onto the frame, started from the spectral match
        (:mod:`looming.robust.direct`); the spectral value stands where the
        alignment does not agree.
    direct_max_px : int
        Windows larger than this are aligned on a pyramid level of at most this side.
    direct_iterations : int
        Gauss-Newton iterations of the alignment at most.
    direct_blur_px : float
        Gaussian blur (px, at the alignment's level) of both images before aligning.
    direct_tukey : float
        From the third iteration on, pixels whose residual exceeds this many robust
        standard deviations get no weight (Tukey's biweight): a part of the window
        that moves otherwise drops out.
    direct_min_corr : float
        The alignment is used only if its final Hann-weighted correlation reaches this ...
    direct_max_change : float
        ... and its log scale lies within this of the spectral one ...
    direct_min_kept : float
        ... and its robust weights keep at least this share of the window's
        structure (Hann weight times squared gradient): a fit that drops most of
        it (a few dots the weights reject) says nothing.
    direct_max_pixels : int
        The alignment uses at most this many pixels of the window, those with the
        most information (Hann weight times squared gradient): above 64 px the
        cost then stays about that of a 64 px window.
    direct_tolerance : float
        The alignment stops when no affine entry changes by more than this.
    direct_huber_iterations : int
        Iterations with Huber weights before Tukey's (the fit first settles from the spectral start).
    off_axis_correction : bool
        When the fixation point is off the principal point (a window cut where a
        tracked point is, with no virtual rotation), its move there magnifies
        the window by itself: the part of the move that the camera's rotation
        makes by ``1.5 ln(sec theta' / sec theta_key)`` (the image of a solid
        angle grows as ``sec^3 theta`` with the ray's angle ``theta`` from the
        optical axis; exact), the part its translation makes by ``ln(sec
        theta_now / sec theta')`` (a surface facing the optical axis, a car's
        rear or a wall ahead, magnifies as its depth, not its range).  Without a
        gyro the whole move counts as translation; on KITTI's lead car (a
        translating camera) the rotation's 1.5 read point 3 at 15-17 % against 7
        % uncorrected and 15 % with 1.0, on the hand-held clips 1.5 and 1.0 read
        alike (46-47 % on clip a).  What remains is the change of the surface's
        foreshortening, which the stated uncertainty bounds.  Exactly 0 at the
        principal point.
    process_noise, steady_process_noise, switch_rate_per_s : float
        The temporal filter's two models (:class:`looming.core.temporal.FilterConfig`):
        the random walk of the looming beyond constant closing speed (1/s^1.5)
        of a manoeuvring and of a steady motion, and how often the motion
        switches between them (per s).
    direct_noise, spectral_noise : float
        Standard deviation of one log range ratio measured by the direct
        refinement, or by the spectrum alone, for the filter.
    max_valid_std_per_s, max_valid_rel_std : float
        No estimate is given until the filter's standard error of the looming
        is below the larger of this (1/s) and ``max_valid_rel_std`` times the
        looming: no start-up transient (the first frames of a run at 30 Hz say
        little: a rendered zoom read 34 % high at its second frame).
    adaptive_noise_memory_s : float
        Time constant (s) of the running mean of each measurement stream's squared
        normalised innovation (the direct refinement's, the spectrum's); a stream
        whose mean stays above 1 has its sigma inflated by its square root; 0: not.
    foreshortening_memory_s : float
        Learn the change of foreshortening from the run (:meth:`RobustMethod._foreshortening`)
        with this time constant (s); 0: not.
    fuse_spectral : bool
        Where the direct refinement is used, the spectrum's own log scale of the
        same pair is fused too (with ``spectral_noise``): its errors come from
        the texture's statistics, not the pixels' alignment.
    fuse_keypoints : bool
        Each pair is also measured by its keyframe's SIFT keypoints tracked
        into the frame (pyramidal Lucas-Kanade, kept where the track back
        returns within 0.5 px; the inliers of a RANSAC similarity; the median
        ratio of their pairs' distances: :func:`looming.core.keypoints.tracked_scale`),
        fused with ``keypoint_noise`` where the keyframe has corners enough
        and enough of them track (``KeypointConfig.min_matches``): errors of
        a few persistent corners, not of the whole window's texture or pixels.
        Each such reading carries the pair's own corrections: the off-axis move
        and, with an encoder's slant rate, the strain term of the turning
        surface; where the image's own evidence of turning corrected the
        pair's reading, the keypoints' mean scale (biased as the uncorrected
        reading is) stays out.
    keypoint_noise : float
        ... its standard deviation (of ``ln m``): at least this, more where the
        pairs' ratios spread more (:class:`looming.core.keypoints.KeypointScale`).
    keypoint_below_px : int
        ... for windows smaller than this only.  A larger window sees enough
        texels for the spectrum and the alignment, and a magnification that
        varies over it with the depth of a slanted surface: the median of the
        RANSAC inliers' ratios then reads a part of it (the suite's 45 deg
        approach at 200 px: 16 % against 5 % per frame).
    gyro_min_translation_px : float
        With a gyro, the scale is read across the image direction of the
        camera's translation (the point's image motion less the rotation's)
        only where that displacement is at least this long.
    gyro_noise : float
        ... and it weighs against the mean scale as ``r^2 / (r^2 + gyro_noise^2)``,
        ``r`` the pair's anisotropic strain (the most the change of
        foreshortening can bias the mean): the mean where it cannot be biased
        much, the readout across the translation where it can.
    ambiguity_memory_s : float
        Time constant (s) of the running mean of the anisotropic strain rate
        whose half bounds what the change of the surface's foreshortening can do
        to the mean magnification (Cipolla and Blake 1992); it is added to the
        stated uncertainty unless a gyro resolves it.
    """

    min_wavelength_px: float = 4.0
    max_wavelength_frac: float = 0.1
    n_log_radius: int = 32
    n_orient: int = 32
    dft_pad: float = 1.28
    keyframe_log_scale: float = 0.15
    direct_keyframe_log_scale: float = 0.03
    max_keyframes: int = 3
    max_baseline_scale: float = 1.3
    max_baseline_rotation_rad: float = 0.2
    iterations: int = 2
    min_contrast: float = 0.01
    max_fine_ratio: float = 0.5
    blur_sigma_px: float = 0.0
    min_match_corr: float = 0.3
    use_image_slant_rate: bool = True
    slant_rate_evidence: float = 5.0
    slant_rate_frames: int = 6
    slant_frames: int = 5
    strain_noise: float = 0.002
    perspective_slant_every: int = 4
    min_motion_slant_change_rad: float = 0.03
    max_slant_rad: float = 1.45
    fit_blur: bool = True
    spectral_outlier_sigma: float = 2.0
    blur_cut: float = 1.0
    renew_below_corr: float = 0.9
    blurred_min_wavelength_frac: float = 0.03
    consensus_offset: float = 0.2
    consensus_below_px: int = 80
    min_turning_slant_rad: float = 0.26
    turning_axis_tolerance_rad: float = 0.35
    min_window_scale: float = 0.6
    coarse_search_log_scale: float = 0.8
    max_scale_divergence: float = 1.2
    min_spectral_overlap: float = 0.3
    perspective_min_log_scale: float = 0.02
    confidence_contrast_factor: float = 5.0
    direct_refine: bool = True
    direct_below_px: int = 200
    direct_max_px: int = 128
    direct_iterations: int = 5
    direct_tolerance: float = 1e-4
    direct_blur_px: float = 0.5
    direct_tukey: float = 3.0
    direct_min_corr: float = 0.8
    direct_max_change: float = 0.1
    direct_min_kept: float = 0.3
    direct_max_pixels: int = 4096
    direct_huber_iterations: int = 2
    off_axis_correction: bool = True
    process_noise: float = 0.05
    steady_process_noise: float = 0.001
    switch_rate_per_s: float = 0.2
    direct_noise: float = 0.003
    spectral_noise: float = 0.01
    max_valid_std_per_s: float = 0.03
    max_valid_rel_std: float = 0.5
    ambiguity_memory_s: float = 0.3
    fuse_spectral: bool = True
    foreshortening_memory_s: float = 0.0
    adaptive_noise_memory_s: float = 0.0
    gyro_min_translation_px: float = 0.75
    gyro_noise: float = 0.01
    fuse_keypoints: bool = True
    keypoint_noise: float = 0.003
    keypoint_below_px: int = 128

    def __post_init__(self) -> None:
        # Every float field's type and finite range first (a tuple, a string or inf is refused in one line);
        # the finer conditions below then compare plain numbers.
        check_ranges(self, {
            "min_wavelength_px": (2.0, 1e4), "max_wavelength_frac": (0.0, 0.5), "dft_pad": (1.0, 2.0), "max_baseline_scale": (1.0, 100.0),
            "max_baseline_rotation_rad": (0.0, 2 * math.pi), "slant_rate_evidence": (0.0, 1e6), "max_slant_rad": (0.0, math.pi / 2),
            "blur_sigma_px": (0.0, 1e3), "consensus_offset": (0.0, 0.5), "min_turning_slant_rad": (0.0, math.pi / 2),
            "turning_axis_tolerance_rad": (0.0, math.pi), "min_window_scale": (0.5, 1.0), "coarse_search_log_scale": (0.0, 5.0),
            "max_scale_divergence": (0.0, 10.0), "min_spectral_overlap": (0.0, 1.0), "perspective_min_log_scale": (0.0, 10.0),
            "confidence_contrast_factor": (0.0, 1e6), "blurred_min_wavelength_frac": (0.0, 0.5), "direct_tolerance": (0.0, 1.0),
        })
        check_ranges(self, {
            "n_log_radius": (8, 256), "n_orient": (8, 256), "max_keyframes": (1, 8), "keyframe_log_scale": (1e-4, 1.0), "direct_keyframe_log_scale": (1e-4, 1.0), "iterations": (1, 50), "slant_frames": (1, 1000),
            "perspective_slant_every": (0, 1000), "slant_rate_frames": (2, 1000), "consensus_below_px": (0, 100000),
            "min_contrast": (0.0, 1.0), "max_fine_ratio": (0.0, 1e3), "min_match_corr": (-1.0, 1.0), "strain_noise": (0.0, 10.0),
            "min_motion_slant_change_rad": (0.0, 1.5), "renew_below_corr": (-1.0, 1.0),
            "blur_cut": (0.0, 1e3), "spectral_outlier_sigma": (0.0, 100.0),
            "direct_max_px": (8, 100000), "direct_iterations": (1, 100), "direct_blur_px": (0.0, 20.0), "direct_tukey": (1.0, 100.0),
            "direct_min_corr": (-1.0, 1.0), "direct_max_change": (0.0, 10.0), "direct_min_kept": (0.0, 1.0), "direct_max_pixels": (64, 10**7),
            "direct_below_px": (0, 100000), "direct_huber_iterations": (0, 100),
            "process_noise": (1e-4, 100.0), "steady_process_noise": (0.0, 100.0), "switch_rate_per_s": (0.0, 1e3), "direct_noise": (1e-6, 1.0), "spectral_noise": (1e-6, 1.0), "max_valid_std_per_s": (1e-4, 1e3), "max_valid_rel_std": (0.0, 1e3),
            "ambiguity_memory_s": (0.0, 1e3), "gyro_min_translation_px": (0.0, 1e4), "foreshortening_memory_s": (0.0, 1e4), "adaptive_noise_memory_s": (0.0, 1e4), "gyro_noise": (1e-6, 1.0), "keypoint_noise": (1e-6, 1.0), "keypoint_below_px": (0, 100000),
        })
        for name in ("direct_refine", "off_axis_correction", "use_image_slant_rate", "fit_blur", "fuse_spectral", "fuse_keypoints"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise LoomingError(f"{name} must be True or False, got {short_repr(getattr(self, name))}")
        tol = self.direct_tolerance
        if isinstance(tol, (bool, np.bool_)) or not isinstance(tol, (int, float, np.number)) or not (0.0 < float(tol) <= 1.0):
            raise LoomingError(f"direct_tolerance must be a number in (0, 1], got {tol!r}")
        if self.direct_huber_iterations > self.direct_iterations:
            raise LoomingError(f"direct_huber_iterations must be <= direct_iterations ({self.direct_iterations}), got {self.direct_huber_iterations!r}")
        if not (np.isfinite(self.min_wavelength_px) and self.min_wavelength_px >= 2.0):
            raise LoomingError(f"min_wavelength_px must be >= 2, got {self.min_wavelength_px!r}")
        if not (0.0 <= self.blurred_min_wavelength_frac < self.max_wavelength_frac):
            raise LoomingError(f"blurred_min_wavelength_frac must be in [0, max_wavelength_frac), got {self.blurred_min_wavelength_frac!r}")
        if not (0.0 < self.max_wavelength_frac <= 0.5):
            raise LoomingError(f"max_wavelength_frac must be in (0, 0.5], got {self.max_wavelength_frac!r}")
        for name, lo in (("n_log_radius", 8), ("n_orient", 8), ("max_keyframes", 1), ("iterations", 1), ("slant_frames", 1), ("perspective_slant_every", 0), ("slant_rate_frames", 2), ("direct_max_px", 8), ("direct_iterations", 1),
                         ("direct_below_px", 0), ("keypoint_below_px", 0), ("direct_max_pixels", 64), ("direct_huber_iterations", 0)):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < lo:
                raise LoomingError(f"{name} must be an integer >= {lo}, got {v!r}")
        if self.n_orient % 4:
            raise LoomingError(f"n_orient must be a multiple of 4, got {self.n_orient!r}")
        if self.n_orient * self.n_log_radius >= 32767:  # the grid is sampled by cv2.remap, whose rows hold fewer than 32767 samples
            raise LoomingError(f"n_orient x n_log_radius must be below 32767 (OpenCV's remap samples the log-polar grid in one row), "
                               f"got {self.n_orient} x {self.n_log_radius} = {self.n_orient * self.n_log_radius}")
        if not (np.isfinite(self.blur_sigma_px) and self.blur_sigma_px >= 0):
            raise LoomingError(f"blur_sigma_px must be >= 0, got {self.blur_sigma_px!r}")
        if not (np.isfinite(self.max_baseline_scale) and self.max_baseline_scale > 1.0):
            raise LoomingError(f"max_baseline_scale must be > 1, got {self.max_baseline_scale!r}")
        if not (np.isfinite(self.max_baseline_rotation_rad) and self.max_baseline_rotation_rad > 0):
            raise LoomingError(f"max_baseline_rotation_rad must be > 0, got {self.max_baseline_rotation_rad!r}")
        if not self.slant_rate_evidence >= 0:
            raise LoomingError(f"slant_rate_evidence must be >= 0, got {self.slant_rate_evidence!r}")
        if not (0.0 < self.max_slant_rad < math.pi / 2):
            raise LoomingError(f"max_slant_rad must be in (0, pi/2), got {self.max_slant_rad!r}")
        if not (0.0 <= self.consensus_offset <= 0.5):
            raise LoomingError(f"consensus_offset must be in [0, 0.5], got {self.consensus_offset!r}")
        if not (0.0 <= self.min_turning_slant_rad < math.pi / 2):
            raise LoomingError(f"min_turning_slant_rad must be in [0, pi/2), got {self.min_turning_slant_rad!r}")
        if not (0.5 <= self.min_window_scale <= 1.0):
            raise LoomingError(f"min_window_scale must be in [0.5, 1], got {self.min_window_scale!r}")
        for name in ("coarse_search_log_scale", "max_scale_divergence", "perspective_min_log_scale", "confidence_contrast_factor"):
            if not getattr(self, name) > 0:
                raise LoomingError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not (0.0 < self.min_spectral_overlap <= 1.0):
            raise LoomingError(f"min_spectral_overlap must be in (0, 1], got {self.min_spectral_overlap!r}")
        if not (1.0 <= self.dft_pad <= 2.0):
            raise LoomingError(f"dft_pad must be in [1, 2], got {self.dft_pad!r}")
        for f in fields(self):  # NumPy integers (np.uint8(255)) as plain ints: deque's maxlen, range() and the grid take no other
            if f.type == "int" and not isinstance(getattr(self, f.name), int):
                object.__setattr__(self, f.name, int(getattr(self, f.name)))

    @staticmethod
    def from_options(options: dict[str, Any]) -> "RobustConfig":
        """The config from keyword options (:func:`looming.core.options.config_from_options`)."""
        return config_from_options(RobustConfig, "robust", None, options)
