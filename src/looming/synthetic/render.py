"""Exact, anti-aliased rendering of textured planes.

Each pixel is the box integral, over the pixel's square, of the texture seen
through the plane-to-image homography.  The integral is taken by
``supersample x supersample`` sub-samples per pixel; each sub-sample reads the
texture (bilinear) from the mip level whose texel matches the sub-sample's
footprint, blending the two nearest levels (trilinear), so that the result does
not alias when the texture is minified.  With the texture magnified (the usual
case in the experiments) level 0 alone is read and the only approximation is
the sub-sampling of the box integral.

Optional camera effects (defocus blur, gain/offset, Gaussian noise, quantisation
to ``2**bits`` grey levels) are applied afterwards by :func:`apply_effects`;
named cameras (today's sharp one, the paper's) are in :mod:`looming.synthetic.cameras`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..core.geometry import Camera, CameraPose, Plane, homography_image_from_plane, undistort_pixels
from ..core.results import LoomingError
from .textures import Texture

__all__ = ["CameraEffects", "render_plane", "apply_effects", "texture_from_image_homography", "to_uint8"]

_BORDER = {"reflect": cv2.BORDER_REFLECT, "wrap": cv2.BORDER_WRAP}


@dataclass(frozen=True)
class CameraEffects:
    """Camera effects applied after rendering.

    Attributes
    ----------
    blur_sigma_px : float
        Gaussian defocus blur (standard deviation in pixels; 0 for none).
    gain, offset : float
        ``out = gain * in + offset`` on the 0..1 scale.
    noise_sigma : float
        Standard deviation of additive Gaussian noise on the 0..1 scale
        (8 grey levels of 255 is ``8/255``).
    clip : bool
        Clip to 0..1 afterwards.
    quantization_bits : int or None
        Round to ``2**bits`` evenly spaced grey levels on 0..1 after clipping
        (8: a frame grabber's 256 levels, ``k / 255``); None keeps the float image.
        Quantisation needs ``clip``.
    """

    blur_sigma_px: float = 0.0
    gain: float = 1.0
    offset: float = 0.0
    noise_sigma: float = 0.0
    clip: bool = True
    quantization_bits: int | None = None

    def __post_init__(self) -> None:
        for name in ("blur_sigma_px", "noise_sigma"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise LoomingError(f"camera effects: {name} must be finite and >= 0, got {v!r}")
        for name in ("gain", "offset"):
            if not np.isfinite(getattr(self, name)):
                raise LoomingError(f"camera effects: {name} must be finite, got {getattr(self, name)!r}")
        b = self.quantization_bits
        if b is not None:
            if isinstance(b, bool) or not isinstance(b, (int, np.integer)) or not 1 <= b <= 16:
                raise LoomingError(f"camera effects: quantization_bits must be an integer in 1..16 or None, got {b!r}")
            if not self.clip:
                raise LoomingError("camera effects: quantization_bits needs clip=True (levels cover 0..1)")


def _pyramid(texture: Texture) -> list[np.ndarray]:
    """Mip pyramid by 2 x 2 area averaging, cached on the texture object."""
    cache = texture.__dict__.get("_mip")
    if cache is not None:
        return cache
    levels = [texture.image]
    while min(levels[-1].shape) >= 16:
        prev = levels[-1]
        h, w = prev.shape
        levels.append(cv2.resize(prev, (max(1, w // 2), max(1, h // 2)), interpolation=cv2.INTER_AREA))
    texture.__dict__["_mip"] = levels  # a cache, not part of the frozen value
    return levels


def texture_from_image_homography(camera: Camera, texture: Texture, plane: Plane, pose: CameraPose | None = None) -> np.ndarray:
    """3 x 3 map from image pixels ``(x, y, 1)`` to texture pixels ``(u, v, 1)``.

    Texture coordinate ``(s, t) = (0, 0)`` mm (the plane's origin) is the centre
    of the texture image.
    """
    H = homography_image_from_plane(camera, plane, pose)
    h, w = texture.image.shape
    m = texture.mm_per_px
    A = np.array([[1.0 / m, 0.0, (w - 1) / 2.0], [0.0, 1.0 / m, (h - 1) / 2.0], [0.0, 0.0, 1.0]])
    return A @ np.linalg.inv(H)


def render_plane(
    camera: Camera,
    texture: Texture,
    plane: Plane,
    pose: CameraPose | None = None,
    supersample: int = 4,
    roi: tuple[int, int, int, int] | None = None,
    background: float = 0.5,
    effects: CameraEffects | None = None,
    rng: np.random.Generator | int | None = None,
    distortion: np.ndarray | tuple[float, ...] | None = None,
) -> np.ndarray:
    """Render ``texture`` printed on ``plane`` as seen by ``camera`` at ``pose``.

    Parameters
    ----------
    camera : Camera
    texture : Texture
    plane : Plane
        World plane; texture coordinates in mm, origin at the texture centre.
    pose : CameraPose, optional
        Camera pose (identity: camera at the world origin looking along +z).
    supersample : int
        Sub-samples per pixel side (>= 1; 4 or more for the experiments).
    roi : (x0, y0, x1, y1), optional
        Render only this rectangle; the rest of the frame is ``background``.
    background : float
        Grey value where the ray misses the plane (or outside ``roi``).
    effects : CameraEffects, optional
        Blur, gain/offset and noise applied afterwards.
    rng : Generator, int or None
        Randomness for the noise.
    distortion : array-like, optional
        Lens distortion of the camera (OpenCV's coefficients ``k1 k2 p1 p2
        [k3 ...]`` with ``camera.K``): each sub-sample of the distorted image
        reads the scene along the ray of its undistorted position
        (:func:`looming.core.geometry.undistort_pixels`), so the rendering is the distorted
        camera's exactly (the mip level ignores the distortion's local scale).

    Returns
    -------
    ndarray, float32 (height, width) on the scale 0..1.
    """
    if not isinstance(supersample, (int, np.integer)) or supersample < 1:
        raise LoomingError(f"supersample must be an integer >= 1, got {supersample!r}")
    G = texture_from_image_homography(camera, texture, plane, pose)
    x0, y0, x1, y1 = roi if roi is not None else (0, 0, camera.width, camera.height)
    x0, y0 = max(0, int(x0)), max(0, int(y0))
    x1, y1 = min(camera.width, int(x1)), min(camera.height, int(y1))
    out = np.full(camera.shape, background, dtype=np.float32)
    if x1 <= x0 or y1 <= y0:
        return out
    s = int(supersample)
    sub = (np.arange(s) + 0.5) / s - 0.5
    xs = (np.arange(x0, x1)[:, None] + sub[None, :]).reshape(-1)
    ys = (np.arange(y0, y1)[:, None] + sub[None, :]).reshape(-1)
    if distortion is not None:
        # the distorted sub-sample positions -> where their rays meet an ideal camera's image
        Xg, Yg = np.meshgrid(xs, ys)
        und = undistort_pixels(np.stack([Xg.ravel(), Yg.ravel()], axis=1), camera.K, np.asarray(distortion, dtype=np.float64))
        X, Y = und[:, 0].reshape(Xg.shape), und[:, 1].reshape(Xg.shape)
    else:
        # the sub-sample grid as a row and a column (broadcast: the same numbers as a meshgrid, less memory)
        X, Y = xs[None, :], ys[:, None]
    det_g = abs(np.linalg.det(G))
    levels = _pyramid(texture)
    border = _BORDER[texture.border]
    if distortion is None:
        # den (below) is linear in (x, y): its extremes over the rectangle are at the corners.
        den_ext = np.array([G[2, 0] * x + G[2, 1] * y + G[2, 2] for x in (xs[0], xs[-1]) for y in (ys[0], ys[-1])])
    else:
        den_all = G[2, 0] * X + G[2, 1] * Y
        den_all += G[2, 2]
        den_ext = np.array([den_all.min(), den_all.max()])
    same_sign = bool(np.all(den_ext > 0) or np.all(den_ext < 0))
    # the texture magnified everywhere: level 0 alone, with weight 1 (what the blend gives)
    magnified = same_sign and np.sqrt(det_g / np.abs(den_ext).min() ** 3) / s <= 1.0
    # Rays that do not meet the plane in front of the camera see the background.
    check_hits = distortion is not None or not _all_rays_hit_plane(camera, plane, pose, xs, ys)
    # Bands of output rows, each small enough for its temporaries to stay in the CPU's cache
    # (every step is per sub-sample, and each pixel's mean is over its own sub-samples: the
    # numbers are those of the whole rectangle at once, only sooner).
    w = x1 - x0
    band = max(1, _BAND_SUBSAMPLES // (s * s * w))
    for r0 in range(0, y1 - y0, band):
        r1 = min(y1 - y0, r0 + band)
        Yb = Y[r0 * s : r1 * s]
        Xb = X[r0 * s : r1 * s] if X.shape[0] > 1 else X
        acc = _sample(G, Xb, Yb, det_g, levels, border, s, magnified)
        if check_hits:
            acc = np.where(_rays_hit_plane(camera, plane, pose, Xb, Yb), acc, np.float32(background))
        out[y0 + r0 : y0 + r1, x0:x1] = _block_mean(acc, r1 - r0, s, w)
    if effects is not None:
        out = apply_effects(out, effects, rng)
    return out


#: sub-samples per band of rows (float64 temporaries of about 1 MB)
_BAND_SUBSAMPLES = 1 << 17


def _sample(
    G: np.ndarray, X: np.ndarray, Y: np.ndarray, det_g: float, levels: list[np.ndarray], border: int, s: int, magnified: bool,
) -> np.ndarray:
    """The texture at the sub-samples ``(X, Y)`` (a row and a column, or two grids): bilinear on
    level 0 where ``magnified``, else trilinear between the two mip levels matching each footprint."""
    # (in place where a temporary would be made: the same operations in the same order)
    den = G[2, 0] * X + G[2, 1] * Y
    den += G[2, 2]
    U = G[0, 0] * X + G[0, 1] * Y
    U += G[0, 2]
    U /= den
    V = G[1, 0] * X + G[1, 1] * Y
    V += G[1, 2]
    V /= den
    if not magnified:
        # Magnified throughout this band: level 0 with weight 1, what the blend below gives. The
        # footprint is largest where |den| is least; one within rounding of 1 (or infinite, den 0)
        # takes the blend, as the whole frame did.
        with np.errstate(divide="ignore", invalid="ignore"):
            magnified = bool(np.sqrt(det_g / np.abs(den).min() ** 3) / s < 1.0 - 1e-9)
    if magnified:
        mapx, mapy = _texel_map(U, 1.0, in_place=True), _texel_map(V, 1.0, in_place=True)
        return cv2.remap(levels[0], mapx, mapy, interpolation=cv2.INTER_LINEAR, borderMode=border)
    # Footprint of one sub-sample in texture pixels: sqrt of the Jacobian's area scale.
    # d(u,v)/d(x,y) for a homography: |det J| = |det G| / den^3.
    footprint = np.sqrt(det_g / np.abs(den) ** 3) / s
    lod = np.log2(np.maximum(footprint, 1e-12))
    lod = np.clip(lod, 0.0, len(levels) - 1)
    acc = np.zeros(den.shape, dtype=np.float32)
    lo = np.floor(lod).astype(int)
    frac = (lod - lo).astype(np.float32)
    one_minus = 1.0 - frac
    for k in range(int(lo.min()), int(min(lo.max() + 1, len(levels) - 1)) + 1):
        wk = np.where(lo == k, one_minus, 0.0) + np.where(lo == k - 1, frac, 0.0)
        if not np.any(wk > 0):
            continue
        scale = 2.0**k
        mapx, mapy = _texel_map(U, scale), _texel_map(V, scale)
        sample = cv2.remap(levels[k], mapx, mapy, interpolation=cv2.INTER_LINEAR, borderMode=border)
        acc += wk.astype(np.float32, copy=False) * sample
    return acc


def _texel_map(U: np.ndarray, scale: float, in_place: bool = False) -> np.ndarray:
    """``((U + 0.5) / scale - 0.5)`` as float32, the coordinate on a mip level of ``scale``
    (one temporary, not three; none with ``in_place``, which overwrites ``U``)."""
    if in_place:
        U += 0.5
        t = U
    else:
        t = U + 0.5
    if scale != 1.0:  # (x / 1.0 is x)
        t /= scale
    t -= 0.5
    return t.astype(np.float32)


def _block_mean(acc: np.ndarray, h: int, s: int, w: int) -> np.ndarray:
    """``acc.reshape(h, s, w, s).mean(axis=(1, 3))``, the pixels' means of their ``s x s`` sub-samples,
    with NumPy's own float32 sums in NumPy's order (each row of sub-samples, then the rows) taken as
    ``s * s`` strided additions: the same numbers, five times sooner.  Sizes where NumPy orders its
    sums otherwise (``s`` of 8 or more: pairwise; ``w`` of 1) go to NumPy."""
    if s == 1 or s >= 8 or w == 1:
        return acc.reshape(h, s, w, s).mean(axis=(1, 3))
    a = acc.reshape(h, s, w, s)

    def row_sum(i: int) -> np.ndarray:
        r = a[:, i, :, 0].copy()
        for j in range(1, s):
            r += a[:, i, :, j]
        return r

    total = row_sum(0)
    for i in range(1, s):
        total += row_sum(i)
    total += np.float32(0.0)  # NumPy's sums start from +0: -0 becomes +0, nothing else changes
    return (total.astype(np.float64) / (s * s)).astype(np.float32)


def _all_rays_hit_plane(camera: Camera, plane: Plane, pose: CameraPose | None, xs: np.ndarray, ys: np.ndarray) -> bool:
    """Whether every ray through the grid ``xs x ys`` meets the plane in front of the camera
    (the ray parameter's denominator is linear in x and y: the corners decide)."""
    pose = pose or CameraPose()
    n_cam = pose.R_cam_from_world @ plane.normal
    o_cam = pose.R_cam_from_world @ (plane.origin - pose.center_world)
    num = float(n_cam @ o_cam)
    den = np.array([n_cam[0] * (x - camera.cx) / camera.focal_px + n_cam[1] * (y - camera.cy) / camera.focal_px + n_cam[2]
                    for x in (xs[0], xs[-1]) for y in (ys[0], ys[-1])])
    return bool(num != 0 and np.all(den * num > 0))


def _rays_hit_plane(camera: Camera, plane: Plane, pose: CameraPose | None, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    pose = pose or CameraPose()
    n_cam = pose.R_cam_from_world @ plane.normal
    o_cam = pose.R_cam_from_world @ (plane.origin - pose.center_world)
    dx = (X - camera.cx) / camera.focal_px
    dy = (Y - camera.cy) / camera.focal_px
    denom = n_cam[0] * dx + n_cam[1] * dy + n_cam[2]
    num = float(n_cam @ o_cam)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = num / denom
    return np.isfinite(lam) & (lam > 0)


def apply_effects(img: np.ndarray, effects: CameraEffects, rng: np.random.Generator | int | None = None) -> np.ndarray:
    """Defocus blur, then gain and offset, then Gaussian noise; clipped to 0..1; then
    rounded to ``2**quantization_bits`` levels when set (float32 values ``k / (2**bits - 1)``)."""
    out = np.asarray(img, dtype=np.float32)
    if effects.blur_sigma_px > 0:
        out = cv2.GaussianBlur(out, (0, 0), sigmaX=float(effects.blur_sigma_px), borderType=cv2.BORDER_REFLECT)
    out = out * np.float32(effects.gain) + np.float32(effects.offset)
    if effects.noise_sigma > 0:
        gen = np.random.default_rng(rng)
        out = out + gen.normal(0.0, effects.noise_sigma, out.shape).astype(np.float32)
    if effects.clip:
        out = np.clip(out, 0.0, 1.0)
    if effects.quantization_bits is not None:
        top = np.float32(2**int(effects.quantization_bits) - 1)
        out = np.rint(out * top) / top
    return out.astype(np.float32)


def to_uint8(img: np.ndarray) -> np.ndarray:
    """0..1 float image to uint8 (rounded, clipped)."""
    return np.clip(np.rint(np.asarray(img) * 255.0), 0, 255).astype(np.uint8)
