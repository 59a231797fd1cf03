"""Looming from ECC affine alignment of the window (``cv2.findTransformECC``).

The enhanced correlation coefficient (Evangelidis and Psarakis 2008) is
maximised over an affine warp ``x' = A x + t`` that carries the earlier window
onto the newer frame, coarse to fine on a Gaussian pyramid: on the coarsest
level from each of a small grid of starting warps (scales and rotations about
the window centre), keeping the best correlation; the warp of a coarser level,
its translation doubled, starts the next.  The linear
magnification is the square root of the area ratio,

.. math:: s = \\ln \\sqrt{\\det A},

which a rotation or a shear leaves alone.  ECC is invariant to gain and offset
of the brightness.

References
----------
G. D. Evangelidis and E. Z. Psarakis, "Parametric image alignment using
enhanced correlation coefficient maximization", IEEE TPAMI 30(10), 2008.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..core.results import LoomingError
from ..core.validate import check_ranges
from .common import ScaleStep, ScaleStepMethod, central_window, pyramid

__all__ = ["EccAffineConfig", "ecc_log_scale", "EccAffineMethod"]


@dataclass(frozen=True)
class EccAffineConfig:
    """Configuration of :class:`EccAffineMethod`.

    Attributes
    ----------
    levels : int
        Pyramid levels (1: single scale).
    iterations : int
        ECC iterations per level at most.
    eps : float
        Stop a level when the correlation coefficient improves by less than this.
    gauss_filt_size : int
        Odd size of the Gaussian applied to both patches before alignment
        (OpenCV's ECC default is 5; here it is applied to the patches with their
        margin, and ECC's own filter is off).
    min_contrast : float
        Below this standard deviation of the window (0..1 grey) nothing is aligned.
    min_correlation : float
        A final correlation coefficient below this: invalid.
    init_scales, init_rotations_deg : tuple of float
        Grid of starting warps (scale x rotation about the window centre) tried
        on the coarsest level.  ECC's capture range is about the size of the
        texture's grain: from the identity alone it fails on fine random texture
        at 10 % expansion or a 5 degree roll per frame.  The grid covers
        expansions up to about 35 % and rolls up to about 10 degrees per frame.
    margin_px : int
        Pixels of the newer frame read beyond the window each side (the warped
        window may reach outside it).
    scheme : str
        See :func:`looming.baselines.common.looming_from_log_scale`.
    """

    levels: int = 3
    iterations: int = 50
    eps: float = 1e-5
    gauss_filt_size: int = 5
    min_contrast: float = 0.01
    min_correlation: float = 0.5
    init_scales: tuple[float, ...] = (1.0, 1.12, 1.25)
    init_rotations_deg: tuple[float, ...] = (0.0, -6.0, 6.0)
    margin_px: int = 16
    scheme: str = "constant_speed"

    def __post_init__(self) -> None:
        check_ranges(self, {"levels": (1, 8), "iterations": (1, 1000), "eps": (0.0, 1.0), "gauss_filt_size": (0, 31), "min_contrast": (0.0, 1.0),
                            "min_correlation": (-1.0, 1.0), "init_scales": (0.2, 5.0), "init_rotations_deg": (-180.0, 180.0), "margin_px": (0, 512)})
        if self.gauss_filt_size > 1 and self.gauss_filt_size % 2 == 0:
            raise LoomingError(f"gauss_filt_size must be odd (or 0/1 for none), got {self.gauss_filt_size}")


def _ecc(template: np.ndarray, image: np.ndarray, W: np.ndarray, criteria: tuple) -> tuple[float, np.ndarray]:
    """One ``cv2.findTransformECC`` (affine, no smoothing); ``(nan, W)`` when it does not converge."""
    try:
        rho, W_out = cv2.findTransformECC(template, image, W.copy(), cv2.MOTION_AFFINE, criteria, None, 1)
    except cv2.error:
        return math.nan, W
    return float(rho), W_out


def ecc_log_scale(prev_patch: np.ndarray, cur_patch: np.ndarray, window_px: int, config: EccAffineConfig = EccAffineConfig()) -> ScaleStep:
    """Log magnification of the central window from ``prev_patch`` to ``cur_patch`` by ECC affine alignment.

    Parameters
    ----------
    prev_patch, cur_patch : ndarray, float32 (N, N)
        The same square of two frames (window plus margin), centred on the fixated point.
    window_px : int
        Side of the template window (the centre of ``prev_patch``).
    config : EccAffineConfig

    Returns
    -------
    ScaleStep
        ``log_scale = ln sqrt(det A)``; ``extras`` hold the warp and the correlation.
    """
    if prev_patch.shape != cur_patch.shape or prev_patch.ndim != 2:
        raise LoomingError(f"patches must be equal 2-D arrays, got {prev_patch.shape} and {cur_patch.shape}")
    if config.gauss_filt_size > 1:
        # Smooth the whole patches here rather than inside ECC: ECC would smooth the
        # cropped template with a mirrored border, unlike the newer frame, which
        # biases ln m by about -3e-4 per frame.
        g = (int(config.gauss_filt_size), int(config.gauss_filt_size))
        prev_patch = cv2.GaussianBlur(prev_patch, g, 0)
        cur_patch = cv2.GaussianBlur(cur_patch, g, 0)
    template = np.ascontiguousarray(central_window(prev_patch, window_px))
    if float(template.std()) < config.min_contrast:
        return ScaleStep.invalid(f"too little contrast in the window (std {float(template.std()):.3g} < {config.min_contrast:g})")
    tpl_pyr = pyramid(template, config.levels)
    inp_pyr = pyramid(np.ascontiguousarray(cur_patch, dtype=np.float32), len(tpl_pyr))
    top = len(tpl_pyr) - 1
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, config.iterations, config.eps)
    # Coarsest level: ECC from every guess of the grid (scale x rotation about the window
    # centre); the warp of highest correlation goes on to the finer levels.
    c_t = (tpl_pyr[top].shape[0] - 1) / 2.0
    c_i = (inp_pyr[top].shape[0] - 1) / 2.0
    best: tuple[float, np.ndarray] | None = None
    for sc in config.init_scales:
        for rot_deg in config.init_rotations_deg:
            a = math.radians(rot_deg)
            A0 = sc * np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
            W0 = np.hstack([A0, (np.array([c_i, c_i]) - A0 @ np.array([c_t, c_t]))[:, None]]).astype(np.float32)
            rho, W1 = _ecc(tpl_pyr[top], inp_pyr[top], W0, criteria)
            if math.isfinite(rho) and (best is None or rho > best[0]):
                best = (rho, W1)
    failed_levels: list[int] = []
    if best is None:
        failed_levels.append(top)
        W = np.array([[1.0, 0.0, c_i - c_t], [0.0, 1.0, c_i - c_t]], dtype=np.float32)
        rho = math.nan
    else:
        rho, W = best
    for level in range(top - 1, -1, -1):
        W = W.copy()
        W[:, 2] *= 2.0
        rho_l, W_l = _ecc(tpl_pyr[level], inp_pyr[level], W, criteria)
        if math.isfinite(rho_l):
            rho, W = rho_l, W_l
        else:
            # ECC gives up when the correlation falls (fine texture blurred away on a coarse
            # level invites it): keep the warp so far and go on to the next finer level.
            failed_levels.append(level)
            rho = math.nan
    if 0 in failed_levels:
        return ScaleStep.invalid("ECC did not converge on the finest level", failed_levels=failed_levels)
    A = W[:, :2].astype(np.float64)
    det = float(np.linalg.det(A))
    if not det > 0:
        return ScaleStep.invalid("ECC affine warp folds over (det <= 0)")
    if not rho >= config.min_correlation:
        return ScaleStep.invalid(f"ECC correlation {rho:.2f} below {config.min_correlation:g}")
    s = 0.5 * math.log(det)
    rot = math.atan2(A[1, 0] - A[0, 1], A[0, 0] + A[1, 1])
    extras = {"correlation": float(rho), "warp": W.astype(float).tolist(), "rotation_rad": rot, "failed_levels": failed_levels}
    return ScaleStep(s, confidence=float(np.clip(rho, 0.0, 1.0)), extras=extras)


class EccAffineMethod(ScaleStepMethod):
    """Streaming ECC affine looming (registry name ``"ecc_affine"``); options: :class:`EccAffineConfig`."""

    name = "ecc_affine"
    config_cls = EccAffineConfig

    def measure(self, prev_state: np.ndarray, cur_state: np.ndarray) -> ScaleStep:
        return ecc_log_scale(prev_state, cur_state, self.window_px, self.config)
