"""Direct time to contact from brightness derivatives (Horn, Fang and Masaki 2007).

For a camera translating along its optical axis towards a plane, the motion
field is radial about the focus of expansion.  With image coordinates
``(x, y)`` taken from the fixated point (the focus of expansion when the camera
closes on what it fixates) and the radial gradient ``G = x E_x + y E_y``, the
brightness-constancy constraint ``E_x u + E_y v + E_t = 0`` becomes, per pixel,

.. math:: G \\, (C + P x + Q y) + E_t = 0,

with ``C = -W/Z_0`` the looming at the fixated point (Horn et al., case 3:
planar surface of any orientation, translation along the optical axis; case 1,
``P = Q = 0``, is the fronto-parallel plane).  Least squares over the window
gives ``(C, P, Q)`` without any correspondence or optical flow.

The constraint is linear in the displacement, so it holds only for motions
of a pixel or so.  Expansions above about 2 % per frame move the edge of a
200 px window by more than that; here the estimate is refined coarse to fine:
on a small Gaussian pyramid, the newer frame is warped back by the motion
estimated so far and the residual ``(C, P, Q)`` is estimated again.  The
exact finite motion of this model (camera advancing by ``a Z_0`` towards the
plane ``Z = Z_0 + p X + q Y``) is the homography

.. math:: x' = \\frac{x}{\\alpha + b_x x + b_y y}, \\qquad \\alpha = 1 - a, \\;
          (b_x, b_y) = \\frac{a}{f} (p, q),

a group under composition, so the increments compose exactly; the per-frame
linear magnification at the fixated point is ``1/alpha`` and the log scale
``s = -ln(alpha)``.

Horn et al. treat translation only; a camera that also rolls about its axis
by ``omega`` adds ``omega (x E_y - y E_x)`` to the constraint, which
``model="planar_roll"`` (not the default) estimates too, the warp then being
``x' = R(omega) x / (alpha + b.x)`` (still a group).

References
----------
B. K. P. Horn, Y. Fang and I. Masaki, "Time to contact relative to a planar
surface", IEEE Intelligent Vehicles Symposium, 2007, pp. 68-74.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..core.results import LoomingError
from ..core.validate import check_choice, check_ranges
from .common import ScaleStep, ScaleStepMethod, central_window, pyramid

__all__ = ["MODELS", "HornConfig", "horn_log_scale", "HornMethod"]

MODELS = ("planar", "fronto", "planar_roll")


@dataclass(frozen=True)
class HornConfig:
    """Configuration of :class:`HornMethod`.

    Attributes
    ----------
    model : {"planar", "fronto", "planar_roll"}
        ``"planar"``: unknowns ``(C, P, Q)`` (Horn et al. case 3, any plane);
        ``"fronto"``: ``C`` only (case 1, plane perpendicular to the axis);
        ``"planar_roll"``: ``(C, P, Q)`` and a roll rate ``omega`` about the
        optical axis, ``+ omega (x E_y - y E_x)`` in the constraint (an
        extension: Horn et al. treat translation only).
    levels : int
        Pyramid levels (1: single scale, valid for expansions of about 2 %
        per frame or less with a 200 px window).
    iterations : int
        Warp / re-estimate iterations per level at most.
    tol : float
        Stop iterating a level when the update of ``C`` and of ``P x, Q y`` at
        the window edge is below this.
    blur_sigma_px : float
        Gaussian pre-smoothing (px) before differentiating (0: none).
    min_gradient : float
        Below this RMS brightness gradient (0..1 grey per px) the window is
        called textureless.
    max_abs_log_scale : float
        A result beyond this per-frame ``|ln m|`` is called diverged.
    init_scales : tuple of float
        Starting expansions tried on the coarsest level; the one that ends with
        the smallest brightness residual is refined further.  From 1.0 alone
        the pyramid fails on fine random texture at 25 % expansion per frame.
    margin_px : int
        Pixels read beyond the window each side, so that the warp can pull
        texture in from outside (rotation, contraction).
    scheme : str
        See :func:`looming.baselines.common.looming_from_log_scale`.
    focal_px : float or None
        Focal length, used only to report slant from ``(P, Q)`` (None: no slant).
    """

    model: str = "planar"
    levels: int = 3
    iterations: int = 8
    tol: float = 2e-5
    blur_sigma_px: float = 1.0
    min_gradient: float = 1e-3
    max_abs_log_scale: float = math.log(2.0)
    init_scales: tuple[float, ...] = (1.0, 1.12, 1.25)
    margin_px: int = 16
    scheme: str = "constant_speed"
    focal_px: float | None = None

    def __post_init__(self) -> None:
        check_choice("model", self.model, MODELS)
        check_ranges(self, {"levels": (1, 8), "iterations": (1, 100), "tol": (0.0, 1.0), "blur_sigma_px": (0.0, 20.0), "min_gradient": (0.0, 1.0),
                            "max_abs_log_scale": (0.01, 3.0), "init_scales": (0.2, 5.0), "margin_px": (0, 512), "focal_px": (1e-6, 1e9)})


def _centred_grid(n: int, level: int, c0: float) -> tuple[np.ndarray, np.ndarray]:
    """Full-resolution coordinates, centred on ``c0``, of the pixels of an ``n x n`` level-``level`` image.

    ``cv2.pyrDown`` puts pixel ``i`` of level ``l`` on pixel ``2^l i`` of level 0.
    """
    g = (2.0**level) * np.arange(n, dtype=np.float64) - c0
    return np.meshgrid(g, g)


def _warp_level(cur_l: np.ndarray, H: np.ndarray, n_win: int, level: int, c0_win: float, c0_patch: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample level ``level`` of the newer patch at ``H x`` for every pixel ``x`` of that level's window.

    ``H`` acts on full-resolution coordinates centred on the fixated point.
    Returns the warped window and a mask of the samples inside the patch.
    """
    k = 2.0**level
    X, Y = _centred_grid(n_win, level, c0_win)
    den = H[2, 0] * X + H[2, 1] * Y + H[2, 2]
    mx = ((H[0, 0] * X + H[0, 1] * Y + H[0, 2]) / den + c0_patch) / k
    my = ((H[1, 0] * X + H[1, 1] * Y + H[1, 2]) / den + c0_patch) / k
    n = cur_l.shape[0]
    ok = (mx >= 0) & (mx <= n - 1) & (my >= 0) & (my <= n - 1) & (den > 0)
    out = cv2.remap(cur_l, mx.astype(np.float32), my.astype(np.float32), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out, ok


def _residual_motion(prev: np.ndarray, cur_w: np.ndarray, ok: np.ndarray, X: np.ndarray, Y: np.ndarray, model: str) -> tuple[np.ndarray, float, float]:
    """Least-squares ``(C, P, Q, omega)`` of ``G (C + P x + Q y) + omega (x E_y - y E_x) + E_t = 0`` on one pyramid level.

    ``X, Y`` are the pixels' centred coordinates in this level's units; the
    unknowns not in ``model`` are 0.  Returns the parameters, the RMS gradient
    and the RMS of ``E_t`` over the used pixels.
    """
    # brightness derivatives: central differences of the mean of the two images, their difference (Horn's averaging)
    mean = 0.5 * (prev + cur_w)
    ex = np.zeros_like(mean)
    ey = np.zeros_like(mean)
    ex[:, 1:-1] = 0.5 * (mean[:, 2:] - mean[:, :-2])
    ey[1:-1, :] = 0.5 * (mean[2:, :] - mean[:-2, :])
    sel = ok.copy()
    sel[0, :] = sel[-1, :] = sel[:, 0] = sel[:, -1] = False
    if not sel.any():
        return np.zeros(4), 0.0, 0.0
    x, y = X[sel], Y[sel]
    G = x * ex[sel] + y * ey[sel]
    rhs = -(cur_w[sel] - prev[sel]).astype(np.float64)
    if model == "fronto":
        A = G[:, None]
    elif model == "planar":
        A = np.stack([G, G * x, G * y], axis=1)
    else:  # planar_roll: a rotation by omega moves (x, y) by omega (-y, x)
        A = np.stack([G, G * x, G * y, x * ey[sel] - y * ex[sel]], axis=1)
    AtA = A.T @ A
    if not np.trace(AtA) > 0:
        return np.zeros(4), 0.0, float(np.sqrt(np.mean(rhs**2)))
    theta = np.linalg.solve(AtA + 1e-12 * np.trace(AtA) * np.eye(A.shape[1]), A.T @ rhs)
    theta = np.concatenate([theta, np.zeros(4 - len(theta))])  # (C, P, Q, omega)
    grad_rms = float(np.sqrt(np.mean(ex[sel] ** 2 + ey[sel] ** 2)))
    et_rms = float(np.sqrt(np.mean(rhs**2)))
    return theta, grad_rms, et_rms


def _refine_level(
    prev_l: np.ndarray, cur_l: np.ndarray, H: np.ndarray, level: int, c0_win: float, c0_patch: float, config: HornConfig
) -> tuple[np.ndarray | None, float, float, float, int]:
    """Warp / re-estimate iterations on one pyramid level.

    Returns ``(H or None if diverged, RMS gradient, RMS E_t at the start, RMS E_t at the end, iterations)``.
    """
    k = 2.0**level
    n_win = prev_l.shape[0]
    X, Y = _centred_grid(n_win, level, c0_win)
    X, Y = X / k, Y / k  # this level's units
    half = c0_win / k
    grad_rms = et_first = et_rms = math.nan
    n = 0
    for n in range(1, config.iterations + 1):
        cur_w, ok = _warp_level(cur_l, H, n_win, level, c0_win, c0_patch)
        (C, P, Q, w), grad_rms, et_rms = _residual_motion(prev_l, cur_w, ok, X, Y, config.model)
        if n == 1:
            et_first = et_rms
        # the residual motion x -> R(w) x (1 + C + P x + Q y) as an exact member of the warp group
        cw, sw = math.cos(w), math.sin(w)
        H = H @ np.array([[cw, -sw, 0.0], [sw, cw, 0.0], [-P / k, -Q / k, 1.0 - C]])
        det2 = float(np.linalg.det(H[:2, :2]))
        if not det2 > 0 or not np.all(np.isfinite(H)):
            return None, grad_rms, et_first, et_rms, n
        H = H / math.sqrt(det2)  # keep the upper-left block a pure rotation
        if H[2, 2] <= 0:
            return None, grad_rms, et_first, et_rms, n
        if max(abs(C), abs(P) * half, abs(Q) * half, abs(w) * half) < config.tol:
            break
    return H, grad_rms, et_first, et_rms, n


def horn_log_scale(prev_patch: np.ndarray, cur_patch: np.ndarray, window_px: int, config: HornConfig = HornConfig()) -> ScaleStep:
    """Log magnification of the central window from ``prev_patch`` to ``cur_patch`` by Horn's direct method.

    Parameters
    ----------
    prev_patch, cur_patch : ndarray, float32 (N, N)
        The same square of two frames, the window of ``window_px`` plus a margin
        each side, centred on the fixated point.
    window_px : int
        Side of the window over which the constraint is summed.
    config : HornConfig

    Returns
    -------
    ScaleStep
        ``log_scale = -ln(alpha)``; slant and tilt from ``(P, Q)`` when
        ``config.focal_px`` is set and the model is planar.
    """
    if prev_patch.shape != cur_patch.shape or prev_patch.ndim != 2 or prev_patch.shape[0] != prev_patch.shape[1]:
        raise LoomingError(f"patches must be equal squares, got {prev_patch.shape} and {cur_patch.shape}")
    check_choice("model", config.model, MODELS)
    if config.blur_sigma_px > 0:
        prev_patch = cv2.GaussianBlur(prev_patch, (0, 0), config.blur_sigma_px)
        cur_patch = cv2.GaussianBlur(cur_patch, (0, 0), config.blur_sigma_px)
    win = central_window(prev_patch, window_px)
    gy, gx = np.gradient(win)
    grad0 = float(np.sqrt(np.mean(gx * gx + gy * gy)))
    if not grad0 >= config.min_gradient:
        return ScaleStep.invalid(f"too little brightness gradient in the window (RMS {grad0:.2g} < {config.min_gradient:g})")
    prev_pyr = pyramid(win, config.levels)
    top = len(prev_pyr) - 1
    cur_pyr = pyramid(cur_patch, top + 1)
    c0_win, c0_patch = (window_px - 1) / 2.0, (cur_patch.shape[0] - 1) / 2.0
    # Coarsest level: refine from each starting expansion, keep the best-aligned.
    best = None
    et0 = math.nan
    for m0 in config.init_scales:
        H0 = np.diag([1.0, 1.0, 1.0 / m0])
        H, grad_rms, et_first, et_rms, n = _refine_level(prev_pyr[top], cur_pyr[top], H0, top, c0_win, c0_patch, config)
        if not math.isfinite(et0):
            et0 = et_first  # misalignment before any motion is removed, for the confidence
        if H is not None and (best is None or et_rms < best[3]):
            best = (H, grad_rms, et_first, et_rms, n)
    if best is None:
        return ScaleStep.invalid("Horn estimate diverged")
    H, grad_rms, _, et_rms, n_iter = best
    for level in range(top - 1, -1, -1):
        H, grad_rms, _, et_rms, n = _refine_level(prev_pyr[level], cur_pyr[level], H, level, c0_win, c0_patch, config)
        n_iter += n
        if H is None:
            return ScaleStep.invalid("Horn estimate diverged", iterations=n_iter)
    if not grad_rms >= config.min_gradient:
        return ScaleStep.invalid(f"too little brightness gradient in the window (RMS {grad_rms:.2g} < {config.min_gradient:g})")
    s = -math.log(H[2, 2])
    if abs(s) > config.max_abs_log_scale:
        return ScaleStep.invalid(f"Horn estimate diverged (|ln m| = {abs(s):.2f})", iterations=n_iter)
    slant = tilt = math.nan
    if config.model != "fronto" and config.focal_px and abs(1.0 - H[2, 2]) > 1e-6:
        # b = a (p, q) / f with a = 1 - alpha (module docstring); depth Z = Z0 + p X + q Y.
        p, q = config.focal_px * H[2, :2] / (1.0 - H[2, 2])
        slant = math.atan(math.hypot(p, q))
        tilt = math.atan2(q, p)  # direction in which depth grows, as plane_from_slant_tilt's tilt_rad
    conf = 0.0 if not et0 > 0 else float(np.clip(1.0 - (et_rms / et0) ** 2, 0.0, 1.0))
    extras = {
        "iterations": n_iter, "grad_rms": grad_rms, "et_rms": et_rms, "b_x": float(H[2, 0]), "b_y": float(H[2, 1]),
        "roll_rad": math.atan2(H[1, 0], H[0, 0]),
    }
    return ScaleStep(s, confidence=conf, slant_rad=slant, tilt_rad=tilt, extras=extras)


class HornMethod(ScaleStepMethod):
    """Streaming Horn-Fang-Masaki direct time to contact (registry name ``"horn"``).

    Options are the fields of :class:`HornConfig` (e.g. ``model="fronto"``,
    ``levels=1``).  The focal length for the slant output is taken from the camera.
    """

    name = "horn"
    config_cls = HornConfig

    def __init__(self, camera, window_px, config=None, **options):  # noqa: ANN001
        super().__init__(camera, window_px, config, **options)
        if self.config.focal_px is None:
            from dataclasses import replace

            self.config = replace(self.config, focal_px=float(camera.focal_px))

    def measure(self, prev_state: np.ndarray, cur_state: np.ndarray) -> ScaleStep:
        return horn_log_scale(prev_state, cur_state, self.window_px, self.config)
