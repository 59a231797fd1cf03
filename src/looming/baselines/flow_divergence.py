"""Looming from the divergence of dense optical flow (OpenCV DIS, preset medium).

Dense optical flow ``(u, v)`` from the earlier window to the newer is computed
by DIS (Kroeger et al. 2016), an affine field

.. math:: u = u_0 + a_{11} x + a_{12} y, \\qquad v = v_0 + a_{21} x + a_{22} y

is fitted to it by least squares over the window (coordinates from the
fixated point), and the divergence ``div = a_11 + a_22`` gives the linear
magnification.  For a pure expansion ``x -> m x`` the flow is ``(m - 1) x``,
so ``div = 2 (m - 1)`` and

.. math:: s = \\ln m = \\ln\\left(1 + \\tfrac{1}{2}\\,\\mathrm{div}\\right),

exact for an expansion of any size.  Under a rotation by ``omega`` the
affine part has trace ``2 (cos(omega) - 1)``, so the divergence reads a roll
as a contraction (``scale_from="det"`` uses ``ln sqrt(det(I + A))`` instead,
which a rotation leaves alone).

References
----------
T. Kroeger, R. Timofte, D. Dai and L. Van Gool, "Fast optical flow using dense
inverse search", ECCV 2016.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..core.results import LoomingError
from ..core.validate import check_choice, check_ranges
from .common import ScaleStep, ScaleStepMethod

__all__ = ["FlowDivergenceConfig", "affine_fit_to_flow", "flow_divergence_log_scale", "FlowDivergenceMethod"]

_PRESETS = {"ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST, "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST, "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}


@dataclass(frozen=True)
class FlowDivergenceConfig:
    """Configuration of :class:`FlowDivergenceMethod`.

    Attributes
    ----------
    preset : {"medium", "fast", "ultrafast"}
        DIS preset.
    scale_from : {"divergence", "det"}
        ``ln(1 + div/2)`` (default) or ``ln sqrt(det(I + A))`` of the affine part.
    fit_border_px : int
        Flow within this many pixels of the window's edge is left out of the fit
        (DIS is unreliable where texture enters or leaves the window).
    robust_iterations : int
        Re-fits after dropping flow vectors whose residual exceeds
        ``3 x 1.4826 x MAD`` (0: plain least squares).
    min_contrast : float
        Below this standard deviation of the window (0..1 grey) there is no flow to fit.
    margin_px : int
        Pixels read beyond the window each side; flow is computed over the
        whole patch and fitted over the window.
    scheme : str
        See :func:`looming.baselines.common.looming_from_log_scale`.
    """

    preset: str = "medium"
    scale_from: str = "divergence"
    fit_border_px: int = 8
    robust_iterations: int = 2
    min_contrast: float = 0.01
    margin_px: int = 16
    scheme: str = "constant_speed"

    def __post_init__(self) -> None:
        check_choice("preset", self.preset, tuple(_PRESETS))
        check_choice("scale_from", self.scale_from, ("divergence", "det"))
        check_ranges(self, {"fit_border_px": (0, 256), "robust_iterations": (0, 20), "min_contrast": (0.0, 1.0), "margin_px": (0, 512)})


def affine_fit_to_flow(flow: np.ndarray, center_xy: tuple[float, float], mask: np.ndarray | None = None, robust_iterations: int = 0) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares affine field ``flow(x) ~ t + A (x - c)`` over the masked pixels.

    Parameters
    ----------
    flow : ndarray (H, W, 2)
        Displacement in pixels.
    center_xy : (float, float)
        Origin ``c`` of the coordinates.
    mask : ndarray of bool (H, W), optional
    robust_iterations : int
        Re-fits after dropping outliers (``3 x 1.4826 x MAD`` of the residual norm).

    Returns
    -------
    A : ndarray (2, 2)
        The affine part (velocity gradient); ``trace(A)`` is the divergence.
        NaN when fewer than 6 vectors remain.
    t : ndarray (2,)
        The flow at ``c``.
    inlier_fraction : float
    """
    h, w = flow.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w]
    sel = np.ones((h, w), bool) if mask is None else mask.astype(bool)
    sel &= np.all(np.isfinite(flow), axis=2)
    x = (xs[sel] - center_xy[0]).astype(np.float64)
    y = (ys[sel] - center_xy[1]).astype(np.float64)
    f = flow[sel].astype(np.float64)
    D = np.stack([np.ones_like(x), x, y], axis=1)
    keep = np.ones(len(x), bool)
    coef = np.full((3, 2), np.nan)
    for it in range(robust_iterations + 1):
        if keep.sum() < 6:
            break
        coef, *_ = np.linalg.lstsq(D[keep], f[keep], rcond=None)
        if it == robust_iterations:
            break
        r = np.linalg.norm(f - D @ coef, axis=1)
        med = np.median(r[keep])
        mad = 1.4826 * np.median(np.abs(r[keep] - med)) + 1e-9
        keep = r <= med + 3.0 * mad
    A = coef[1:, :].T  # rows: (du/dx, du/dy), (dv/dx, dv/dy)
    return A, coef[0], float(keep.mean()) if len(keep) else 0.0


