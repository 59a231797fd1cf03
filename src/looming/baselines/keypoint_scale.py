"""Time to contact from the scale change of matched keypoints (SIFT or ORB).

The camera step of the standard lead-car time-to-contact pipeline (the one the
driving-course projects on the KITTI frames implement): detect keypoints in
the window of two frames, match their descriptors (nearest neighbour with
Lowe's distance-ratio test), reject the matches that do not move with the
rest, and for every pair of the remaining matches ``(i, j)`` whose points are
at least ``min_pair_dist_px`` apart take the ratio of their distances

.. math:: r_{ij} = \\frac{\\lVert x'_i - x'_j \\rVert}{\\lVert x_i - x_j \\rVert}.

The median ratio is the linear magnification ``m`` (a rotation leaves every
distance, hence ``m``, unchanged); ``s = ln(median r)``.

The parts, each an option of :class:`KeypointScaleConfig`:

* ``detector``: ``"sift"`` (OpenCV's, patent-free since 2020; keypoints at
  sub-pixel positions, 128-float descriptors, L2) or ``"orb"`` (FAST corners,
  256-bit descriptors, Hamming).  ORB's corners sit on whole pixels of its
  pyramid levels, so between two frames a few tenths of a pixel apart most
  pairs keep exactly their distance and the median ratio is exactly 1 (a
  silent zero looming): each match is refined to sub-pixel (``lk_refine``).
* ``lk_refine``: the later frame's position of each match refined by
  Lucas-Kanade from the earlier frame's keypoint, started at the matched
  keypoint (the descriptors decide which point matches which; the images
  say where, to a tenth of a pixel).
* matching: the two nearest neighbours of each descriptor, kept when the
  nearest is closer than ``ratio_test`` times the second (Lowe 2004: 0.8),
  and only where the match is mutual.
* ``outliers``: ``"ransac"`` keeps the inliers of a similarity transform
  (:func:`cv2.estimateAffinePartial2D`, RANSAC at ``ransac_px``) fitted to the
  matches, ``"displacement"`` the matches whose image motion is within
  ``displacement_factor`` times the median distance of the motions from their
  median (the reference pipelines' filter of the matches inside the
  object's box), ``"none"`` all;
* the median of the pair ratios, then (``ratio_mad``) the median again over
  the ratios within that many robust standard deviations of it.

Too few keypoints, matches, inliers or pairs give an invalid step with the
reason, never a zero.  It needs texture with corners that persist from frame
to frame.

References
----------
D. G. Lowe, "Distinctive image features from scale-invariant keypoints",
IJCV 60(2), 2004.
E. Rublee, V. Rabaud, K. Konolige and G. Bradski, "ORB: an efficient
alternative to SIFT or SURF", ICCV 2011.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.keypoints import KeypointConfig, detect_keypoints, keypoint_scale, make_detector, median_distance_ratio
from .common import ScaleStep, ScaleStepMethod

__all__ = ["KeypointScaleConfig", "detect_keypoints", "median_distance_ratio", "keypoint_log_scale", "KeypointScaleMethod"]


@dataclass(frozen=True)
class KeypointScaleConfig(KeypointConfig):
    """Configuration of :class:`KeypointScaleMethod` (module docstring): the pair measurement's
    options (:class:`looming.core.keypoints.KeypointConfig`, which documents each) and

    Attributes
    ----------
    scheme : str
        See :func:`looming.baselines.common.looming_from_log_scale`.
    """

    scheme: str = "constant_speed"


def keypoint_log_scale(prev: tuple, cur: tuple, config: KeypointConfig = KeypointScaleConfig()) -> ScaleStep:
    """Log magnification from the keypoints of two frames (as :func:`detect_keypoints` returns them,
    optionally with the 8-bit window as a third item, which ``lk_refine`` needs): ratio-tested mutual
    matches, the sub-pixel refinement, the outlier rule, then ``s = ln`` of :func:`median_distance_ratio`
    (:func:`looming.core.keypoints.keypoint_scale` as a :class:`ScaleStep`)."""
    r = keypoint_scale(prev, cur, config)
    if not r.valid:
        return ScaleStep.invalid(r.reason, **r.extras)
    return ScaleStep(r.log_scale, confidence=r.confidence, extras=dict(r.extras))


class KeypointScaleMethod(ScaleStepMethod):
    """Streaming keypoint-scale looming (registry name ``"keypoint_scale"``); options: :class:`KeypointScaleConfig`."""

    name = "keypoint_scale"
    config_cls = KeypointScaleConfig

    def __init__(self, camera, window_px, config=None, **options):  # noqa: ANN001
        super().__init__(camera, window_px, config, **options)
        self._detector = make_detector(self.config)

    def prepare(self, patch: np.ndarray) -> tuple:
        return detect_keypoints(patch, self.window_px, self.config, self._detector, with_image=self.config.lk_refine)

    def measure(self, prev_state, cur_state) -> ScaleStep:  # noqa: ANN001
        return keypoint_log_scale(prev_state, cur_state, self.config)
