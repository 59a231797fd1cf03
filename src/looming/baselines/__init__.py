"""Baselines that measure looming from the change of scale between frames.

Each is a streaming method for :mod:`looming.core.methods` (``method="horn"``,
``"flow_divergence"``, ``"keypoint_scale"``, ``"ecc_affine"``) and a pure
function of two patches that a test can call directly:

* :func:`looming.baselines.horn.horn_log_scale`: direct method from brightness
  derivatives (Horn, Fang and Masaki 2007), coarse to fine;
* :func:`looming.baselines.flow_divergence.flow_divergence_log_scale`: DIS
  optical flow and the divergence of an affine fit;
* :func:`looming.baselines.keypoint_scale.keypoint_log_scale`: ORB matches and
  the median ratio of pairwise distances;
* :func:`looming.baselines.ecc_affine.ecc_log_scale`: ECC affine alignment,
  ``s = ln sqrt(det A)``.

All four report ``log_scale_step = ln m`` and convert it to looming the same
way (:func:`looming.baselines.common.looming_from_log_scale`).
"""

from .common import SCHEMES, ScaleStep, ScaleStepMethod, looming_from_log_scale

__all__ = ["SCHEMES", "ScaleStep", "ScaleStepMethod", "looming_from_log_scale"]
