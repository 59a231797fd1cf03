"""Robust looming from the texture's spectrum over scales and directions (``method="robust"``).

The paper counts thresholded Sobel primitives in a window.  On real,
multi-scale surfaces the count stops following the ``R^2`` law of eq. (11):
as the camera approaches, finer subtexture crosses the fixed threshold
(``NOTES.md``; the paper names these "subtextures" as its main error source).
This module measures the texture density at *every* scale and direction at
once and never thresholds.

Density across scales and directions
------------------------------------
The window ``I`` (side ``N`` px) around the fixation point is weighted by a
Hann window ``w`` (so that texels entering or leaving it fade in and out
instead of jumping) after subtracting its weighted mean, and its power
spectrum ``P(omega) = |F[w (I - mean)]|^2`` is sampled on a log-polar grid
``Q(u, phi) = ln P(e^u, phi)``: ``e^u`` is the spatial frequency in cycles per
window, ``phi`` the direction of the wave vector in the image.  ``P`` in the
band ``[e^u, e^{u+du}]`` and direction ``[phi, phi+dphi]`` is the energy of
the texture at that scale and orientation, the same quantity as a
``sigma^2``-normalised directional gradient energy at ``sigma ~ N/(2 pi e^u)``
summed over a ``du``-wide octave band, but computed for all scales by one FFT.

Only the band of wavelengths ``[min_wavelength_px, max_wavelength_frac * N]``
(4 px to N/10) is used: finer scales are fixed in the image by the camera's
blur and the pixel grid (they do not move when the surface does; a known
extra blur moves the fine limit out and is divided out, ``blur_sigma_px``),
coarser ones span only a few DFT cells, where the fixed window's own spectral
spread pins the shift toward zero.

Why the spectrum shifts by the log of the range ratio
-----------------------------------------------------
If frame ``b`` is frame ``a`` magnified by ``m`` about the fixation point
(``b(x) = a(x/m)``), its spectrum is ``P_b(omega) = m^2 P_a(m omega)``, i.e.

.. math:: Q_b(u, \\phi) = Q_a(u + \\ln m, \\phi) + c

a pure shift along ``u`` by ``ln m = ln(R_a / R_b)`` for a fronto-parallel
surface, whatever the texture's scales are: every scale moves by the same
amount, so subtexture that appears is simply more of the spectrum entering the
band at its fine end.  ``c`` absorbs a change in brightness gain; an offset only
changes the (removed) mean; a shift of the window moves the phase, not ``P``;
a roll of the camera about its optical axis shifts ``Q`` along ``phi``.

A window fixed in the image sees a smaller surface patch in ``b``, and that
difference alone pulled the fitted shift 4-6 % short per 20 mm step.  So the
window of the later frame is *enlarged* by the predicted magnification
(Hann side ``m N``, centred on the fixation point to the sub-pixel, DFT
zero-padded to 1.28 N): both windows then weight the same surface patch and
the relation above holds exactly; the prediction may be 30 % off without
changing the result.  The two spectra stay strongly correlated, so their fine
structure (not only the smooth mean profile, which is nearly featureless on
fractal textures such as sand or gravel) fixes the shift.

A general local affine change ``x_b = (I + E) x_a`` with ``E = s0 I + [[p, q],
[q, -p]]`` plus a small rotation ``rho`` moves the log-polar spectrum, to first
order in ``p, q, rho``, as

.. math::
    Q_b(u, \\phi) = Q_a\\big(u + s_0 + p\\cos 2\\phi + q \\sin 2\\phi,\\;
                           \\phi - \\rho - p \\sin 2\\phi + q \\cos 2\\phi\\big) + c

and :func:`match_spectra` fits ``(s0, p, q, rho, c)`` by Gauss-Newton.  The
directional log-magnification ``s(phi) = s0 + p cos 2phi + q sin 2phi`` is the
ellipse of directional densities of ``NOTES.md`` (in its log, linearised
form) for the *change* between two frames.

Slant and tilt
--------------
*From the texture* (:func:`spectral_slant`, one frame): under the local
affine model an isotropic surface texture seen at slant ``theta`` is
compressed by ``cos(theta)`` along the tilt, so the radial log-spectrum along
each direction is one profile shifted by ``ln|B e_phi|``; the shifts over 32
directions are fitted by the ellipse ``|B e_phi|^2 = a + b cos 2phi + c sin
2phi`` (eqs. 15-17 over all directions, ``NOTES.md``).  This assumes an
isotropic texture; several Brodatz plates are not (D4 reads 53 deg when
fronto-parallel).

*From perspective* (:func:`perspective_tan_slant`, every
``perspective_slant_every`` frames, the default): the magnification since the
reference frame is larger on the near side of a slanted plane,
``s0(x) = eps (1 - 1.5 x tan(theta) / f)``; four half-size sub-windows give
its gradient, hence ``tan(theta)`` and the tilt.  Needs only a homogeneous
texture.

*From motion* (a turning surface with the encoder's rate): the anisotropic
strain ``r = hypot(p, q)`` over a baseline in which the slant turns by
``delta`` is ``|ln(cos theta_now / cos theta_ref)| / 2 ~ tan(theta) |delta| / 2``,
so ``theta = atan(2 r / |delta|) + delta / 2``, with the tilt along the
strain's principal axis.

Looming
-------
With ``A = (f/R) diag(cos theta, 1)`` in tilt-aligned axes, the linear
magnification is ``f/R`` across the tilt and ``f cos(theta)/R`` along it, so
the across-tilt strain is the log range ratio ``ell = ln(R_ref / R_now)``
(the slant-independent ``D_min`` term of ``NOTES.md``), and the mean ``s0``
(half the log area magnification) is ``ell + 1/2 ln(cos theta_now / cos
theta_ref)``: differentiated, the corrected eq. (13),
``L = -1/2 dln(gamma)/dt + 1/2 tan(theta) dtheta/dt``.  With an external slant
rate (gyro/encoder) the sign of the slant change is known and
``ell = s0 + sign(rate) r`` (no slant value needed, so anisotropic textures do
not hurt); with a zero rate ``ell = s0``.  Without one, the image decides:
``ell = s0 -+ r`` by which principal axis lies nearer the texture's tilt when
``r`` exceeds ``strain_noise``, else ``s0``.

Temporal fusion (causal)
------------------------
Each new frame is matched against the frame ``history`` frames back (4 by
default; fewer at the start), giving ``ell = ln(R_ref/R_k)`` over the baseline
``x = t_k - t_ref``.  For a constant closing speed ``R_ref = R_k + v x``
exactly, so

.. math:: e^{\\ell} - 1 = L_k \\, x

gives the *instantaneous* looming at the newest frame with no lag for
constant speed (a fit of ``ln R`` against time would lag half its span,
about 2.5 % per frame at 400 mm in 20 mm steps).  If the speed changes, the
estimate is the mean closing speed over the baseline divided by the newest
range: a delay of ``history / 2`` = 2 frames in the speed.
(:func:`looming_from_log_range_ratios` takes several baselines at once.)

References
----------
.. [1] The paper, eqs. (1), (11)-(17) (as corrected in ``NOTES.md``).
.. [2] B. S. Reddy, B. N. Chatterji, "An FFT-based technique for translation,
   rotation, and scale-invariant image registration", IEEE TIP 5(8), 1996
   (log-polar magnitude spectra).
.. [3] T. Lindeberg, J. Garding, "Shape-adapted smoothing in estimation of 3-D
   shape cues from affine deformations of local 2-D brightness structure",
   Image and Vision Computing 15, 1997 (slant and tilt from affine texture
   distortion, and its isotropy assumption).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, fields
from functools import lru_cache
from typing import Any

import cv2
import numpy as np

from .geometry import Camera
from .image import to_gray_float, window_bounds
from .types import LoomingError, LoomingEstimate, ScaleEstimate

__all__ = [
    "RobustConfig",
    "LogPolarSpectrum",
    "SpectralMatch",
    "SpectralSlant",
    "window_spectrum",
    "spectral_slant",
    "match_spectra",
    "looming_from_log_range_ratios",
    "relative_scale",
    "RobustMethod",
]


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
    history : int
        Baseline in frames: each new frame is matched against the frame this
        many frames back (temporal fusion, module docstring; no lag at
        constant speed, 2 frames' delay in a changing speed for 4).
    max_baseline_scale, max_baseline_rotation_rad : float
        The baseline shrinks below ``history`` frames when the predicted
        magnification (or image rotation) over it would exceed these: large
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
        (across-tilt strain); False takes ``dtheta/dt = 0``.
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
    """

    min_wavelength_px: float = 4.0
    max_wavelength_frac: float = 0.1
    n_log_radius: int = 32
    n_orient: int = 32
    dft_pad: float = 1.28
    history: int = 4
    max_baseline_scale: float = 1.3
    max_baseline_rotation_rad: float = 0.2
    iterations: int = 2
    min_contrast: float = 0.01
    max_fine_ratio: float = 0.5
    blur_sigma_px: float = 0.0
    min_match_corr: float = 0.3
    use_image_slant_rate: bool = True
    slant_frames: int = 5
    strain_noise: float = 0.002
    perspective_slant_every: int = 4
    min_motion_slant_change_rad: float = 0.03

    def __post_init__(self) -> None:
        if not (np.isfinite(self.min_wavelength_px) and self.min_wavelength_px >= 2.0):
            raise LoomingError(f"min_wavelength_px must be >= 2, got {self.min_wavelength_px!r}")
        if not (0.0 < self.max_wavelength_frac <= 0.5):
            raise LoomingError(f"max_wavelength_frac must be in (0, 0.5], got {self.max_wavelength_frac!r}")
        for name, lo in (("n_log_radius", 8), ("n_orient", 8), ("history", 1), ("iterations", 1), ("slant_frames", 1), ("perspective_slant_every", 0)):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < lo:
                raise LoomingError(f"{name} must be an integer >= {lo}, got {v!r}")
        if self.n_orient % 4:
            raise LoomingError(f"n_orient must be a multiple of 4, got {self.n_orient!r}")
        if not (np.isfinite(self.blur_sigma_px) and self.blur_sigma_px >= 0):
            raise LoomingError(f"blur_sigma_px must be >= 0, got {self.blur_sigma_px!r}")
        if not (np.isfinite(self.max_baseline_scale) and self.max_baseline_scale > 1.0):
            raise LoomingError(f"max_baseline_scale must be > 1, got {self.max_baseline_scale!r}")
        if not (np.isfinite(self.max_baseline_rotation_rad) and self.max_baseline_rotation_rad > 0):
            raise LoomingError(f"max_baseline_rotation_rad must be > 0, got {self.max_baseline_rotation_rad!r}")
        if not (1.0 <= self.dft_pad <= 2.0):
            raise LoomingError(f"dft_pad must be in [1, 2], got {self.dft_pad!r}")

    @staticmethod
    def from_options(options: dict[str, Any]) -> "RobustConfig":
        names = {f.name for f in fields(RobustConfig)}
        bad = sorted(set(options) - names)
        if bad:
            raise LoomingError(f"unknown option(s) for method 'robust': {', '.join(bad)}; known: {', '.join(sorted(names))}")
        return RobustConfig(**options)