def flow_divergence_log_scale(prev_patch: np.ndarray, cur_patch: np.ndarray, window_px: int, config: FlowDivergenceConfig = FlowDivergenceConfig(), dis: "cv2.DISOpticalFlow | None" = None) -> ScaleStep:
    """Log magnification of the central window from the divergence of DIS flow.

    Parameters
    ----------
    prev_patch, cur_patch : ndarray, float32 (N, N) on 0..1
        The same square of two frames (window plus margin), centred on the fixated point.
    window_px : int
        Side of the window over which the affine field is fitted.
    config : FlowDivergenceConfig
    dis : cv2.DISOpticalFlow, optional
        A flow object to reuse (created from ``config.preset`` when None).
    """
    if prev_patch.shape != cur_patch.shape or prev_patch.ndim != 2:
        raise LoomingError(f"patches must be equal 2-D arrays, got {prev_patch.shape} and {cur_patch.shape}")
    n = prev_patch.shape[0]
    m = (n - window_px) // 2
    inner = prev_patch[m : m + window_px, m : m + window_px]
    if float(inner.std()) < config.min_contrast:
        return ScaleStep.invalid(f"too little contrast in the window (std {float(inner.std()):.3g} < {config.min_contrast:g})")
    if dis is None:
        dis = cv2.DISOpticalFlow_create(_PRESETS[config.preset])
    # DIS works on 8-bit images: stretch the two patches by one common linear map first.
    lo = float(min(prev_patch.min(), cur_patch.min()))
    hi = float(max(prev_patch.max(), cur_patch.max()))
    k = 255.0 / max(hi - lo, 1e-6)
    a8 = np.clip((prev_patch - lo) * k + 0.5, 0, 255).astype(np.uint8)
    b8 = np.clip((cur_patch - lo) * k + 0.5, 0, 255).astype(np.uint8)
    flow = dis.calc(a8, b8, None)
    mask = np.zeros((n, n), bool)
    b = m + config.fit_border_px
    if n - 2 * b < 8:
        return ScaleStep.invalid(f"window of {window_px} px leaves too little to fit after a {config.fit_border_px} px border")
    mask[b : n - b, b : n - b] = True
    c = (n - 1) / 2.0
    A, t, inl = affine_fit_to_flow(flow, (c, c), mask, config.robust_iterations)
    if not np.all(np.isfinite(A)):
        return ScaleStep.invalid("too few flow vectors for an affine fit")
    div = float(A[0, 0] + A[1, 1])
    if config.scale_from == "divergence":
        arg = 1.0 + 0.5 * div
        if arg <= 0:
            return ScaleStep.invalid(f"flow divergence {div:.3g} is below -2")
        s = math.log(arg)
    else:
        det = float(np.linalg.det(np.eye(2) + A))
        if det <= 0:
            return ScaleStep.invalid("affine fit to the flow folds over (det <= 0)")
        s = 0.5 * math.log(det)
    curl = float(A[1, 0] - A[0, 1])
    extras = {"divergence": div, "curl": curl, "inlier_fraction": inl, "flow_center_px": [float(t[0]), float(t[1])]}
    return ScaleStep(s, confidence=inl, extras=extras)


class FlowDivergenceMethod(ScaleStepMethod):
    """Streaming flow-divergence looming (registry name ``"flow_divergence"``); options: :class:`FlowDivergenceConfig`."""

    name = "flow_divergence"
    config_cls = FlowDivergenceConfig

    def __init__(self, camera, window_px, config=None, **options):  # noqa: ANN001
        super().__init__(camera, window_px, config, **options)
        self._dis = cv2.DISOpticalFlow_create(_PRESETS[self.config.preset])

    def measure(self, prev_state: np.ndarray, cur_state: np.ndarray) -> ScaleStep:
        return flow_divergence_log_scale(prev_state, cur_state, self.window_px, self.config, self._dis)
