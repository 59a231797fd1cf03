"""Virtual fixation: rotate the view so that a tracked point sits on the optical axis.

The paper fixates with a gimbal.  An ordinary camera can fixate in software:
the homography ``H = K R K^-1`` (:func:`virtual_fixation_homography`), with
``R`` the rotation that turns the ray through the tracked point onto the
optical axis, is the image that a camera at the same centre, turned by ``R``,
would see.  ``H`` depends only on the intrinsics, not on the scene.  The
point then sits at the principal point, where the density law of the paper
holds (eqs. 6 to 11 with ``x = y = 0``; off the axis the image density is
``gamma = k R^2 f / (|p|^3 cos theta')``, ``NOTES.md``).  Looming does not
depend on camera rotation (section 2.1 of the paper), so the virtual rotation
changes nothing but the geometry of the window.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..core.geometry import Camera, rotation_fixating

__all__ = ["virtual_fixation_homography", "virtual_fixation_frame", "virtual_window_inside"]


def virtual_fixation_homography(camera: Camera, xy: tuple[float, float]) -> np.ndarray:
    """Homography from image pixels to the pixels of the virtually fixating camera.

    .. math:: H = K \\, R \\, K^{-1}

    with ``R`` from :func:`rotation_fixating`.  It depends only on the
    intrinsics: a pure rotation about the camera centre moves every pixel by
    ``H`` whatever the depth of the scene.  ``H`` maps ``xy`` to the
    principal point.
    """
    K = camera.K
    return K @ rotation_fixating(camera, xy) @ np.linalg.inv(K)


def virtual_fixation_frame(
    gray: np.ndarray, camera: Camera, xy: tuple[float, float], interpolation: int = cv2.INTER_CUBIC
) -> tuple[np.ndarray, np.ndarray]:
    """The frame a camera turned to fixate ``xy`` would see, and its homography.

    Parameters
    ----------
    gray : ndarray (H, W) float32
        Frame of ``camera``'s size.
    camera : Camera
    xy : (float, float)
        Point to fixate, pixels.
    interpolation : int
        OpenCV interpolation flag (cubic keeps edges sharper than linear, so
        that the density of edges changes least under the warp).

    Returns
    -------
    virtual : ndarray (H, W) float32
        Pixels of the virtual view that fall outside the source mirror it (BORDER_REFLECT_101).
    H : ndarray (3, 3)
        Source pixel -> virtual pixel.
    """
    H = virtual_fixation_homography(camera, xy)
    virtual = cv2.warpPerspective(
        np.ascontiguousarray(gray, dtype=np.float32), H, (camera.width, camera.height), flags=interpolation, borderMode=cv2.BORDER_REFLECT_101
    )
    return virtual, H


def virtual_window_inside(camera: Camera, H: np.ndarray, size_px: int) -> bool:
    """Whether the ``size_px`` square at the principal point of the virtual view comes from inside the source image."""
    half = size_px / 2.0
    cx, cy = camera.principal_point
    corners = np.array([[cx - half, cy - half, 1], [cx + half, cy - half, 1], [cx + half, cy + half, 1], [cx - half, cy + half, 1]]).T
    src = np.linalg.inv(H) @ corners
    if np.any(src[2] <= 0):
        return False
    x, y = src[0] / src[2], src[1] / src[2]
    return bool(np.all((x >= -0.5) & (x <= camera.width - 0.5) & (y >= -0.5) & (y <= camera.height - 0.5)))