# ---------------------------------------------------------------------------
# Log-polar spectrum of one window
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Grid:
    """Precomputed sampling geometry for one window size and config."""

    n: int
    dft: int
    u: np.ndarray  # (n_u_ext,) ln(cycles per window)
    phi: np.ndarray  # (n_orient,) rad
    du: float
    band: slice  # rows of u inside the band
    pool: Any  # scipy.sparse (n_orient * n_u_ext, dft * dft): squared packed DFT -> log-polar samples
    band_mask: np.ndarray  # (dft * dft,) weights on the squared packed DFT: power in the band's cells
    fine_mask: np.ndarray  # power in the cells finer than the band
    n_band_cells: float
    n_fine_cells: float
    area_w: np.ndarray  # (n_orient, n_u_ext): d^2 omega per sample (k^2 du dphi)
    ellipse_basis: np.ndarray  # (n_orient, 3): 1, cos 2phi, sin 2phi
    ellipse_pinv: np.ndarray
    cos2: np.ndarray  # (n_orient, 1)
    sin2: np.ndarray


@lru_cache(maxsize=16)
def _grid(n: int, min_wavelength_px: float, max_wavelength_frac: float, n_log_radius: int, n_orient: int, pad: float) -> _Grid:
    """Log-polar grid for an ``n`` px window; frequencies in cycles per ``n`` px, DFT of side ``dft``.

    Each log-polar sample is a normalised, triangle-weighted average of the DFT
    cells around it, the triangle being ``du`` (``dphi``) wide or one cell,
    whichever is wider: fine frequencies are pooled over many cells (no
    aliasing of the spectrum's fine structure), coarse ones interpolated.
    """
    from scipy import sparse

    dft = 2 * (cv2.getOptimalDFTSize(int(math.ceil(pad * n / 2))))
    k_hi = n / min_wavelength_px
    k_lo = 1.0 / max_wavelength_frac
    if k_hi <= k_lo * 1.5:
        raise LoomingError(f"a {n} px window is too small for wavelengths {min_wavelength_px} px to {max_wavelength_frac * n:.1f} px")
    u_lo, u_hi = math.log(k_lo), math.log(k_hi)
    du = (u_hi - u_lo) / (n_log_radius - 1)
    # Margin of samples each side so that shifted look-ups stay on the grid.
    margin = int(math.ceil(0.3 / du))
    u_min = max(u_lo - margin * du, math.log(1.0))
    m_lo = int(round((u_lo - u_min) / du))
    u_max = min(u_hi + margin * du, math.log(0.45 * n))
    m_hi = int(round((u_max - u_hi) / du))
    u = u_lo + du * np.arange(-m_lo, n_log_radius + m_hi)
    dphi = np.pi / n_orient
    phi = np.arange(n_orient) * dphi
    # DFT cells of the half plane kx in [0, dft/2) (P is symmetric), layout of _packed_from_half, in cycles per n px.
    f = np.fft.fftfreq(dft) * dft
    ky, kx = np.meshgrid(f, np.arange(dft // 2), indexing="ij")
    kr = np.hypot(kx, ky) * (n / dft)
    cell_w = n / dft  # one DFT cell in cycles per n px
    # cells that can reach a sample: within one triangle half-width (du, or one cell) of the grid's ends
    sel = np.flatnonzero((kr.ravel() > math.exp(u[0] - du) - cell_w) & (kr.ravel() < math.exp(u[-1] + du) + cell_w))
    kc = kr.ravel()[sel]
    pc = np.arctan2(ky.ravel()[sel], kx.ravel()[sel]) % np.pi
    lc = np.log(kc)
    rows, cols, vals = [], [], []
    for i, ui in enumerate(u):
        wu_r = np.maximum(du, cell_w / math.exp(ui))
        tu = 1.0 - np.abs(lc - ui) / wu_r
        near = np.flatnonzero(tu > 0)
        if near.size == 0:
            continue
        wp = max(dphi, cell_w / math.exp(ui))
        for j, pj in enumerate(phi):
            dp = np.abs((pc[near] - pj + np.pi / 2) % np.pi - np.pi / 2)
            tp = 1.0 - dp / wp
            ok = tp > 0
            w = tu[near][ok] * tp[ok]
            if w.size == 0:
                continue
            rows.append(np.full(w.size, j * u.size + i))
            cols.append(sel[near][ok])
            vals.append(w / w.sum())
    pool_half = sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_orient * u.size, dft * (dft // 2))
    )
    # Read the power straight from the squared packed DFT (see _packed_from_half): no unpacking.
    unpack = _packed_from_half(dft)
    pool = (pool_half @ unpack).astype(np.float32).tocsr()
    area_w = np.broadcast_to(np.exp(2 * u) * du * dphi, (n_orient, u.size)).copy()
    basis = np.stack([np.ones(n_orient), np.cos(2 * phi), np.sin(2 * phi)], axis=1)
    krf = kr.ravel()
    band_half = ((krf >= k_lo) & (krf <= k_hi)).astype(np.float64)
    low_half = (krf <= k_hi).astype(np.float64)
    band_mask = np.asarray(unpack.T @ band_half, dtype=np.float32)
    fine_mask = np.asarray(unpack.T @ (1.0 - low_half), dtype=np.float32)
    for a_ in (band_mask, fine_mask):
        a_.flags.writeable = False
    return _Grid(
        n=n, dft=dft, u=u, phi=phi, du=du, band=slice(m_lo, m_lo + n_log_radius), pool=pool,
        band_mask=band_mask, fine_mask=fine_mask, n_band_cells=float(band_half.sum()),
        n_fine_cells=float(band_half.size - low_half.sum()), ellipse_basis=basis, ellipse_pinv=np.linalg.pinv(basis),
        area_w=area_w, cos2=np.cos(2 * phi)[:, None], sin2=np.sin(2 * phi)[:, None],
    )


def _min_wavelength_px(config: RobustConfig) -> float:
    """Finest wavelength of the band: ``min_wavelength_px``, or where a known Gaussian blur
    leaves a quarter of the power (``MTF^2 = 1/4``: ``2 pi sigma / sqrt(ln 4)``), whichever is coarser."""
    return max(float(config.min_wavelength_px), 2 * math.pi * float(config.blur_sigma_px) / math.sqrt(math.log(4.0)))


def _config_grid(window_px: int, config: RobustConfig) -> _Grid:
    return _grid(
        int(window_px), _min_wavelength_px(config), float(config.max_wavelength_frac), int(config.n_log_radius),
        int(config.n_orient), float(config.dft_pad),
    )


def _packed_from_half(d: int) -> Any:
    """Sparse 0/1 matrix ``U`` with ``P_half = U @ (A * A).ravel()``, ``A = cv2.dft(z)`` (packed, CCS).

    ``P_half`` is ``|DFT(z)|^2`` on the half plane ``kx = 0 .. d/2 - 1`` (all ``ky``,
    row-major, P being symmetric): for ``0 < kx < d/2`` the packed columns ``2 kx - 1, 2 kx``
    hold ``Re, Im`` of column ``kx``; column 0 packs its own real-input transform
    along the rows (``Re F(0,0)``, then ``Re, Im`` pairs, then ``Re F(d/2, 0)``).
    """
    from scipy import sparse

    h = d // 2
    rows, cols = [], []
    ky = np.arange(d)
    for kx in range(1, h):
        for c in (2 * kx - 1, 2 * kx):
            rows.append(ky * h + kx)
            cols.append(ky * d + c)
    rows.append(np.array([0]))
    cols.append(np.array([0]))
    rows.append(np.array([h * h]))
    cols.append(np.array([(d - 1) * d]))
    for k in range(1, h):
        for kyy in (k, d - k):
            for r in (2 * k - 1, 2 * k):
                rows.append(np.array([kyy * h]))
                cols.append(np.array([r * d]))
    rows_a, cols_a = np.concatenate(rows), np.concatenate(cols)
    return sparse.csr_matrix((np.ones(rows_a.size), (rows_a, cols_a)), shape=(d * h, d * d))


@lru_cache(maxsize=32)
def _hann(dft: int, size_px: float, offset_xy: tuple[float, float]) -> tuple[np.ndarray, float, float]:
    """Separable Hann window of (real) side ``size_px`` centred at ``offset_xy`` from the crop centre
    (cached: the plain window at a fixed fixation point is the same every frame), its sum
    and the sum of its squares."""
    i = np.arange(dft) - (dft - 1) / 2.0
    hx = np.cos(np.clip((i - offset_xy[0]) * (np.pi / size_px), -np.pi / 2, np.pi / 2)) ** 2
    hy = np.cos(np.clip((i - offset_xy[1]) * (np.pi / size_px), -np.pi / 2, np.pi / 2)) ** 2
    w = np.multiply.outer(hy.astype(np.float32), hx.astype(np.float32))
    w.flags.writeable = False
    return w, float(hy.sum() * hx.sum()), float((hy**2).sum() * (hx**2).sum())


@dataclass(frozen=True)
class LogPolarSpectrum:
    """The log-polar power spectrum of one window and its texture diagnostics.

    Attributes
    ----------
    q : ndarray (n_orient, n_u)
        ``ln P`` on the grid (``u`` along axis 1, ``phi`` along axis 0),
        normalised so that its band mean is 0.
    power : ndarray (n_orient, n_u)
        ``P / mean brightness^2`` on the grid.
    grid : _Grid
    window_scale : float
        The Hann window's side is ``window_scale * n`` px.
    contrast : float
        RMS contrast of the window in the band, relative to its mean brightness.
    fine_ratio : float
        Mean spectral power per DFT cell at wavelengths finer than the band
        over that in the band (white noise: about 1; rendered and natural
        textures: below 0.15).
    valid : bool
    reason : str
    """

    q: np.ndarray
    power: np.ndarray
    grid: _Grid
    window_scale: float
    contrast: float
    fine_ratio: float
    valid: bool
    reason: str = ""


def window_spectrum(
    gray: np.ndarray,
    center_xy: tuple[float, float],
    window_px: int,
    config: RobustConfig = RobustConfig(),
    window_scale: float = 1.0,
    check: bool = True,
) -> LogPolarSpectrum:
    """Hann-weighted power spectrum around ``center_xy``, sampled on a log-polar grid.

    The Hann window has side ``window_scale * window_px`` and is centred on
    ``center_xy`` to the sub-pixel; frequencies are counted in cycles per
    ``window_px`` whatever ``window_scale`` is, so that a window enlarged by
    the magnification ``m`` between two frames sees the same surface patch
    as the unscaled window of the earlier frame and the two spectra differ
    by the pure shift ``ln m`` along ``u`` (no bias from texels entering the
    fixed window).

    Parameters
    ----------
    gray : ndarray (H, W)
        Grey frame (float, >= 0).
    center_xy : (float, float)
        Fixation point in pixels.
    window_px : int
        Nominal window side (px).
    config : RobustConfig
    window_scale : float
        In ``(0.5, dft / window_px]``.
    check : bool
        Compute the pixel-noise test (False for a second window of a frame
        whose plain window passed it).

    Returns
    -------
    LogPolarSpectrum
        ``valid=False`` with a reason for a window that leaves the image, is
        not finite, is (nearly) constant, or whose spectrum is white like noise.
    """
    grid = _config_grid(int(window_px), config)
    empty = np.zeros((grid.phi.size, grid.u.size))
    d = grid.dft
    # The enlargement is a prediction (errors of 30 % in ln m do not change the result):
    # whole pixels of window side keep the Hann window cache useful.
    ws = round(float(window_scale) * window_px) / window_px if window_scale != 1.0 else 1.0
    if not (0.5 <= ws <= d / window_px + 1e-9):
        raise ValueError(f"window_scale must be in [0.5, {d / window_px:.3f}], got {window_scale!r}")
    side = int(min(d, math.ceil(ws * window_px) + 2))
    b = window_bounds(gray.shape[:2], center_xy, side)
    if b is None:
        return LogPolarSpectrum(empty, empty, grid, ws, 0.0, math.nan, False, "window leaves the image")
    x0, y0, x1, y1 = b
    crop = np.asarray(gray[y0:y1, x0:x1], dtype=np.float32)
    # crop centre relative to the fixation point
    off = (center_xy[0] - (x0 + (side - 1) / 2.0), center_xy[1] - (y0 + (side - 1) / 2.0))
    hann, wsum, w2sum = _hann(side, ws * window_px, (round(off[0], 6), round(off[1], 6)))
    z = np.zeros((d, d), np.float32)
    p0 = (d - side) // 2
    zc = z[p0 : p0 + side, p0 : p0 + side]
    cv2.multiply(crop, hann, dst=zc)
    mean = float(zc.sum()) / wsum
    if not math.isfinite(mean):
        return LogPolarSpectrum(empty, empty, grid, ws, 0.0, math.nan, False, "window holds NaN or infinite pixels")
    if not mean > 1e-6:
        return LogPolarSpectrum(empty, empty, grid, ws, 0.0, math.nan, False, "window is black (mean brightness 0)")
    cv2.scaleAdd(hann, -mean, zc, dst=zc)  # (crop - weighted mean) * hann
    a = cv2.dft(z)
    pw = cv2.multiply(a, a).ravel()  # squared packed DFT; the pooling reads Re^2 + Im^2 from it
    samp = (grid.pool @ pw).reshape(grid.phi.size, grid.u.size)
    fine_ratio = 0.0
    if check:
        e_band = float(pw @ grid.band_mask)
        # mean power per DFT cell finer than the band over that in the band (white noise: 1)
        e_fine = float(pw @ grid.fine_mask)
        fine_ratio = (e_fine / grid.n_fine_cells) / (e_band / grid.n_band_cells) if e_band > 0 else math.inf
    # Normalise: power per unit window area (so that enlarging the window does not change the level) / mean^2.
    samp = samp.astype(np.float64) / (mean * mean * w2sum)
    if config.blur_sigma_px > 0:
        # Whiten a known Gaussian blur (fixed in the image, it would pin the shift): P / MTF^2.
        # The band stops where MTF^2 = 1/4 (_min_wavelength_px), so noise is lifted at most 4 x.
        nu = np.exp(grid.u) / grid.n  # cycles per pixel
        samp = samp * np.exp(np.minimum((2 * math.pi * config.blur_sigma_px * nu) ** 2, 30.0))[None, :]
    band = samp[:, grid.band]
    # Parseval: sum over DFT cells of |F|^2 / (d^2 sum w^2) is the weighted variance.
    var_band = float(2.0 * (band * grid.area_w[:, grid.band]).sum() / (d * d))
    contrast = math.sqrt(max(var_band, 0.0))
    floor = 1e-12 + 1e-6 * float(band.mean())
    q = np.log(samp + floor)
    q = q - float(q[:, grid.band].mean())
    if not contrast >= config.min_contrast:
        return LogPolarSpectrum(q, samp, grid, ws, contrast, fine_ratio, False, f"too little texture in the window (contrast {contrast:.4f} < {config.min_contrast})")
    if not fine_ratio <= config.max_fine_ratio:
        return LogPolarSpectrum(
            q, samp, grid, ws, contrast, fine_ratio, False,
            f"window looks like pixel noise (spectral power finer than {config.min_wavelength_px:g} px is {fine_ratio:.2f} x the band's > {config.max_fine_ratio})",
        )
    return LogPolarSpectrum(q, samp, grid, ws, contrast, fine_ratio, True)


# ---------------------------------------------------------------------------
# Slant and tilt from one spectrum
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SpectralSlant:
    """Slant (rad), tilt (rad, in ``[0, pi)``: image direction of the depth gradient),
    and the minimum and maximum of the directional scale ellipse ``|B e_phi|^2``."""

    slant_rad: float
    tilt_rad: float
    lambda_min: float
    lambda_max: float
    valid: bool
    reason: str = ""
    coef: tuple[float, float, float] = (1.0, 0.0, 0.0)


def spectral_slant(spec: LogPolarSpectrum, iterations: int = 3, init: "SpectralSlant | None" = None) -> SpectralSlant:
    r"""Slant and tilt from the directional scales of one spectrum (eqs. 15-17, all directions).

    For an isotropic surface texture under the local affine model
    ``P(omega) = P_s(|B omega|)`` with ``B = (f/R) diag(cos theta, 1)`` in
    tilt-aligned axes, so the radial log-spectrum along direction ``phi`` is
    one profile shifted by ``h(phi) = ln|B e_phi|``, where

    .. math:: e^{2 h(\phi)} = |B e_\phi|^2 = \alpha + \beta\cos 2\phi + \gamma \sin 2\phi

    is the (dual) ellipse of ``NOTES.md``: its minimum ``alpha - r`` lies along
    the tilt and its maximum ``alpha + r`` across it (``r = hypot(beta,
    gamma)``), and ``cos^2 theta = (alpha - r) / (alpha + r)`` (eq. 17: the ratio
    of the across- and along-tilt directional densities ``D_min / D_max``).
    The shifts ``h(phi)`` are found by aligning every direction's profile to
    their common mean by Gauss-Newton (no per-direction level, so that the
    level carries the shift on power-law textures), regularised by the
    three-parameter ellipse after every step.  Unlike energy moments, this
    is not biased when part of the spectrum leaves the band.

    ``init`` (the previous frame's result) warm-starts the fit, so that one
    iteration per frame suffices in a stream.
    """
    nan = math.nan
    if not spec.valid:
        return SpectralSlant(nan, nan, nan, nan, False, spec.reason)
    g = spec.grid
    ub = g.u[g.band]
    shape = (g.phi.size, ub.size)
    uu = np.broadcast_to(ub[None, :], shape)
    pp = np.broadcast_to(g.phi[:, None], shape)
    A, A_pinv = g.ellipse_basis, g.ellipse_pinv
    coef = np.array([1.0, 0.0, 0.0])
    if init is not None and init.valid:
        coef = np.array(init.coef)
    h = 0.5 * np.log(A @ coef)
    h = -(h - h.mean())
    for _ in range(max(1, iterations)):
        val, _, _, inside = _sample(spec, uu + h[:, None], pp)
        w = inside.astype(float)
        f = (val * w).sum(axis=0) / np.maximum(w.sum(axis=0), 1e-9)
        fg = np.empty_like(f)
        fg[1:-1] = (f[2:] - f[:-2]) / (2 * g.du)
        fg[0], fg[-1] = (f[1] - f[0]) / g.du, (f[-1] - f[-2]) / g.du
        num = (fg[None, :] * (val - f[None, :]) * w).sum(axis=1)
        den = (fg[None, :] ** 2 * w).sum(axis=1)
        e = np.where(den > 0, num / np.maximum(den, 1e-12), 0.0)
        h_true = -(h - e)  # h converges to -h_true (+ a constant)
        h_true -= h_true.mean()
        coef = A_pinv @ np.exp(2 * h_true)
        fit = A @ coef
        if not np.all(fit > 0):
            return SpectralSlant(nan, nan, nan, nan, False, "directional scales do not fit an ellipse")
        h = 0.5 * np.log(fit)
        h = -(h - h.mean())
    alpha, beta, gamma = (float(c) for c in coef)
    r = min(math.hypot(beta, gamma), 0.999999 * alpha)
    lmin, lmax = alpha - r, alpha + r
    theta = math.acos(math.sqrt(max(lmin, 0.0) / lmax))
    tilt = (0.5 * math.atan2(-gamma, -beta)) % math.pi
    return SpectralSlant(theta, tilt, lmin, lmax, True, "", (alpha / alpha, beta / alpha, gamma / alpha))


# ---------------------------------------------------------------------------
# Matching two spectra
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SpectralMatch:
    """Change from spectrum a to spectrum b.

    Attributes
    ----------
    log_scale : float
        ``s0``: mean log linear magnification from a to b (``ln m``; > 0 approaching).
    strain_p, strain_q : float
        Anisotropic log-magnification: ``s(phi) = s0 + p cos 2phi + q sin 2phi``
        along image direction ``phi``.
    rotation_rad : float
        Image rotation from a to b.
    gain : float
        ``c``: change of ``ln P`` (twice the log brightness-gain ratio).
    corr : float
        Correlation of the matched log-spectra over the band.
    valid : bool
    reason : str
    """

    log_scale: float
    strain_p: float
    strain_q: float
    rotation_rad: float
    gain: float
    corr: float
    valid: bool
    reason: str = ""

    def directional_log_scale(self, phi_rad: float) -> float:
        """Log magnification along image direction ``phi_rad``."""
        return self.log_scale + self.strain_p * math.cos(2 * phi_rad) + self.strain_q * math.sin(2 * phi_rad)


def _sample(spec: LogPolarSpectrum, uu: np.ndarray, pp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Bilinear samples of ``Q`` and the exact u- and phi-derivatives of the bilinear
    interpolant at (uu, pp); phi periodic (pi).  (Exact derivatives matter: with
    approximate ones Gauss-Newton converges to a point that is not the least-squares fit.)

    Three ``cv2.remap`` look-ups: ``Q`` bilinearly; the forward u-difference at
    the integer column, linearly along phi; the forward phi-difference at the
    integer row, linearly along u.  Returns values, d/du, d/dphi and a mask of
    the samples inside the u-range."""
    tex = spec.__dict__.get("_tex")
    q, g = spec.q, spec.grid
    n_o, n_u = q.shape
    if tex is None:
        qq = np.concatenate([q, q[:1]], axis=0).astype(np.float32)  # row n_o wraps to row 0
        du_ = np.zeros_like(qq)
        du_[:, :-1] = qq[:, 1:] - qq[:, :-1]
        dp_ = np.zeros_like(qq)
        dp_[:-1] = qq[1:] - qq[:-1]
        dp_[-1] = dp_[0]
        tex = (qq, du_, dp_)
        spec.__dict__["_tex"] = tex  # a cache, not part of the frozen value
    shape = np.shape(uu)
    x = ((np.reshape(uu, (1, -1)) - g.u[0]) * (1.0 / g.du)).astype(np.float32)
    y = (np.reshape(pp, (1, -1)) * (n_o / math.pi) % n_o).astype(np.float32)
    inside = ((x >= 0) & (x <= n_u - 1)).reshape(shape)
    np.clip(x, 0, n_u - 1.0001, out=x)
    xf = np.floor(x)
    yf = np.floor(y)
    lin, rep = cv2.INTER_LINEAR, cv2.BORDER_REPLICATE
    val = cv2.remap(tex[0], x, y, lin, borderMode=rep)
    gu = cv2.remap(tex[1], xf, y, lin, borderMode=rep)
    gp = cv2.remap(tex[2], x, yf, lin, borderMode=rep)
    return (
        val.reshape(shape).astype(np.float64),
        gu.reshape(shape).astype(np.float64) * (1.0 / g.du),
        gp.reshape(shape).astype(np.float64) * (n_o / math.pi),
        inside,
    )


def match_spectra(
    spec_a: LogPolarSpectrum,
    spec_b: LogPolarSpectrum,
    init_log_scale: float = 0.0,
    init_rotation_rad: float = 0.0,
    iterations: int = 4,
    anisotropic: bool = True,
) -> SpectralMatch:
    """Fit ``Q_b(u, phi) = Q_a(u + s(phi), phi - rho - p sin 2phi + q cos 2phi) + c`` by Gauss-Newton.

    ``s(phi) = s0 + p cos 2phi + q sin 2phi`` (module docstring).  The residual
    is taken over the band of b where the warped sample of a stays on a's grid.

    Parameters
    ----------
    spec_a, spec_b : LogPolarSpectrum
        Spectra of windows of the same size and config.
    init_log_scale, init_rotation_rad : float
        Starting point (e.g. the prediction from the previous frames).
    iterations : int
        Gauss-Newton steps.
    anisotropic : bool
        Fit ``p`` and ``q`` (else only ``s0``, ``rho`` and ``c``).
    """
    nan = math.nan
    if not (spec_a.valid and spec_b.valid):
        return SpectralMatch(nan, nan, nan, nan, nan, nan, False, spec_a.reason or spec_b.reason)
    g = spec_b.grid
    if spec_a.grid is not g and spec_a.q.shape != spec_b.q.shape:
        raise ValueError("spectra of different window sizes or configs")
    qb2 = spec_b.q[:, g.band]
    qb = qb2.ravel()
    ub = np.broadcast_to(g.u[g.band][None, :], qb2.shape).ravel()
    ph = np.broadcast_to(g.phi[:, None], qb2.shape).ravel()
    c2, s2 = np.broadcast_to(g.cos2, qb2.shape).ravel(), np.broadcast_to(g.sin2, qb2.shape).ravel()
    s0, p, q_, rho, c = float(init_log_scale), 0.0, 0.0, float(init_rotation_rad), 0.0
    n_par = 5 if anisotropic else 3
    J = np.empty((qb.size, n_par))
    eye = np.eye(n_par)
    corr = nan
    n_it = max(1, iterations)
    for it in range(n_it):
        su = s0 + p * c2 + q_ * s2
        sp = -rho - p * s2 + q_ * c2
        val, gu, gp, inside = _sample(spec_a, ub + su, ph + sp)
        n_in = int(np.count_nonzero(inside))
        if n_in < 0.3 * inside.size:
            return SpectralMatch(nan, nan, nan, nan, nan, nan, False, "spectra do not overlap (scale change too large)")
        full = n_in == inside.size
        r = qb - val - c
        if it == n_it - 1:  # correlation before the last (small) step
            a_, b_ = (val, qb) if full else (val[inside], qb[inside])
            a_, b_ = a_ - a_.mean(), b_ - b_.mean()
            den = math.sqrt(float((a_ @ a_) * (b_ @ b_)))
            corr = float((a_ @ b_) / den) if den > 0 else 0.0
        J[:, 0] = gu
        J[:, 1] = -gp
        J[:, 2] = 1.0
        if anisotropic:
            J[:, 3] = gu * c2 - gp * s2
            J[:, 4] = gu * s2 + gp * c2
        Jm, rm = (J, r) if full else (J[inside], r[inside])
        H = Jm.T @ Jm
        try:
            delta = np.linalg.solve(H + (1e-12 * float(H.trace()) + 1e-300) * eye, Jm.T @ rm)
        except np.linalg.LinAlgError:
            return SpectralMatch(nan, nan, nan, nan, nan, nan, False, "spectra carry no scale information")
        s0 += float(delta[0])
        rho += float(delta[1])
        c += float(delta[2])
        if anisotropic:
            p += float(delta[3])
            q_ += float(delta[4])
        if not math.isfinite(s0) or abs(s0 - init_log_scale) > 1.2:
            return SpectralMatch(nan, nan, nan, nan, nan, nan, False, "scale match diverged")
    return SpectralMatch(s0, p, q_, rho, c, corr, True)


# ---------------------------------------------------------------------------
# Temporal fusion
# ---------------------------------------------------------------------------


def looming_from_log_range_ratios(baselines_s: np.ndarray, log_range_ratios: np.ndarray, weights: np.ndarray | None = None) -> float:
    """Instantaneous looming at the newest frame from ``ell_j = ln(R_{k-j}/R_k)``.

    For a constant closing speed ``R_{k-j} = R_k (1 + L_k x_j)`` exactly, so

    .. math:: L_k = \\frac{\\sum_j w_j x_j (e^{\\ell_j} - 1)}{\\sum_j w_j x_j^2}

    (least squares through the origin), with ``x_j = t_k - t_{k-j} > 0``.
    """
    x = np.asarray(baselines_s, dtype=float)
    y = np.expm1(np.asarray(log_range_ratios, dtype=float))
    w = np.ones_like(x) if weights is None else np.asarray(weights, dtype=float)
    den = float((w * x * x).sum())
    if not den > 0:
        return math.nan
    return float((w * x * y).sum() / den)


def _coarse_scale_rotation(spec_a: LogPolarSpectrum, spec_b: LogPolarSpectrum, max_log_scale: float = 0.8) -> tuple[float, float]:
    """Exhaustive search of ``(s0, rho)`` maximising the correlation of the log-polar spectra.

    Shifts along ``u`` are tried every half sample up to ``max_log_scale``;
    all ``n_orient`` circular shifts along ``phi`` at once by FFT.
    """
    g = spec_b.grid
    qb = spec_b.q[:, g.band]
    qb = qb - qb.mean()
    fb = np.fft.rfft(qb, axis=0)
    ub = g.u[g.band]
    best = (-np.inf, 0.0, 0.0)
    n_o = g.phi.size
    for s in np.arange(-max_log_scale, max_log_scale + 1e-9, 0.5 * g.du):
        x = (ub + s - g.u[0]) / g.du
        ok = (x >= 0) & (x <= g.u.size - 1)
        if ok.sum() < 0.5 * ub.size:
            continue
        xi = np.clip(x[ok], 0, g.u.size - 1 - 1e-9)
        x0 = np.floor(xi).astype(np.intp)
        fx = xi - x0
        qa = spec_a.q[:, x0] * (1 - fx) + spec_a.q[:, np.minimum(x0 + 1, g.u.size - 1)] * fx
        qa = qa - qa.mean()
        qbb = qb[:, ok] - qb[:, ok].mean()
        # circular cross-correlation along phi: c[r] = sum qa[i - r] qb[i]
        cc = np.fft.irfft(np.conj(np.fft.rfft(qa, axis=0)) * np.fft.rfft(qbb, axis=0), n=n_o, axis=0).sum(axis=1)
        den = math.sqrt(float((qa * qa).sum() * (qbb * qbb).sum())) or 1.0
        r = int(np.argmax(cc))
        if cc[r] / den > best[0]:
            best = (cc[r] / den, float(s), r * math.pi / n_o)
    del fb
    rho = best[2] if best[2] <= math.pi / 2 else best[2] - math.pi
    return best[1], rho


def relative_scale(
    frame_a: np.ndarray,
    frame_b: np.ndarray,
    camera: Camera,
    fixation_a_xy: tuple[float, float] | None = None,
    fixation_b_xy: tuple[float, float] | None = None,
    method: str = "robust",
    *,
    window_px: int = 200,
    **options: Any,
) -> ScaleEstimate:
    """Linear magnification of the fixated surface patch from frame a to frame b.

    Above 1 when b is closer (approaching).  No correspondence: the two
    windows' log-polar power spectra are registered (module docstring), first
    by an exhaustive search over scale and rotation, then by Gauss-Newton
    with the larger-scale frame's window enlarged by the estimated
    magnification so that both windows see the same surface patch; twice.

    Parameters
    ----------
    frame_a, frame_b : ndarray
        Grey or colour frames of the camera's size.
    camera : Camera
    fixation_a_xy, fixation_b_xy : (float, float), optional
        Fixation points (the principal point by default).
    method : str
        Only ``"robust"``.
    window_px : int
        Window side in pixels (the window enlarged by up to 2 must fit in the frame).
    **options
        :class:`RobustConfig` fields.

    Returns
    -------
    ScaleEstimate
        ``valid=False`` with a reason for untextured or non-finite windows,
        windows that do not match, or a magnification outside ``[0.5, 2]``.
    """
    if method != "robust":
        raise LoomingError(f"relative_scale supports method='robust' only, got {method!r}")
    if not isinstance(camera, Camera):
        raise LoomingError(f"camera must be a looming.Camera, got {type(camera).__name__}")
    cfg = RobustConfig.from_options({"dft_pad": 2.0, **options})
    ga, gb = to_gray_float(frame_a), to_gray_float(frame_b)
    for name, g in (("frame_a", ga), ("frame_b", gb)):
        if g.shape != camera.shape:
            raise LoomingError(f"{name} is {g.shape[1]} x {g.shape[0]} but the camera is {camera.width} x {camera.height}")
    fa = camera.principal_point if fixation_a_xy is None else (float(fixation_a_xy[0]), float(fixation_a_xy[1]))
    fb = camera.principal_point if fixation_b_xy is None else (float(fixation_b_xy[0]), float(fixation_b_xy[1]))
    sa = window_spectrum(ga, fa, window_px, cfg)
    sb = window_spectrum(gb, fb, window_px, cfg)
    for name, s in (("frame a", sa), ("frame b", sb)):
        if not s.valid:
            return ScaleEstimate(math.nan, False, f"{name}: {s.reason}")
    s0, rho = _coarse_scale_rotation(sa, sb)
    wmax = sa.grid.dft / window_px - 1e-6
    m = None
    for _ in range(2):
        ms = min(max(math.exp(s0), 1.0 / wmax), wmax)
        if ms >= 1.0:  # b is magnified: enlarge b's window to see a's patch
            a_, b_ = sa, window_spectrum(gb, fb, window_px, cfg, ms)
            m = match_spectra(a_, b_, s0, rho, iterations=max(cfg.iterations, 5))
            s0n, rhon = m.log_scale, m.rotation_rad
        else:  # a is magnified relative to b: enlarge a's window
            a_, b_ = sb, window_spectrum(ga, fa, window_px, cfg, 1.0 / ms)
            m = match_spectra(a_, b_, -s0, -rho, iterations=max(cfg.iterations, 5))
            s0n, rhon = -m.log_scale, -m.rotation_rad
        if not m.valid:
            return ScaleEstimate(math.nan, False, m.reason)
        s0, rho = s0n, rhon
    scale = math.exp(s0)
    if m.corr < cfg.min_match_corr:
        return ScaleEstimate(scale, False, f"the two windows do not match (correlation {m.corr:.2f} < {cfg.min_match_corr})")
    # 0.5..2 is the range the method is built and tested for; 3 % of slack keeps a
    # true 2.0 whose estimate comes out at 2.002 valid.
    if not 0.5 / 1.03 <= scale <= 2.0 * 1.03:
        return ScaleEstimate(scale, False, f"magnification {scale:.3f} is outside the valid range 0.5..2")
    conf = float(np.clip((m.corr - cfg.min_match_corr) / (1.0 - cfg.min_match_corr), 0.0, 1.0))
    return ScaleEstimate(scale, True, "", conf)


# ---------------------------------------------------------------------------
# Slant from perspective: the gradient of the magnification across the window
# ---------------------------------------------------------------------------

_SUB_DIRS = ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))


def sub_window_spectra(gray: np.ndarray, center_xy: tuple[float, float], window_px: int, config: RobustConfig) -> list[LogPolarSpectrum]:
    """Spectra of the four half-size sub-windows centred ``window_px / 4`` right, left, below and above the fixation point."""
    n_s, d = window_px // 2, window_px / 4.0
    return [window_spectrum(gray, (center_xy[0] + d * ex, center_xy[1] + d * ey), n_s, config) for ex, ey in _SUB_DIRS]


def perspective_tan_slant(
    sub_ref: list[LogPolarSpectrum],
    gray: np.ndarray,
    center_xy: tuple[float, float],
    window_px: int,
    config: RobustConfig,
    log_scale: float,
    focal_px: float,
) -> tuple[float, float]:
    r"""``(tan(theta) cos(tau), tan(theta) sin(tau))`` from how the magnification since a
    reference frame varies across the window (homogeneity, not isotropy, of the texture).

    Approaching a plane along the line of sight by ``eps = dZ / Z0``, an image
    point ``x`` (from the fixation point, along the tilt) has depth
    ``Z0 / (1 - x tan(theta) / f)``, and the mean log-magnification there is

    .. math:: s_0(x) = \epsilon \, (1 - \tfrac{3}{2} \, x \tan\theta / f)

    (``eps (1 - 2 x t/f)`` along the tilt, ``eps (1 - x t/f)`` across it).  The
    four half-size sub-windows at ``+-d`` along x and y are each matched
    against the same sub-window of the reference frame, their centres moved
    out by the magnification and their windows enlarged by it, so that each
    pair sees one surface patch; then
    ``t_x = -f (s(+d) - s(-d)) / (3 d eps)`` with ``eps = log_scale`` of the
    whole window, and ``t_y`` alike.  NaN when a match fails or the camera has
    not moved enough (``|log_scale| < 0.02``).
    """
    nan = (math.nan, math.nan)
    if not abs(log_scale) >= 0.02 or len(sub_ref) != 4 or not all(sp.valid for sp in sub_ref):
        return nan
    n_s, d = window_px // 2, window_px / 4.0
    m = math.exp(log_scale)
    wmax = sub_ref[0].grid.dft / n_s - 1e-6
    ms = min(max(m, 0.6), wmax)
    s = []
    for (ex, ey), ref in zip(_SUB_DIRS, sub_ref):
        c = (center_xy[0] + m * d * ex, center_xy[1] + m * d * ey)
        b = window_spectrum(gray, c, n_s, config, ms, check=False)
        if not b.valid:
            return nan
        r = match_spectra(ref, b, log_scale, 0.0, config.iterations)
        if not r.valid or r.corr < config.min_match_corr:
            return nan
        s.append(r.log_scale)
    k = -focal_px / (3.0 * d * log_scale)
    return k * (s[0] - s[1]), k * (s[2] - s[3])


# ---------------------------------------------------------------------------
# Streaming method
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Past:
    t_s: float
    spec: LogPolarSpectrum
    slant_rad: float
    tilt_rad: float
    slant_rate_rad_s: float | None
    motion_slant_rad: float = math.nan
    sub_specs: tuple = ()
    tan_slant_xy: tuple[float, float] = (math.nan, math.nan)
    log_range: float = 0.0  # ln(R_first / R) since the first frame of this run


def _cos(theta: float) -> float:
    return math.cos(theta) if math.isfinite(theta) else 1.0


class RobustMethod:
    """``method="robust"``: log-polar spectral scale matching with causal fusion.

    A thin stateful shell around :func:`window_spectrum`,
    :func:`spectral_slant`, :func:`match_spectra` and
    :func:`looming_from_log_range_ratios`.  Each frame costs two spectra (its
    own, stored for later frames, and one with the window enlarged by the
    predicted magnification since the oldest stored frame), one match and
    one warm-started slant step; every ``perspective_slant_every`` frames,
    eight half-size spectra and four matches more for the slant.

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
        if config is None:
            config = RobustConfig.from_options(options)
        elif options:
            raise LoomingError("give either config or options for method 'robust', not both")
        self.camera, self.window_px, self.config = camera, int(window_px), config
        _config_grid(self.window_px, config)
        # The perspective slant needs half-size windows that can hold the band.
        self._persp_every = config.perspective_slant_every
        if self._persp_every:
            try:
                _config_grid(self.window_px // 2, config)
            except LoomingError:
                self._persp_every = 0
        self.reset()

    def reset(self) -> None:
        self._hist: deque[_Past] = deque(maxlen=self.config.history)
        self._looming: float = math.nan
        self._rotation_rate: float = math.nan
        self._slant_prev: SpectralSlant | None = None
        self._frames = 0
        k = self._persp_every
        # per frame, the perspective measurement or NaN: the last slant_frames measurements
        self._tan_xy: deque[tuple[float, float]] = deque(maxlen=max(1, self.config.slant_frames * max(k, 1)))
        self._persp_cache: tuple[float, float] | None = None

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
        return float(np.clip(np.mean(vals), 0.0, 1.5)) if vals else math.nan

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

    def _reference(self, t_s: float):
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

    def update(self, gray: np.ndarray, t_s: float, fixation_xy: tuple[float, float], slant_rate_rad_s: float | None) -> LoomingEstimate:
        cfg, n = self.config, self.window_px
        spec = window_spectrum(gray, fixation_xy, n, cfg)
        if not spec.valid:
            self.reset()
            return LoomingEstimate.invalid(t_s, spec.reason, self.name, extras={"contrast": spec.contrast})
        rate = None if slant_rate_rad_s is None else float(slant_rate_rad_s)
        # Static slant: from perspective once measured, else from the texture (warm-started).
        p_slant, p_tilt = self._perspective_slant()
        tex_slant = math.nan
        if math.isfinite(p_slant):
            slant_static, tilt = p_slant, p_tilt
            self._slant_prev = None
        else:
            prev = self._slant_prev
            sl = spectral_slant(spec, iterations=1 if prev is not None else 3, init=prev)
            self._slant_prev = sl if sl.valid else None
            slant_static, tilt = sl.slant_rad, sl.tilt_rad
            tex_slant = sl.slant_rad
        slant = self._fused_slant(t_s, slant_static, math.nan, rate)
        extras: dict[str, Any] = {"contrast": spec.contrast, "fine_ratio": spec.fine_ratio, "slant_texture_rad": tex_slant}
        # Relative linear texture density (crossings per pixel across the tilt, the D_min
        # of NOTES.md): 1 at the first frame of a run, then R / R_first.  Scales as R.
        density = 1.0
        k_frame = self._frames
        self._frames += 1
        every = self._persp_every
        subs = tuple(sub_window_spectra(gray, fixation_xy, n, cfg)) if every and k_frame % every == 0 else ()
        if not self._hist:
            self._hist.append(_Past(t_s, spec, slant_static, tilt, rate, sub_specs=subs))
            return LoomingEstimate.invalid(t_s, "need a second frame", self.name, slant_rad=slant, tilt_rad=tilt, density=density, extras=extras)
        ref = self._reference(t_s)
        x = t_s - ref.t_s
        wmax = spec.grid.dft / n - 1e-6
        rho0 = self._rotation_rate * x if math.isfinite(self._rotation_rate) else 0.0
        if math.isfinite(self._looming):
            guesses = [1.0 + self._looming * x]
        else:  # no prediction yet: a coarse search over scale and rotation, then refine
            s0, rho0 = _coarse_scale_rotation(ref.spec, spec)
            guesses = [math.exp(s0), None]
        m = None
        enlarged_outside = False
        for g in guesses:
            ms = math.exp(m.log_scale) if g is None else g
            ms = min(max(ms, 0.6), wmax)
            spec_b = window_spectrum(gray, fixation_xy, n, cfg, ms, check=False) if abs(ms - 1.0) > 1e-3 else spec
            if not spec_b.valid:
                # The enlarged window leaves the image.  The plain window would see a
                # smaller surface patch than the reference and bias the scale low, so
                # no estimate is better than a wrong one.
                enlarged_outside = True
                break
            m = match_spectra(ref.spec, spec_b, math.log(ms), rho0 if g is not None else m.rotation_rad, cfg.iterations)
            if not m.valid:
                break
        self._hist.append(_Past(t_s, spec, slant_static, tilt, rate, sub_specs=subs))
        if enlarged_outside:
            return LoomingEstimate.invalid(
                t_s, "the window enlarged by the expected magnification leaves the image (fixation too near the border)",
                self.name, slant_rad=slant, tilt_rad=tilt, density=math.nan, extras=extras,
            )
        assert m is not None
        if not m.valid or m.corr < cfg.min_match_corr:
            reason = m.reason if not m.valid else f"frames do not match (spectral correlation {m.corr:.2f} < {cfg.min_match_corr})"
            self._looming = math.nan
            self._rotation_rate = math.nan
            while len(self._hist) > 1:
                self._hist.popleft()
            return LoomingEstimate.invalid(t_s, reason, self.name, slant_rad=slant, tilt_rad=tilt, density=math.nan, extras=extras)
        # Log range ratio ln(R_ref / R_now): the across-tilt strain (the D_min term, no
        # foreshortening change), i.e. the corrected eq. (13) in integrated form.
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
                motion_slant = float(np.clip(math.atan(2.0 * r / abs(delta)) + 0.5 * delta, 0.0, 1.45))
                # turning away (delta > 0) compresses along the tilt: the least strain is along it
                tilt = psi if delta < 0 else (psi + math.pi / 2) % math.pi
        elif cfg.use_image_slant_rate and r > cfg.strain_noise and math.isfinite(tilt):
            d_tilt = abs((tilt - psi + math.pi / 2) % math.pi - math.pi / 2)
            ell = m.log_scale - r if d_tilt < math.pi / 4 else m.log_scale + r
        else:
            ell = m.log_scale
        txy = (math.nan, math.nan)
        if every and not math.isfinite(motion_slant):
            if ref.sub_specs:
                txy = perspective_tan_slant(list(ref.sub_specs), gray, fixation_xy, n, cfg, m.log_scale, self.camera.focal_px)
            n_finite = sum(1 for q in self._tan_xy if math.isfinite(q[0]))
            self._tan_xy.append(txy)
            if math.isfinite(txy[0]) or n_finite != sum(1 for q in self._tan_xy if math.isfinite(q[0])):
                self._persp_cache = None  # the set of measurements changed
            p_slant, p_tilt = self._perspective_slant()
            if math.isfinite(p_slant):
                slant_static, tilt = p_slant, p_tilt
                extras["tan_slant_xy"] = (math.tan(p_slant) * math.cos(p_tilt), math.tan(p_slant) * math.sin(p_tilt))
        slant = slant_static if math.isfinite(p_slant) and not math.isfinite(motion_slant) else self._fused_slant(t_s, slant_static, motion_slant, rate)
        log_range = ref.log_range + ell
        density = math.exp(-log_range)
        self._hist[-1] = _Past(t_s, spec, slant_static, tilt, rate, motion_slant, subs, txy, log_range)
        L = math.expm1(ell) / x  # looming_from_log_range_ratios for one baseline
        self._looming = L
        self._rotation_rate = m.rotation_rad / x
        conf_match = (m.corr - cfg.min_match_corr) / (1.0 - cfg.min_match_corr)
        conf = float(np.clip(conf_match, 0.0, 1.0) * min(1.0, spec.contrast / (5.0 * cfg.min_contrast)))
        extras.update({"strain_pq": (round(m.strain_p, 5), round(m.strain_q, 5)), "log_scale": round(m.log_scale, 5), "corr": m.corr, "baseline_s": x, "log_range_ratio": ell, "rotation_rad": m.rotation_rad})
        dt = t_s - self._hist[-2].t_s
        return LoomingEstimate(
            t_s=t_s, looming_per_s=L, slant_rad=slant, tilt_rad=tilt, valid=True, confidence=conf,
            density=density, log_scale_step=float(math.log1p(L * dt)) if L * dt > -1 else math.nan,
            method=self.name, extras=extras,
        )
