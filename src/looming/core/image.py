"""Frame validation, conversion to grey, and window extraction: one implementation for every entry point."""

from __future__ import annotations

import cv2
import numpy as np

from .results import LoomingError

__all__ = ["to_gray_float", "check_frame", "gray_frame", "window_bounds", "extract_window"]


def to_gray_float(frame: np.ndarray) -> np.ndarray:
    """Convert a frame to a float32 grey image on the scale 0..1.

    Accepts 2-D ``uint8`` (/255), ``uint16`` (/65535) or float arrays (kept as
    they are), and (H, W, 3) or (H, W, 4) colour in RGB order (ITU-R 601 luma).

    Raises
    ------
    LoomingError
        For any other shape or dtype.
    """
    a = np.asarray(frame)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        _scale(a[:1, :1])  # the dtype check
        # OpenCV's luma, 0.299 R + 0.587 G + 0.114 B, in float32 (a tenth of NumPy's time), then the scale
        g = cv2.cvtColor(np.ascontiguousarray(a[..., :3], dtype=np.float32), cv2.COLOR_RGB2GRAY)
        if a.dtype == np.uint8:
            g *= np.float32(1.0 / 255.0)
        elif a.dtype == np.uint16:
            g *= np.float32(1.0 / 65535.0)
        return g
    if a.ndim != 2:
        raise LoomingError(f"frame must be a 2-D grey or (H, W, 3) colour array, got shape {a.shape}")
    return _scale(a)


def check_frame(frame: np.ndarray, shape: tuple[int, int], name: str = "frame") -> np.ndarray:
    """``frame`` itself, checked (without converting it) to be what :func:`to_gray_float` takes, of
    ``shape`` = (height, width); LoomingError otherwise."""
    if not isinstance(frame, np.ndarray):
        raise LoomingError(f"{name} must be a NumPy array, got {type(frame).__name__}")
    if not (frame.ndim == 2 or (frame.ndim == 3 and frame.shape[2] in (3, 4))):
        raise LoomingError(f"{name} must be a 2-D grey or (H, W, 3) colour array, got shape {frame.shape}")
    if not (frame.dtype in (np.uint8, np.uint16) or np.issubdtype(frame.dtype, np.floating)):
        raise LoomingError(f"{name} dtype must be uint8, uint16 or float, got {frame.dtype}")
    if frame.shape[:2] != tuple(shape):
        raise LoomingError(f"{name} is {frame.shape[1]} x {frame.shape[0]} but the camera is {shape[1]} x {shape[0]}")
    return frame


def gray_frame(frame: np.ndarray, shape: tuple[int, int], name: str = "frame") -> np.ndarray:
    """:func:`to_gray_float` of ``frame``, checked to be ``shape`` = (height, width).

    The result never aliases the caller's buffer (a caller that reuses one
    array for every frame must not change what an estimator has kept).
    """
    gray = to_gray_float(check_frame(frame, shape, name))
    if np.shares_memory(gray, frame):
        gray = gray.copy()
    return gray


def _scale(a: np.ndarray) -> np.ndarray:
    if a.dtype == np.uint8:
        return a.astype(np.float32) / 255.0
    if a.dtype == np.uint16:
        return a.astype(np.float32) / 65535.0
    if np.issubdtype(a.dtype, np.floating):
        return a.astype(np.float32, copy=False)
    raise LoomingError(f"frame dtype must be uint8, uint16 or float, got {a.dtype}")


def window_bounds(shape: tuple[int, int], center_xy: tuple[float, float], size_px: int, margin_px: int = 0) -> tuple[int, int, int, int] | None:
    """Integer bounds ``(x0, y0, x1, y1)`` of a ``size_px`` square (plus ``margin_px`` each side)
    centred as nearly as the pixel grid allows on ``center_xy``; None when it leaves the image."""
    h, w = shape
    half = (size_px - 1) / 2.0
    x0 = int(np.floor(center_xy[0] - half + 0.5)) - margin_px
    y0 = int(np.floor(center_xy[1] - half + 0.5)) - margin_px
    x1, y1 = x0 + size_px + 2 * margin_px, y0 + size_px + 2 * margin_px
    if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
        return None
    return x0, y0, x1, y1


def extract_window(gray: np.ndarray, center_xy: tuple[float, float], size_px: int, margin_px: int = 0) -> np.ndarray | None:
    """The ``size_px + 2 margin_px`` square around ``center_xy``, or None when it leaves the image."""
    b = window_bounds(gray.shape[:2], center_xy, size_px, margin_px)
    if b is None:
        return None
    x0, y0, x1, y1 = b
    return gray[y0:y1, x0:x1]
