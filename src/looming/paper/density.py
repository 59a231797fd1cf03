"""Texture density measures of the paper (section 4): Sobel, threshold, counts.

The paper passes the window through a Sobel operator, removes weak and
spurious texture lines with a threshold, and counts texture primitives over
the window (the regional density ``gamma``) and along radial lines through
the fixation point (the 1-D directional densities ``D(phi)``).

Which exponent goes with which count (``NOTES.md``): a count of texture
primitives (connected edge components) per unit image area scales as
``R^2 / cos(theta)``, so eq. (13) with its factor 1/2 applies; a count of
crossings per unit length along a line scales as ``R``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..core.results import LoomingError

__all__ = [
    "PaperDensityConfig",
    "PaperDensity",
    "sobel_magnitude",
    "edge_map",
    "count_primitives",
    "radial_line_crossings",
    "paper_density",
]


@dataclass(frozen=True)
class PaperDensityConfig:
    """Knobs of the paper's density measure.

    Attributes
    ----------
    threshold : float
        Fixed threshold on the Sobel magnitude, in grey levels of a 0..1 image
        per pixel (the Sobel response is divided by 4, so that a sharp unit step
        gives 1).  The paper's threshold is fixed; so is this one.
    n_lines : int
        Number of radial lines through the fixation point, evenly spaced over
        ``[0, pi)``; a multiple of 4 so that every line has an orthogonal partner.
    margin_px : int
        Extra border around the window in which components are labelled, so
        that a primitive cut by the window edge is counted by its centroid.
    lines_per_direction : int
        1 (the paper): one radial line through the fixation point per direction.
        More: that many parallel lines per direction, spread evenly across the
        window (the same directional density under the local affine model,
        sampled with less noise); an option beyond the paper.
    max_slant_deg : float
        Slants from eq. (17) above this are clipped: beyond it ``tan(theta)`` in
        eq. (13) turns a small count error into an unbounded looming error.
    """

    threshold: float = 0.15
    n_lines: int = 8
    margin_px: int = 16
    lines_per_direction: int = 1
    max_slant_deg: float = 75.0

    def __post_init__(self) -> None:
        if not np.isfinite(self.threshold) or self.threshold <= 0:
            raise LoomingError(f"threshold must be positive, got {self.threshold!r}")
        if self.n_lines < 4 or self.n_lines % 4:
            raise LoomingError(f"n_lines must be a multiple of 4 (>= 4), got {self.n_lines!r}")
        if self.lines_per_direction < 1:
            raise LoomingError(f"lines_per_direction must be >= 1, got {self.lines_per_direction!r}")
        if not 0 < self.max_slant_deg < 90:
            raise LoomingError(f"max_slant_deg must be in (0, 90), got {self.max_slant_deg!r}")
        if self.margin_px < 0:
            raise LoomingError(f"margin_px must be >= 0, got {self.margin_px!r}")


@dataclass(frozen=True)
class PaperDensity:
    """Regional density ``gamma`` (primitives per pixel), the number counted,
    the radial-line angles (rad) and their crossing densities (crossings per pixel)."""

    gamma: float
    count: int
    angles_rad: np.ndarray
    directional: np.ndarray
    edge_fraction: float


def sobel_magnitude(gray: np.ndarray) -> np.ndarray:
    """Sobel gradient magnitude, divided by 4 so that a unit step edge gives 1."""
    g = np.asarray(gray, dtype=np.float32)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REFLECT)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REFLECT)
    return cv2.magnitude(gx, gy) * 0.25


def edge_map(gray: np.ndarray, threshold: float) -> np.ndarray:
    """Binary edge image: Sobel magnitude above a fixed ``threshold``."""
    return sobel_magnitude(gray) > threshold


def count_primitives(edges_with_margin: np.ndarray, margin_px: int) -> int:
    """Number of 8-connected edge components whose centroid lies inside the central window.

    ``edges_with_margin`` is the window grown by ``margin_px`` on every side.
    Counting by centroid makes the count of a window unbiased: a primitive cut
    by the window edge is counted once, in the window that holds its centre.
    """
    e = edges_with_margin.astype(np.uint8)
    n, _, _, centroids = cv2.connectedComponentsWithStats(e, connectivity=8)
    if n <= 1:
        return 0
    c = centroids[1:]
    h, w = e.shape
    m = margin_px
    inside = (c[:, 0] >= m - 0.5) & (c[:, 0] < w - m - 0.5) & (c[:, 1] >= m - 0.5) & (c[:, 1] < h - m - 0.5)
    return int(inside.sum())


def radial_line_crossings(edges: np.ndarray, n_lines: int, lines_per_direction: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Crossing densities along ``n_lines`` radial lines through the window centre.

    Each line is a chord of the window's inscribed circle (the radial line
    through the centre is its diameter), sampled at 1 px spacing with
    nearest-neighbour lookup; a crossing is a run of edge pixels.  With
    ``lines_per_direction > 1`` parallel chords at offsets spread evenly over
    the middle 80% of the circle are added to each direction.  Returns the
    angles (rad, in ``[0, pi)``) and crossings per pixel of line length.
    """
    h, w = edges.shape
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    radius = (min(h, w) - 1) / 2.0
    angles = np.arange(n_lines) * np.pi / n_lines
    offsets = np.linspace(-0.8, 0.8, lines_per_direction) * radius if lines_per_direction > 1 else np.zeros(1)
    dens = np.empty(n_lines)
    for i, a in enumerate(angles):
        ca, sa = np.cos(a), np.sin(a)
        runs, length = 0, 0
        for off in offsets:
            half = np.floor(np.sqrt(max(radius * radius - off * off, 0.0)))
            steps = np.arange(-half, half + 1.0)
            xs = np.clip(np.rint(cx + steps * ca - off * sa).astype(int), 0, w - 1)
            ys = np.clip(np.rint(cy + steps * sa + off * ca).astype(int), 0, h - 1)
            line = edges[ys, xs].astype(np.int8)
            runs += int(np.count_nonzero(np.diff(line) == 1)) + int(line[0] == 1)
            length += steps.size
        dens[i] = runs / float(length)
    return angles, dens


def paper_density(window_with_margin: np.ndarray, config: PaperDensityConfig = PaperDensityConfig()) -> PaperDensity:
    """The paper's regional and directional densities of one window.

    ``window_with_margin`` is the grey window grown by ``config.margin_px``
    on every side.
    """
    m = config.margin_px
    edges_all = edge_map(window_with_margin, config.threshold)
    edges = edges_all[m : edges_all.shape[0] - m, m : edges_all.shape[1] - m] if m else edges_all
    count = count_primitives(edges_all, m)
    area = float(edges.size)
    angles, dirs = radial_line_crossings(edges, config.n_lines, config.lines_per_direction)
    return PaperDensity(
        gamma=count / area,
        count=count,
        angles_rad=angles,
        directional=dirs,
        edge_fraction=float(edges.mean()),
    )
