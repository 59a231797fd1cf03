"""Tracking a fixated surface point from frame to frame, and finding it again after a loss.

:func:`track_fixation` follows the point by pyramidal Lucas-Kanade on
corners around it, a forward-backward check, and a homography (or affine,
or similarity) RANSAC fit whose value at the point is its new position.  The
patch may expand, rotate and change brightness: each frame is normalised by
the mean and standard deviation of the region around the point before
tracking.  When the fit fails the point is *lost*; :func:`reacquire_fixation`
finds it again by ORB matching against the last frame in which it was
tracked.  :class:`FixationTracker` strings the two together for a stream;
:func:`choose_fixation` picks a point to start from.

References
----------
Lucas, B. D. and Kanade, T. (1981). An iterative image registration technique
with an application to stereo vision.  Bouguet, J.-Y. (2000). Pyramidal
implementation of the Lucas Kanade feature tracker.  Kalal, Z. et al. (2010).
Forward-backward error: automatic detection of tracking failures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from ..core.geometry import Camera
from ..core.results import LoomingError

__all__ = [
    "TrackerConfig",
    "TrackStep",
    "normalise_brightness",
    "track_fixation",
    "reacquire_fixation",
    "choose_fixation",
    "FixationTracker",
]


@dataclass(frozen=True)
class TrackerConfig:
    """Knobs of the fixation tracker.

    Attributes
    ----------
    patch_px : int
        Side of the square around the fixation point in which corners are
        tracked (>= 24).  Smaller follows the point more locally under
        perspective; larger holds more corners.
    search_px : int
        Largest motion of the point from one frame to the next that is
        followed (the tracker works in a crop of ``patch_px + 2 search_px``).
    max_points : int
        Most corners tracked per frame.
    min_inliers : int
        Fewer RANSAC inliers than this marks the point lost.
    min_inlier_fraction : float
        Inliers over forward-backward-consistent points below this marks the
        point lost (the fit does not describe the patch).
    quality : float
        ``qualityLevel`` of ``cv2.goodFeaturesToTrack``.
    min_distance_px : float
        Least distance between corners.
    lk_win_px : int
        Lucas-Kanade window side (odd).
    lk_levels : int
        Pyramid levels above the base (3 follows ~ 30 px per frame).
    fb_max_px : float
        Largest forward-backward error of a kept point.
    ransac_px : float
        RANSAC inlier threshold.
    model : str
        ``"homography"`` (default: exact for a locally planar surface, so the
        point does not drift under perspective), ``"affine"`` or ``"similarity"``.
    max_log_scale_step : float
        A fitted per-frame ``|ln scale|`` above this is taken as a failure.
    reacquire : bool
        Try to find a lost point again by ORB matching.
    orb_features : int
        ORB features detected in the whole frame when re-acquiring.
    reacquire_min_inliers : int
        Inliers needed to accept a re-acquisition.
    """

    patch_px: int = 160
    search_px: int = 96
    max_points: int = 200
    min_inliers: int = 10
    min_inlier_fraction: float = 0.5
    quality: float = 0.01
    min_distance_px: float = 5.0
    lk_win_px: int = 21
    lk_levels: int = 3
    fb_max_px: float = 1.0
    ransac_px: float = 1.5
    model: str = "homography"
    max_log_scale_step: float = 0.5
    reacquire: bool = True
    orb_features: int = 2000
    reacquire_min_inliers: int = 15

    def __post_init__(self) -> None:
        if self.patch_px < 24:
            raise LoomingError(f"patch_px must be >= 24, got {self.patch_px!r}")
        if self.model not in ("homography", "affine", "similarity"):
            raise LoomingError(f"tracker model must be 'homography', 'affine' or 'similarity', got {self.model!r}")
        if self.min_inliers < 3:
            raise LoomingError(f"min_inliers must be >= 3, got {self.min_inliers!r}")
        if self.lk_win_px < 5 or self.lk_win_px % 2 == 0:
            raise LoomingError(f"lk_win_px must be odd and >= 5, got {self.lk_win_px!r}")


@dataclass(frozen=True)
class TrackStep:
    """Where the fixation point went from one frame to the next.

    Attributes
    ----------
    xy : (float, float)
        New position in pixels (NaN when lost).
    valid : bool
    reason : str
        Why the point was lost (empty when valid).
    scale : float
        Linear magnification of the patch (sqrt of the fitted determinant).
    rotation_rad : float
        Rotation of the patch in the image.
    n_points : int
        Corners that passed the forward-backward check.
    n_inliers : int
        RANSAC inliers.
    """

    xy: tuple[float, float]
    valid: bool
    reason: str = ""
    scale: float = math.nan
    rotation_rad: float = math.nan
    n_points: int = 0
    n_inliers: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {
            "xy": [float(self.xy[0]), float(self.xy[1])] if self.valid else None,
            "valid": self.valid,
            "reason": self.reason,
            "scale": self.scale if math.isfinite(self.scale) else None,
            "rotation_rad": self.rotation_rad if math.isfinite(self.rotation_rad) else None,
            "n_points": self.n_points,
            "n_inliers": self.n_inliers,
        }

    @staticmethod
    def lost(reason: str, n_points: int = 0, n_inliers: int = 0) -> "TrackStep":
        return TrackStep(xy=(math.nan, math.nan), valid=False, reason=reason, n_points=n_points, n_inliers=n_inliers)



def normalise_brightness(gray: np.ndarray, center_xy: tuple[float, float], size_px: int) -> np.ndarray:
    """``uint8`` image with the square of side ``size_px`` around ``center_xy`` at mean 128, std 40.

    A gain and offset of the frame (exposure, illumination) cancel, so that
    Lucas-Kanade, which assumes constant brightness, sees the same patch.
    """
    h, w = gray.shape
    half = size_px // 2
    x, y = int(round(center_xy[0])), int(round(center_xy[1]))
    region = gray[max(0, y - half) : min(h, y + half + 1), max(0, x - half) : min(w, x + half + 1)]
    if region.size == 0:
        region = gray
    mean = float(np.mean(region))
    std = float(np.std(region))
    out = 128.0 + 40.0 * (gray - mean) / max(std, 1e-6)
    return np.clip(out, 0, 255).astype(np.uint8)


def _patch_mask(shape: tuple[int, int], center_xy: tuple[float, float], size_px: int) -> np.ndarray | None:
    h, w = shape
    half = size_px // 2
    x, y = int(round(center_xy[0])), int(round(center_xy[1]))
    x0, x1 = max(0, x - half), min(w, x + half + 1)
    y0, y1 = max(0, y - half), min(h, y + half + 1)
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    mask = np.zeros(shape, dtype=np.uint8)
    mask[y0:y1, x0:x1] = 255
    return mask


def _fit(src: np.ndarray, dst: np.ndarray, model: str, ransac_px: float) -> tuple[np.ndarray | None, np.ndarray]:
    if model == "homography":
        Hm, inl = cv2.findHomography(src, dst, cv2.RANSAC, ransac_px, maxIters=2000, confidence=0.995)
        if Hm is None or inl is None:
            return None, np.zeros(len(src), dtype=bool)
        return Hm, inl.ravel().astype(bool)
    fn = cv2.estimateAffine2D if model == "affine" else cv2.estimateAffinePartial2D
    A, inl = fn(src, dst, method=cv2.RANSAC, ransacReprojThreshold=ransac_px, maxIters=2000, confidence=0.995)
    if A is None or inl is None:
        return None, np.zeros(len(src), dtype=bool)
    return A, inl.ravel().astype(bool)


def _apply_fit(A: np.ndarray, xy: tuple[float, float]) -> tuple[float, float]:
    p = A @ np.array([xy[0], xy[1], 1.0])
    if A.shape[0] == 3:
        return (float(p[0] / p[2]), float(p[1] / p[2]))
    return (float(p[0]), float(p[1]))


def _local_linear(A: np.ndarray, xy: tuple[float, float]) -> np.ndarray:
    """The 2 x 2 Jacobian of the fitted map at ``xy``."""
    if A.shape[0] == 2:
        return A[:, :2]
    x, y = xy
    d = A[2, 0] * x + A[2, 1] * y + A[2, 2]
    u, v = _apply_fit(A, xy)
    return np.array([[A[0, 0] - u * A[2, 0], A[0, 1] - u * A[2, 1]], [A[1, 0] - v * A[2, 0], A[1, 1] - v * A[2, 1]]]) / d


def _scale_rotation(M: np.ndarray) -> tuple[float, float]:
    det = float(np.linalg.det(M))
    scale = math.sqrt(abs(det)) if det > 0 else math.nan
    rot = math.atan2(M[1, 0] - M[0, 1], M[0, 0] + M[1, 1])
    return scale, rot


def track_fixation(
    prev_gray: np.ndarray, gray: np.ndarray, prev_xy: tuple[float, float], config: TrackerConfig | None = None
) -> TrackStep:
    """Follow the surface point at ``prev_xy`` in ``prev_gray`` into ``gray``.

    Corners in the ``patch_px`` square around the point are tracked by
    pyramidal Lucas-Kanade forwards and backwards; those whose round trip
    misses by more than ``fb_max_px`` are dropped; an affine (or similarity)
    map is fitted by RANSAC, and its value at ``prev_xy`` is the new position.
    Both frames are brightness-normalised on the region around the point.

    Parameters
    ----------
    prev_gray, gray : ndarray (H, W) float
        Consecutive grey frames (any scale; only contrast matters).
    prev_xy : (float, float)
        Fixation point in ``prev_gray``, pixels.
    config : TrackerConfig, optional

    Returns
    -------
    TrackStep
        ``valid=False`` with a reason when the point is lost.
    """
    cfg = config or TrackerConfig()
    h, w = gray.shape
    # work in a crop around the point: the patch plus the largest motion followed
    r = cfg.patch_px // 2 + cfg.search_px
    cx, cy = int(round(prev_xy[0])), int(round(prev_xy[1]))
    x0, y0 = max(0, cx - r), max(0, cy - r)
    crop = (slice(y0, min(h, cy + r + 1)), slice(x0, min(w, cx + r + 1)))
    local_xy = (prev_xy[0] - x0, prev_xy[1] - y0)
    off = np.array([x0, y0], dtype=np.float32)
    norm_size = 2 * cfg.patch_px
    a = normalise_brightness(prev_gray[crop], local_xy, norm_size)
    b = normalise_brightness(gray[crop], local_xy, norm_size)
    mask = _patch_mask(a.shape, local_xy, cfg.patch_px)
    if mask is None:
        return TrackStep.lost("fixation point at the image border")
    p0 = cv2.goodFeaturesToTrack(a, maxCorners=cfg.max_points, qualityLevel=cfg.quality, minDistance=cfg.min_distance_px, mask=mask, blockSize=7)
    if p0 is None or len(p0) < cfg.min_inliers:
        n = 0 if p0 is None else len(p0)
        return TrackStep.lost(f"too little texture to track ({n} corners < {cfg.min_inliers})", n_points=n)
    p0 = p0.astype(np.float32)  # crop coordinates until the fit
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    lk = dict(winSize=(cfg.lk_win_px, cfg.lk_win_px), maxLevel=cfg.lk_levels, criteria=crit)
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(a, b, p0, None, **lk)
    if p1 is None:
        return TrackStep.lost("optical flow failed")
    p0r, st2, _ = cv2.calcOpticalFlowPyrLK(b, a, p1, None, **lk)
    fb = np.linalg.norm((p0r - p0).reshape(-1, 2), axis=1)
    ok = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb < cfg.fb_max_px)
    p0, p1 = p0 + off, p1 + off
    inside = (p1[:, 0, 0] >= 0) & (p1[:, 0, 0] <= w - 1) & (p1[:, 0, 1] >= 0) & (p1[:, 0, 1] <= h - 1)
    ok &= inside
    n_ok = int(ok.sum())
    if n_ok < cfg.min_inliers:
        return TrackStep.lost(f"too few corners followed ({n_ok} < {cfg.min_inliers})", n_points=n_ok)
    src, dst = p0[ok].reshape(-1, 2), p1[ok].reshape(-1, 2)
    A, inl = _fit(src, dst, cfg.model, cfg.ransac_px)
    n_in = int(inl.sum())
    if A is None or n_in < cfg.min_inliers:
        return TrackStep.lost(f"no consistent motion of the patch ({n_in} inliers < {cfg.min_inliers})", n_ok, n_in)
    if n_in < cfg.min_inlier_fraction * n_ok:
        return TrackStep.lost(f"patch motion is inconsistent ({n_in} of {n_ok} corners agree)", n_ok, n_in)
    scale, rot = _scale_rotation(_local_linear(A, prev_xy))
    if not math.isfinite(scale) or abs(math.log(scale)) > cfg.max_log_scale_step:
        return TrackStep.lost(f"implausible scale change {scale:.3g} in one frame", n_ok, n_in)
    xy = _apply_fit(A, prev_xy)
    if not (0 <= xy[0] <= w - 1 and 0 <= xy[1] <= h - 1):
        return TrackStep.lost("fixation point left the image", n_ok, n_in)
    return TrackStep(xy=xy, valid=True, scale=scale, rotation_rad=rot, n_points=n_ok, n_inliers=n_in)


def _orb_features(u8: np.ndarray, n: int, mask: np.ndarray | None = None) -> tuple[list, np.ndarray | None]:
    orb = cv2.ORB_create(nfeatures=n, scaleFactor=1.2, nlevels=8, edgeThreshold=15, patchSize=15, fastThreshold=5)
    return orb.detectAndCompute(u8, mask)


def reacquire_fixation(
    ref_gray: np.ndarray, ref_xy: tuple[float, float], gray: np.ndarray, config: TrackerConfig | None = None
) -> TrackStep:
    """Find the point ``ref_xy`` of ``ref_gray`` again anywhere in ``gray``.

    ORB features of the ``2 patch_px`` square around the point in the
    reference are matched (Lowe's ratio test) against ORB features of the
    whole new frame; a similarity fitted by RANSAC maps the point.  ORB is
    invariant to rotation and, through its pyramid, to scale, so the point is
    found again after the camera has moved on while it was lost.
    """
    cfg = config or TrackerConfig()
    h, w = gray.shape
    a = normalise_brightness(ref_gray, ref_xy, 2 * cfg.patch_px)
    b = cv2.equalizeHist(normalise_brightness(gray, ((w - 1) / 2, (h - 1) / 2), max(h, w)))
    a = cv2.equalizeHist(a)
    mask = _patch_mask(a.shape, ref_xy, 2 * cfg.patch_px)
    ka, da = _orb_features(a, max(200, cfg.orb_features // 4), mask)
    kb, db = _orb_features(b, cfg.orb_features)
    if da is None or db is None or len(ka) < cfg.reacquire_min_inliers or len(kb) < cfg.reacquire_min_inliers:
        return TrackStep.lost("fixation lost: no features to re-acquire it")
    matches = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(da, db, k=2)
    good = [m[0] for m in matches if len(m) == 2 and m[0].distance < 0.8 * m[1].distance]
    if len(good) < cfg.reacquire_min_inliers:
        return TrackStep.lost(f"fixation lost: {len(good)} matches < {cfg.reacquire_min_inliers}", n_points=len(good))
    src = np.float32([ka[m.queryIdx].pt for m in good])
    dst = np.float32([kb[m.trainIdx].pt for m in good])
    A, inl = _fit(src, dst, "similarity", 3.0)
    n_in = int(inl.sum())
    if A is None or n_in < cfg.reacquire_min_inliers:
        return TrackStep.lost(f"fixation lost: {n_in} consistent matches < {cfg.reacquire_min_inliers}", len(good), n_in)
    scale, rot = _scale_rotation(A[:, :2])
    xy = _apply_fit(A, ref_xy)
    if not math.isfinite(scale) or not (0 <= xy[0] <= w - 1 and 0 <= xy[1] <= h - 1):
        return TrackStep.lost("fixation lost: re-acquired point outside the image", len(good), n_in)
    return TrackStep(xy=xy, valid=True, scale=scale, rotation_rad=rot, n_points=len(good), n_inliers=n_in)


def choose_fixation(gray: np.ndarray, window_px: int, search_frac: float = 0.25, camera: Camera | None = None) -> tuple[float, float]:
    """The most textured window near the image centre (``--fixation auto``).

    The score of a candidate centre is the mean squared Sobel gradient over
    the ``window_px`` square around it (after normalising the frame's
    contrast), times ``1 - 0.5 (d / d_max)^2`` where ``d`` is the distance to
    the principal point: texture wins, and the centre breaks ties.
    Candidates lie within ``search_frac`` of the image size of the principal
    point and keep the window inside the image.

    Parameters
    ----------
    gray : ndarray (H, W) float
    window_px : int
        Window side in pixels (<= the image size).
    search_frac : float
        Half-width of the search region as a fraction of the image size, in (0, 0.5].
    camera : Camera, optional
        Gives the principal point (the image centre otherwise).

    Returns
    -------
    (x, y) in pixels.
    """
    h, w = gray.shape
    if window_px > min(h, w):
        raise LoomingError(f"window_px={window_px} does not fit in a {w} x {h} image")
    cx, cy = camera.principal_point if camera is not None else ((w - 1) / 2.0, (h - 1) / 2.0)
    g = gray.astype(np.float32)
    g = (g - g.mean()) / max(float(g.std()), 1e-6)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    energy = cv2.boxFilter(gx * gx + gy * gy, -1, (window_px, window_px), normalize=True, borderType=cv2.BORDER_REFLECT)
    half = window_px / 2.0
    rx, ry = search_frac * w, search_frac * h
    step = max(2, window_px // 8)
    # a grid through the principal point, inside the search region, keeping the window in the image
    xs = cx + step * np.arange(-int(rx // step), int(rx // step) + 1)
    ys = cy + step * np.arange(-int(ry // step), int(ry // step) + 1)
    xs = xs[(xs >= half - 0.5) & (xs <= w - half - 0.5)]
    ys = ys[(ys >= half - 0.5) & (ys <= h - half - 0.5)]
    if xs.size == 0 or ys.size == 0:
        return (float(cx), float(cy))
    X, Y = np.meshgrid(xs, ys)
    e = energy[np.clip(np.round(Y).astype(int), 0, h - 1), np.clip(np.round(X).astype(int), 0, w - 1)]
    d2 = ((X - cx) / max(rx, 1.0)) ** 2 + ((Y - cy) / max(ry, 1.0)) ** 2
    score = (e + 1e-6) * (1.0 - 0.5 * np.minimum(d2, 2.0) / 2.0)  # a flat frame: the candidate nearest the centre
    i = int(np.argmax(score))
    return (float(X.flat[i]), float(Y.flat[i]))



@dataclass
class _TrackState:
    prev_gray: np.ndarray | None = None
    xy: tuple[float, float] | None = None
    ref_gray: np.ndarray | None = None  # last frame in which the point was tracked
    ref_xy: tuple[float, float] | None = None
    lost: bool = False
    history: list = field(default_factory=list)


class FixationTracker:
    """Streaming tracker of one surface point, with re-acquisition after a loss.

    Parameters
    ----------
    fixation_xy : (float, float)
        The point in the first frame.
    config : TrackerConfig, optional

    Notes
    -----
    ``update(gray)`` returns a :class:`TrackStep`: the first call returns the
    starting point itself; afterwards the tracked point, or ``valid=False``
    with the reason while lost.  Each lost frame tries to re-acquire the point
    against the last frame in which it was tracked.
    """

    def __init__(self, fixation_xy: tuple[float, float], config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self.start_xy = (float(fixation_xy[0]), float(fixation_xy[1]))
        self.reset()

    def reset(self) -> None:
        self._s = _TrackState()

    @property
    def xy(self) -> tuple[float, float] | None:
        """Current position (None while lost or before the first frame)."""
        return None if self._s.lost else self._s.xy

    def update(self, gray: np.ndarray) -> TrackStep:
        s, cfg = self._s, self.config
        h, w = gray.shape
        if s.prev_gray is None and s.ref_gray is None:
            x, y = self.start_xy
            if not (0 <= x <= w - 1 and 0 <= y <= h - 1):
                raise LoomingError(f"fixation point ({x:g}, {y:g}) lies outside the {w} x {h} image")
            s.prev_gray, s.xy, s.ref_gray, s.ref_xy = gray, self.start_xy, gray, self.start_xy
            return TrackStep(xy=self.start_xy, valid=True, scale=1.0, rotation_rad=0.0)
        if not s.lost:
            step = track_fixation(s.prev_gray, gray, s.xy, cfg)
            if not step.valid:
                s.lost = True
                s.prev_gray = None
                step = TrackStep.lost(f"fixation lost: {step.reason}", step.n_points, step.n_inliers)
        else:
            step = reacquire_fixation(s.ref_gray, s.ref_xy, gray, cfg) if cfg.reacquire else TrackStep.lost("fixation lost")
            if step.valid:
                s.lost = False
        if step.valid:
            s.prev_gray, s.xy, s.ref_gray, s.ref_xy = gray, step.xy, gray, step.xy
        return step


