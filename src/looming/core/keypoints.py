"""Keypoint distance-ratio scale between two windows (SIFT or ORB).

The camera step of the standard lead-car time-to-contact pipeline
(:func:`keypoint_scale`, the ``keypoint_scale`` baseline's pair measurement;
:mod:`looming.baselines.keypoint_scale` documents it): detect keypoints in the
window of two frames, match their descriptors (Lowe's ratio test, mutual),
refine the later frame's positions by Lucas-Kanade, keep the matches that move
together (RANSAC similarity), and take ``ln`` of the median ratio of the
distances of the remaining pairs.  The default method's keypoint stream
(``RobustConfig.fuse_keypoints``) reads the same ratio from a keyframe's
keypoints tracked into the frame instead (:func:`tracked_scale`: pyramidal
Lucas-Kanade, checked by tracking back), with no detection in the frame.  Too
few keypoints, matches, tracks, inliers or pairs give a result without a scale
and with the reason, never a zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from .results import LoomingError
from .validate import check_choice, check_ranges

__all__ = ["KeypointConfig", "KeypointScale", "make_detector", "to_uint8_window", "detect_keypoints", "median_distance_ratio", "keypoint_scale",
           "tracked_scale"]

DETECTORS = ("sift", "orb")
OUTLIER_RULES = ("ransac", "displacement", "none")


@dataclass(frozen=True)
class KeypointConfig:
    """Options of the keypoint pair measurement (:mod:`looming.baselines.keypoint_scale` documents the method).

    Attributes
    ----------
    detector : str
        ``"sift"`` or ``"orb"``.
    n_features : int
        Keypoints kept per frame at most.
    fast_threshold : int
        ORB's FAST corner threshold (0..255 grey levels; ORB's default is 20).
    sift_contrast_threshold : float
        SIFT's contrast threshold (OpenCV's default 0.04; lower finds more
        keypoints in a small, low-contrast window).
    lk_refine : bool
        Refine each match's position in the later frame to sub-pixel by
        Lucas-Kanade from the earlier frame's keypoint (:func:`cv2.calcOpticalFlowPyrLK`,
        started at the matched keypoint; a match whose refinement moves it more
        than 1.5 px or fails is dropped).
    ratio_test : float
        Lowe's test: the nearest descriptor closer than this times the second
        nearest (1 keeps every nearest neighbour).
    max_hamming : int
        ORB matches with a larger descriptor distance (of 256 bits) are dropped.
    outliers : str
        ``"ransac"``, ``"displacement"`` or ``"none"`` (:mod:`looming.baselines.keypoint_scale`).
    ransac_px : float
        RANSAC's reprojection threshold (px).
    displacement_factor : float
        The ``"displacement"`` rule's cut, in median absolute deviations of the motion.
    ratio_mad : float
        Pair ratios beyond this many robust standard deviations of their median
        are left out of the final median (0: the plain median).
    min_matches : int
        Fewer matches (after the outlier rule) than this: invalid.
    min_pair_dist_px : float
        Pairs of keypoints closer than this in the earlier frame are not used.
    max_pairs : int
        At most this many pairs (a deterministic subsample) enter the median.
    margin_px : int
        Pixels read beyond the window each side, so that the detector (which
        leaves a border unexamined) sees the whole window; keypoints outside the
        window are dropped.
    """

    detector: str = "sift"
    n_features: int = 500
    fast_threshold: int = 20
    sift_contrast_threshold: float = 0.01
    lk_refine: bool = True
    ratio_test: float = 0.8
    max_hamming: int = 64
    outliers: str = "ransac"
    ransac_px: float = 1.0
    displacement_factor: float = 3.0
    ratio_mad: float = 3.0
    min_matches: int = 6
    min_pair_dist_px: float = 20.0
    max_pairs: int = 20000
    margin_px: int = 32

    def __post_init__(self) -> None:
        check_ranges(self, {"n_features": (8, 100000), "fast_threshold": (1, 255), "sift_contrast_threshold": (1e-4, 1.0),
                            "ratio_test": (0.1, 1.0), "max_hamming": (0, 256), "ransac_px": (0.01, 100.0),
                            "displacement_factor": (0.1, 100.0), "ratio_mad": (0.0, 100.0), "min_matches": (3, 100000),
                            "min_pair_dist_px": (0.0, 10000.0), "max_pairs": (1, 10_000_000), "margin_px": (0, 512)})
        check_choice("detector", self.detector, DETECTORS)
        check_choice("outliers", self.outliers, OUTLIER_RULES)
        if not isinstance(self.lk_refine, bool):
            raise LoomingError(f"lk_refine must be true or false, got {self.lk_refine!r}")


def make_detector(config: KeypointConfig) -> Any:
    if config.detector == "sift":
        return cv2.SIFT_create(nfeatures=config.n_features, contrastThreshold=config.sift_contrast_threshold)
    return cv2.ORB_create(nfeatures=config.n_features, fastThreshold=config.fast_threshold)


def to_uint8_window(patch: np.ndarray) -> np.ndarray:
    """``patch`` stretched to 0..255 (its own minimum to maximum) as the 8-bit image the detector and the
    trackers read."""
    lo, hi = float(patch.min()), float(patch.max())
    return np.clip((patch - lo) * (255.0 / max(hi - lo, 1e-6)) + 0.5, 0, 255).astype(np.uint8)


def detect_keypoints(patch: np.ndarray, window_px: int, config: KeypointConfig = KeypointConfig(),
                     detector: Any = None, with_image: bool = False) -> tuple:
    """The keypoints (``config.detector``) inside the central window of ``patch``.

    Returns ``(points (N, 2) in patch pixels, descriptors (N, D) or None)``: uint8
    (ORB, D = 32 bytes) or float32 (SIFT, D = 128); with ``with_image``, also the
    patch as the 8-bit image the detector saw (for ``lk_refine``).
    """
    if detector is None:
        detector = make_detector(config)
    img = to_uint8_window(patch)
    kps, desc = detector.detectAndCompute(img, None)
    if desc is None or not kps:
        return (np.zeros((0, 2)), None, img) if with_image else (np.zeros((0, 2)), None)
    pts = np.array([k.pt for k in kps], dtype=np.float64)
    m = (patch.shape[0] - window_px) / 2.0
    inside = np.all((pts >= m - 0.5) & (pts <= m + window_px - 0.5), axis=1)
    return (pts[inside], desc[inside], img) if with_image else (pts[inside], desc[inside])


def _pair_ratios(p0: np.ndarray, p1: np.ndarray, min_pair_dist_px: float, max_pairs: int) -> np.ndarray:
    """``|p1_i - p1_j| / |p0_i - p0_j|`` over the pairs at least ``min_pair_dist_px`` apart in ``p0``
    (at most ``max_pairs`` of them, a deterministic subsample)."""
    i, j = np.triu_indices(len(p0), k=1)
    if len(i) > max_pairs:
        pick = np.linspace(0, len(i) - 1, max_pairs).astype(int)
        i, j = i[pick], j[pick]
    d0 = np.linalg.norm(p0[i] - p0[j], axis=1)
    d1 = np.linalg.norm(p1[i] - p1[j], axis=1)
    ok = d0 >= min_pair_dist_px
    return d1[ok] / d0[ok]


def _robust_median(r: np.ndarray, mad: float) -> tuple[float, np.ndarray]:
    """The median of ``r``, then (``mad > 0``) the median again over the values within ``mad`` robust
    standard deviations of it; and the values the last median is over."""
    med = float(np.median(r))
    if mad > 0 and r.size >= 5:
        s = 1.4826 * float(np.median(np.abs(r - med)))
        if s > 0:
            keep = np.abs(r - med) <= mad * s
            if keep.sum() >= 3:
                r = r[keep]
                med = float(np.median(r))
    return med, r


def median_distance_ratio(p0: np.ndarray, p1: np.ndarray, min_pair_dist_px: float, max_pairs: int = 20000,
                          mad: float = 0.0) -> tuple[float, int]:
    """Median over point pairs of ``|p1_i - p1_j| / |p0_i - p0_j|`` (pairs with ``|p0_i - p0_j| >= min_pair_dist_px``);
    with ``mad > 0``, the median again over the ratios within ``mad`` robust standard deviations of the first.

    Returns ``(median ratio, number of pairs)`` (NaN, 0 when no pair qualifies).
    """
    r = _pair_ratios(p0, p1, min_pair_dist_px, max_pairs)
    if not r.size:
        return math.nan, 0
    med, r = _robust_median(r, mad)
    return med, int(r.size)


def _matches(d0: np.ndarray, d1: np.ndarray, config: KeypointConfig) -> tuple[np.ndarray, np.ndarray]:
    """Mutual nearest-neighbour matches passing the ratio test: indices into frame 0 and frame 1."""
    orb = config.detector == "orb"
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING if orb else cv2.NORM_L2)
    out0, out1 = [], []
    back = {m.queryIdx: m.trainIdx for m in matcher.match(d1, d0)}  # frame 1 -> its nearest in frame 0
    for cand in matcher.knnMatch(d0, d1, k=2):
        if not cand:
            continue
        best = cand[0]
        if len(cand) > 1 and not best.distance < config.ratio_test * cand[1].distance:
            continue
        if orb and best.distance > config.max_hamming:
            continue
        if back.get(best.trainIdx) != best.queryIdx:
            continue
        out0.append(best.queryIdx)
        out1.append(best.trainIdx)
    return np.array(out0, dtype=int), np.array(out1, dtype=int)


def _inliers(p0: np.ndarray, p1: np.ndarray, config: KeypointConfig) -> np.ndarray:
    """The matches the outlier rule keeps (a boolean mask)."""
    if config.outliers == "none" or len(p0) < 3:
        return np.ones(len(p0), bool)
    if config.outliers == "displacement":
        d = p1 - p0
        dist = np.linalg.norm(d - np.median(d, axis=0), axis=1)
        s = 1.4826 * float(np.median(dist))
        return dist <= config.displacement_factor * max(s, 0.1)
    _, mask = cv2.estimateAffinePartial2D(p0.astype(np.float32), p1.astype(np.float32), method=cv2.RANSAC,
                                          ransacReprojThreshold=config.ransac_px, maxIters=2000, confidence=0.995, refineIters=10)
    if mask is None:
        return np.zeros(len(p0), bool)
    return mask.ravel().astype(bool)


def _lk(img0: np.ndarray, img1: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``b`` refined by Lucas-Kanade from ``a`` (img0) into img1, and which refinements held."""
    p0 = a.astype(np.float32).reshape(-1, 1, 2)
    p1 = b.astype(np.float32).reshape(-1, 1, 2).copy()
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    p1, st, _ = cv2.calcOpticalFlowPyrLK(img0, img1, p0, p1, winSize=(11, 11), maxLevel=0, criteria=crit,
                                         flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    r = p1.reshape(-1, 2).astype(np.float64)
    ok = st.ravel().astype(bool) & np.all(np.isfinite(r), axis=1) & (np.linalg.norm(r - b, axis=1) <= 1.5)
    return r, ok


@dataclass(frozen=True)
class KeypointScale:
    """The log magnification of :func:`keypoint_scale` and its standard error ``std`` (the spread of the
    pairs' log ratios over the inliers); ``log_scale`` NaN with the ``reason`` when none."""

    log_scale: float
    reason: str = ""
    confidence: float = 0.0
    extras: dict[str, Any] = field(default_factory=dict)
    std: float = math.nan  # its standard error, from the spread of the pair ratios

    @property
    def valid(self) -> bool:
        return math.isfinite(self.log_scale)

    @classmethod
    def invalid(cls, reason: str, **extras: Any) -> KeypointScale:
        return cls(math.nan, reason, 0.0, dict(extras))


def keypoint_scale(prev: tuple, cur: tuple, config: KeypointConfig = KeypointConfig()) -> KeypointScale:
    """Log magnification from the keypoints of two frames (as :func:`detect_keypoints` returns them,
    optionally with the 8-bit window as a third item, which ``lk_refine`` needs): ratio-tested mutual
    matches, the sub-pixel refinement, the outlier rule, then ``s = ln`` of :func:`median_distance_ratio`."""
    (p0, d0), (p1, d1) = prev[:2], cur[:2]
    name = config.detector.upper()
    if d0 is None or d1 is None or len(p0) < config.min_matches or len(p1) < config.min_matches:
        n = min(len(p0), len(p1))
        return KeypointScale.invalid(f"too few {name} keypoints in the window ({n} < {config.min_matches})", keypoints=int(n))
    q, t = _matches(d0, d1, config)
    if len(q) < config.min_matches:
        return KeypointScale.invalid(f"too few {name} matches ({len(q)} < {config.min_matches})", matches=len(q))
    a, b = p0[q], p1[t]
    if config.lk_refine and len(prev) > 2 and len(cur) > 2:
        b, held = _lk(prev[2], cur[2], a, b)
        a, b = a[held], b[held]
        if len(a) < config.min_matches:
            return KeypointScale.invalid(f"too few {name} matches refine to sub-pixel ({len(a)} of {len(q)} < {config.min_matches})", matches=len(q))
    return _ratio_scale(a, b, config, f"{name} matches", "matched keypoints", len(q), {"matches": len(q)})


def _ratio_scale(a: np.ndarray, b: np.ndarray, config: KeypointConfig, what: str, pairs_of: str, n_of: int,
                 extras: dict[str, Any]) -> KeypointScale:
    """The outlier rule on the correspondences ``a -> b``, then ``ln`` of the robust median ratio of the
    pairs' distances (:func:`median_distance_ratio`) and its standard error; ``what`` / ``pairs_of`` name
    the correspondences in the reasons, ``n_of`` their count before the rule."""
    keep = _inliers(a, b, config)
    n_in = int(keep.sum())
    if n_in < config.min_matches:
        return KeypointScale.invalid(f"too few {what} move together ({n_in} of {n_of} < {config.min_matches})", **extras, inliers=n_in)
    r = _pair_ratios(a[keep], b[keep], config.min_pair_dist_px, config.max_pairs)
    ratio, r = _robust_median(r, config.ratio_mad) if r.size else (math.nan, r)
    if not r.size or not ratio > 0:
        return KeypointScale.invalid(f"no pair of {pairs_of} at least {config.min_pair_dist_px:g} px apart", **extras)
    # the median's standard error: the spread of the log ratios over as many independent values as inliers
    std = 1.253 * 1.4826 * float(np.median(np.abs(np.log(r / ratio)))) / math.sqrt(n_in)
    conf = min(1.0, n_in / (4.0 * config.min_matches))
    return KeypointScale(math.log(ratio), "", conf, {**extras, "inliers": n_in, "pairs": int(r.size)}, std)


def tracked_scale(key: tuple, img1: np.ndarray, config: KeypointConfig = KeypointConfig()) -> KeypointScale:
    """The log magnification from ``key``'s keypoints (:func:`detect_keypoints` with its 8-bit window) tracked
    into the 8-bit window ``img1`` by pyramidal Lucas-Kanade, kept where the track back returns within
    0.5 px; then the outlier rule and the median ratio of the pairs' distances, as :func:`keypoint_scale`."""
    if not (isinstance(key, tuple) and len(key) >= 3 and isinstance(key[2], np.ndarray)):
        raise LoomingError("key must be detect_keypoints(..., with_image=True)'s (points, descriptors, 8-bit window)")
    p0, _, img0 = key[:3]
    img1 = np.asarray(img1)
    if img1.dtype != np.uint8 or img1.shape != img0.shape:
        raise LoomingError(f"img1 must be an 8-bit window of the keyframe's shape {img0.shape}, got {img1.dtype} {img1.shape}")
    name = config.detector.upper()
    if len(p0) < config.min_matches:
        return KeypointScale.invalid(f"too few {name} keypoints in the keyframe's window ({len(p0)} < {config.min_matches})")
    a = p0.astype(np.float32).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    b, st, _ = cv2.calcOpticalFlowPyrLK(img0, img1, a, None, winSize=(15, 15), maxLevel=2, criteria=crit)
    if b is None:
        return KeypointScale.invalid("no keypoint tracked")
    back, st2, _ = cv2.calcOpticalFlowPyrLK(img1, img0, b, None, winSize=(15, 15), maxLevel=2, criteria=crit)
    a2, b2, back2 = a.reshape(-1, 2).astype(np.float64), b.reshape(-1, 2).astype(np.float64), back.reshape(-1, 2).astype(np.float64)
    ok = st.ravel().astype(bool) & st2.ravel().astype(bool) & np.all(np.isfinite(b2), axis=1) & (np.linalg.norm(back2 - a2, axis=1) <= 0.5)
    a2, b2 = a2[ok], b2[ok]
    if len(a2) < config.min_matches:
        return KeypointScale.invalid(f"too few {name} keypoints tracked ({len(a2)} < {config.min_matches})")
    return _ratio_scale(a2, b2, config, f"tracked {name} keypoints", "tracked keypoints", len(p0), {"tracked": len(a2)})
