"""Time to contact from the scale change of matched ORB keypoints.

The step that many driving-course projects copy: detect ORB keypoints in the
window of two consecutive frames, match their binary descriptors (brute force,
Hamming, mutual best), and for every pair of matches ``(i, j)`` whose points
are at least ``min_pair_dist_px`` apart take the ratio of their distances

.. math:: r_{ij} = \\frac{\\lVert x'_i - x'_j \\rVert}{\\lVert x_i - x_j \\rVert}.

The median ratio is the linear magnification ``m`` (a rotation leaves every
distance, hence ``m``, unchanged); ``s = ln(median r)``.  It needs texture with
corners that persist from frame to frame.

References
----------
E. Rublee, V. Rabaud, K. Konolige and G. Bradski, "ORB: an efficient
alternative to SIFT or SURF", ICCV 2011.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from ..core.validate import check_ranges
from .common import ScaleStep, ScaleStepMethod

__all__ = ["KeypointScaleConfig", "detect_orb", "median_distance_ratio", "keypoint_log_scale", "KeypointScaleMethod"]


@dataclass(frozen=True)
class KeypointScaleConfig:
    """Configuration of :class:`KeypointScaleMethod`.

    Attributes
    ----------
    n_features : int
        ORB keypoints kept per frame at most.
    fast_threshold : int
        FAST corner threshold (0..255 grey levels; ORB's default is 20).
    max_hamming : int
        Matches with a larger descriptor distance (of 256 bits) are dropped.
    min_matches : int
        Fewer matches than this: invalid.
    min_pair_dist_px : float
        Pairs of keypoints closer than this in the earlier frame are not used.
    max_pairs : int
        At most this many pairs (a deterministic subsample) enter the median.
    margin_px : int
        Pixels read beyond the window each side, so that ORB (which leaves a
        border of ``patch_size`` unexamined) sees the whole window; keypoints
        outside the window are dropped.
    scheme : str
        See :func:`looming.baselines.common.looming_from_log_scale`.
    """

    n_features: int = 500
    fast_threshold: int = 20
    max_hamming: int = 64
    min_matches: int = 8
    min_pair_dist_px: float = 20.0
    max_pairs: int = 20000
    margin_px: int = 32
    scheme: str = "constant_speed"

    def __post_init__(self) -> None:
        check_ranges(self, {"n_features": (8, 100000), "fast_threshold": (1, 255), "max_hamming": (0, 256), "min_matches": (3, 100000),
                            "min_pair_dist_px": (0.0, 10000.0), "max_pairs": (1, 10_000_000), "margin_px": (0, 512)})


def detect_orb(patch: np.ndarray, window_px: int, config: KeypointScaleConfig = KeypointScaleConfig(), orb: Any = None) -> tuple[np.ndarray, np.ndarray | None]:
    """ORB keypoints inside the central window of ``patch``.

    Returns ``(points (N, 2) in patch pixels, descriptors (N, 32) uint8 or None)``.
    """
    if orb is None:
        orb = cv2.ORB_create(nfeatures=config.n_features, fastThreshold=config.fast_threshold)
    lo, hi = float(patch.min()), float(patch.max())
    img = np.clip((patch - lo) * (255.0 / max(hi - lo, 1e-6)) + 0.5, 0, 255).astype(np.uint8)
    kps, desc = orb.detectAndCompute(img, None)
    if desc is None or not kps:
        return np.zeros((0, 2)), None
    pts = np.array([k.pt for k in kps], dtype=np.float64)
    m = (patch.shape[0] - window_px) / 2.0
    inside = np.all((pts >= m - 0.5) & (pts <= m + window_px - 0.5), axis=1)
    return pts[inside], desc[inside]


def median_distance_ratio(p0: np.ndarray, p1: np.ndarray, min_pair_dist_px: float, max_pairs: int = 20000) -> tuple[float, int]:
    """Median over point pairs of ``|p1_i - p1_j| / |p0_i - p0_j|`` (pairs with ``|p0_i - p0_j| >= min_pair_dist_px``).

    Returns ``(median ratio, number of pairs)`` (NaN, 0 when no pair qualifies).
    """
    i, j = np.triu_indices(len(p0), k=1)
    if len(i) > max_pairs:
        pick = np.linspace(0, len(i) - 1, max_pairs).astype(int)
        i, j = i[pick], j[pick]
    d0 = np.linalg.norm(p0[i] - p0[j], axis=1)
    d1 = np.linalg.norm(p1[i] - p1[j], axis=1)
    ok = d0 >= min_pair_dist_px
    if not ok.any():
        return math.nan, 0
    return float(np.median(d1[ok] / d0[ok])), int(ok.sum())


def keypoint_log_scale(prev: tuple[np.ndarray, np.ndarray | None], cur: tuple[np.ndarray, np.ndarray | None], config: KeypointScaleConfig = KeypointScaleConfig()) -> ScaleStep:
    """Log magnification from ORB keypoints of two frames (as :func:`detect_orb` returns them).

    Mutual-best Hamming matches, then ``s = ln`` of :func:`median_distance_ratio`.
    """
    (p0, d0), (p1, d1) = prev, cur
    if d0 is None or d1 is None or len(p0) < config.min_matches or len(p1) < config.min_matches:
        n = min(len(p0), len(p1))
        return ScaleStep.invalid(f"too few ORB keypoints in the window ({n} < {config.min_matches})", keypoints=int(n))
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    matches = [mt for mt in matcher.match(d0, d1) if mt.distance <= config.max_hamming]
    if len(matches) < config.min_matches:
        return ScaleStep.invalid(f"too few ORB matches ({len(matches)} < {config.min_matches})", matches=len(matches))
    q = np.array([mt.queryIdx for mt in matches])
    t = np.array([mt.trainIdx for mt in matches])
    ratio, n_pairs = median_distance_ratio(p0[q], p1[t], config.min_pair_dist_px, config.max_pairs)
    if not n_pairs or not ratio > 0:
        return ScaleStep.invalid("no pair of matched keypoints far enough apart", matches=len(matches))
    conf = min(1.0, len(matches) / (4.0 * config.min_matches))
    return ScaleStep(math.log(ratio), confidence=conf, extras={"matches": len(matches), "pairs": n_pairs})


class KeypointScaleMethod(ScaleStepMethod):
    """Streaming ORB keypoint-scale looming (registry name ``"keypoint_scale"``); options: :class:`KeypointScaleConfig`."""

    name = "keypoint_scale"
    config_cls = KeypointScaleConfig

    def __init__(self, camera, window_px, config=None, **options):  # noqa: ANN001
        super().__init__(camera, window_px, config, **options)
        self._orb = cv2.ORB_create(nfeatures=self.config.n_features, fastThreshold=self.config.fast_threshold)

    def prepare(self, patch: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        return detect_orb(patch, self.window_px, self.config, self._orb)

    def measure(self, prev_state, cur_state) -> ScaleStep:  # noqa: ANN001
        return keypoint_log_scale(prev_state, cur_state, self.config)
