"""Rendered approach sequences with exact ground truth (section 4 of the paper).

A camera fixates a point on a flat textured surface and moves toward it along
the line of sight from ``start_mm`` in ``step_mm`` steps, one frame per second
(so looming is per step, as in the paper).  The surface has slant ``slant_deg``
with tilt direction ``tilt_deg`` in the image; with
``rotation_deg_per_step`` it also turns about its in-plane axis through the
fixated point (perpendicular to the tilt), changing the slant by that much per
step while the fixated point and the range stay as they are — the paper's
fig. 14 experiment, whose slant rate came from an encoder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np

from ..geometry import Camera, looming_from_range_fn, plane_from_slant_tilt
from ..render import CameraEffects, render_plane
from ..textures import Texture, load_texture
from ..types import LoomingError

__all__ = ["ApproachScene", "RenderedScene", "SceneFrame"]

DEFAULT_CAMERA = Camera(width=512, height=512, focal_px=800.0)


@dataclass(frozen=True)
class SceneFrame:
    """One rendered frame with its ground truth.

    ``looming_true_per_s`` is the instantaneous ``-(dR/dt)/R`` at ``t_s`` (eq. 1),
    ``slant_rate_rad_s`` the true ``d(theta)/dt`` (what an encoder reports).
    """

    index: int
    t_s: float
    image: np.ndarray
    range_mm: float
    looming_true_per_s: float
    slant_rad: float
    tilt_rad: float
    slant_rate_rad_s: float


@dataclass(frozen=True)
class ApproachScene:
    """A fixated approach toward a textured plane.

    Parameters
    ----------
    texture : str or Texture
        Texture name or path (see :func:`looming.textures.load_texture`).
    slant_deg : float
        Initial slant in degrees, in ``[0, 80]``.
    tilt_deg : float
        Tilt direction in the image (degrees from +x toward +y).
    rotation_deg_per_step : float
        Change of slant per step (degrees); the slant must stay in ``[0, 80]``.
    start_mm, step_mm, end_mm : float
        Ranges: from ``start_mm`` down to ``end_mm`` (inclusive when it falls on a step).
    camera : Camera
    window_px : int
        Measuring window (the rendered region is the window plus ``margin_px``).
    supersample : int
        Renderer sub-samples per pixel side.
    margin_px : int
        Border rendered around the window (the rest of the frame is grey).
    effects : CameraEffects, optional
    frame_period_s : float
    seed : int
        Noise seed (with ``effects``).
    """

    texture: str | Texture
    slant_deg: float = 0.0
    tilt_deg: float = 90.0
    rotation_deg_per_step: float = 0.0
    start_mm: float = 1000.0
    step_mm: float = 20.0
    end_mm: float = 400.0
    camera: Camera = DEFAULT_CAMERA
    window_px: int = 200
    supersample: int = 4
    margin_px: int = 40
    effects: CameraEffects | None = None
    frame_period_s: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("start_mm", "step_mm", "end_mm", "frame_period_s"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v <= 0:
                raise LoomingError(f"{name.replace('_', '-')} must be positive, got {v:g}")
        if self.end_mm >= self.start_mm:
            raise LoomingError(f"end-mm ({self.end_mm:g}) must be below start-mm ({self.start_mm:g})")
        if self.window_px > min(self.camera.width, self.camera.height):
            raise LoomingError(f"window of {self.window_px} px does not fit the {self.camera.width} x {self.camera.height} image")
        last = self.slant_deg + self.rotation_deg_per_step * (self.n_frames - 1)
        for s in (self.slant_deg, last):
            if not 0 <= s <= 80:
                raise LoomingError(f"slant must stay within 0..80 degrees over the sequence (reaches {s:g})")
        if isinstance(self.texture, str):
            object.__setattr__(self, "texture", load_texture(self.texture))

    @property
    def n_frames(self) -> int:
        return int(math.floor((self.start_mm - self.end_mm) / self.step_mm + 1e-9)) + 1

    @property
    def speed_mm_per_s(self) -> float:
        return self.step_mm / self.frame_period_s

    def range_at(self, t_s: float) -> float:
        """Range to the fixated point at time ``t_s`` (constant closing speed)."""
        return self.start_mm - self.speed_mm_per_s * t_s

    def slant_at(self, t_s: float) -> float:
        return math.radians(self.slant_deg + self.rotation_deg_per_step * t_s / self.frame_period_s)

    @property
    def roi(self) -> tuple[int, int, int, int]:
        half = self.window_px / 2 + self.margin_px
        cx, cy = self.camera.principal_point
        return (int(math.floor(cx - half)), int(math.floor(cy - half)), int(math.ceil(cx + half + 1)), int(math.ceil(cy + half + 1)))

    def render(self, t_s: float, texture: Texture | None = None, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """The frame at time ``t_s`` (optionally with another texture, for dynamic textures)."""
        plane = plane_from_slant_tilt(self.range_at(t_s), self.slant_at(t_s), math.radians(self.tilt_deg))
        return render_plane(
            self.camera, texture or self.texture, plane, supersample=self.supersample, roi=self.roi,
            effects=self.effects, rng=rng,
        )

    def frames(self, texture_fn: Callable[[int], Texture] | None = None) -> Iterator[SceneFrame]:
        """Render the sequence lazily, frame by frame."""
        rng = np.random.default_rng(self.seed)
        for k in range(self.n_frames):
            t = k * self.frame_period_s
            tex = texture_fn(k) if texture_fn is not None else None
            img = self.render(t, tex, rng)
            yield SceneFrame(
                index=k, t_s=t, image=img, range_mm=self.range_at(t),
                looming_true_per_s=looming_from_range_fn(self.range_at, t),
                slant_rad=self.slant_at(t), tilt_rad=math.radians(self.tilt_deg) % math.pi,
                slant_rate_rad_s=math.radians(self.rotation_deg_per_step) / self.frame_period_s,
            )

    def rendered(self) -> "RenderedScene":
        """The sequence rendered once, to feed several methods the same frames."""
        return RenderedScene(self)


class RenderedScene:
    """An :class:`ApproachScene` rendered once: ``frames()`` replays the same frames;
    every other attribute is the scene's."""

    def __init__(self, scene: ApproachScene) -> None:
        self.scene = scene
        self._frames = list(scene.frames())

    def __getattr__(self, name: str):
        return getattr(self.scene, name)

    def frames(self) -> Iterator[SceneFrame]:
        return iter(self._frames)
