"""The benchmark's conditions: fixated approaches rendered once, with exact ground truth.

Each sequence is a fixated approach (:class:`looming.synthetic.scenes.ApproachScene`)
rendered once and quantised to 8 bits like a camera's output.  The conditions:

``standard``
    1000 to 400 mm in 20 mm steps, one frame a second.
``large_steps``
    The standard frames, every fifth only (100 mm steps: 11 % expansion per
    frame at 1000 mm, 25 % at 500 mm).
``noise_blur``
    The standard frames with a Gaussian defocus blur whose sigma is drawn
    afresh for every frame from 0.5..2 px, and Gaussian noise of 8 grey levels.
``roll``
    The camera also rolls 5 degrees per frame about its optical axis.
``dynamic_texture``
    Random discs (the ``blobs`` pattern) of which 30 % are redrawn at new random
    places every frame, keeping the count and the spacing rule, so that
    correspondence has little to hold on to while density still tells range.
``low_contrast``
    The standard frames with their contrast cut to 10 % about mid-grey.

:func:`bench_sequences` renders the sequences of a :class:`ConditionParams`;
:mod:`looming.evaluation.bench` runs every method over them.  Where a new
condition goes: a name in :data:`CONDITIONS`, a field or two in
:class:`ConditionParams`, a branch in :func:`bench_sequences`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Iterator, Sequence

import numpy as np

from ..core.geometry import (
    Camera,
    CameraPose,
    looming_from_range_fn,
    plane_from_slant_tilt,
    rotation_about_axis,
)
from ..core.results import LoomingError
from .render import CameraEffects, apply_effects, render_plane, to_uint8
from .scenes import ApproachScene
from .textures import Texture, brodatz_dir, draw_discs, make_blobs

__all__ = ["CONDITIONS", "ConditionParams", "BenchSequence", "redraw_discs", "bench_sequences", "is_brodatz"]

CONDITIONS = ("standard", "large_steps", "noise_blur", "roll", "dynamic_texture", "low_contrast")


@dataclass(frozen=True)
class ConditionParams:
    """The rendered conditions to run.  Defaults are the full benchmark the docs quote.

    Attributes
    ----------
    conditions : tuple of str
        A subset of :data:`CONDITIONS`.
    textures : tuple of str
        Texture names; Brodatz plates (``D66``) are skipped when the shared
        plates are absent.  ``dynamic_texture`` always uses redrawn ``blobs``.
    slants_deg : tuple of float
        Surface slants (tilt ``tilt_deg``).
    start_mm, step_mm, end_mm : float
        The approach, one frame per ``frame_period_s``.
    large_step_stride : int
        ``large_steps`` keeps every this-many-th frame.
    noise_grey_levels : float
        Standard deviation of the noise of ``noise_blur`` in grey levels of 255.
    blur_px : (float, float)
        Range of the defocus sigma of ``noise_blur``.
    roll_deg_per_frame : float
    redraw_fraction : float
        Share of the discs redrawn every frame in ``dynamic_texture``.
    contrast : float
        Contrast factor of ``low_contrast`` (about grey 0.5).
    seed : int
    camera, window_px, supersample, margin_px, tilt_deg, frame_period_s
        As for :class:`looming.synthetic.scenes.ApproachScene`.
    """

    conditions: tuple[str, ...] = CONDITIONS
    textures: tuple[str, ...] = ("gravel", "blobs", "D66")
    slants_deg: tuple[float, ...] = (0.0, 30.0, 45.0)
    start_mm: float = 1000.0
    step_mm: float = 20.0
    end_mm: float = 400.0
    large_step_stride: int = 5
    noise_grey_levels: float = 8.0
    blur_px: tuple[float, float] = (0.5, 2.0)
    roll_deg_per_frame: float = 5.0
    redraw_fraction: float = 0.3
    contrast: float = 0.1
    seed: int = 0
    camera: Camera = Camera(512, 512, 800.0)
    window_px: int = 200
    supersample: int = 4
    margin_px: int = 40
    tilt_deg: float = 90.0
    frame_period_s: float = 1.0

    def __post_init__(self) -> None:
        bad = [c for c in self.conditions if c not in CONDITIONS]
        if bad:
            raise LoomingError(f"unknown condition {bad[0]!r}; choose from {', '.join(CONDITIONS)}")
        if not self.conditions:
            raise LoomingError("no condition to run")
        if not self.textures and any(c != "dynamic_texture" for c in self.conditions):
            raise LoomingError("no texture to run")
        if not self.slants_deg:
            raise LoomingError("no slant to run")
        if self.large_step_stride < 1:
            raise LoomingError(f"large_step_stride must be >= 1, got {self.large_step_stride}")
        if not 0.0 <= self.redraw_fraction <= 1.0:
            raise LoomingError(f"redraw_fraction must be in [0, 1], got {self.redraw_fraction}")
        if not 0.0 < self.contrast <= 1.0:
            raise LoomingError(f"contrast must be in (0, 1], got {self.contrast}")
        lo, hi = self.blur_px
        if not 0.0 <= lo <= hi:
            raise LoomingError(f"blur_px must be (low, high) with 0 <= low <= high, got {self.blur_px}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["camera"] = {"width": self.camera.width, "height": self.camera.height, "focal_px": self.camera.focal_px}
        return d



@dataclass(frozen=True)
class BenchSequence:
    """Frames of one condition with their ground truth.

    ``frames`` are uint8 ``(H, W)`` images; ``range_mm``, ``t_s`` and
    ``looming_true_per_s`` (instantaneous, eq. 1) one per frame.
    """

    condition: str
    texture: str
    slant_deg: float
    t_s: np.ndarray
    range_mm: np.ndarray
    looming_true_per_s: np.ndarray
    frames: list[np.ndarray] = field(repr=False)

    @property
    def log_scale_true(self) -> np.ndarray:
        """``ln(R_{k-1}/R_k)`` for ``k >= 1`` (NaN at frame 0)."""
        r = np.asarray(self.range_mm, dtype=float)
        return np.concatenate([[np.nan], np.log(r[:-1] / r[1:])])


def redraw_discs(
    centres: np.ndarray, fraction: float, size_px: int, min_dist_px: float, rng: np.random.Generator, tries: int = 2000
) -> np.ndarray:
    """Move ``fraction`` of the disc ``centres`` to new random places on the torus of side ``size_px``.

    The chosen discs are lifted off, then put back one by one, each at the first
    of ``tries`` uniform positions that keeps ``min_dist_px`` from every other
    centre (the spacing rule of :func:`looming.synthetic.textures.make_blobs`), so the count
    and the spacing statistics stay while the pattern changes.  A disc with no
    free place goes back where it was if that is still free, else to the
    candidate farthest from the others.
    """
    from scipy.spatial import cKDTree

    c = np.mod(np.array(centres, dtype=float, copy=True), size_px)
    n_move = int(round(fraction * len(c)))
    moving = rng.choice(len(c), size=n_move, replace=False)
    keep = np.ones(len(c), bool)
    keep[moving] = False
    tree = cKDTree(c[keep], boxsize=size_px)
    placed = np.empty((max(n_move, 1), 2))
    n_placed = 0

    def clearance_to_placed(p: np.ndarray) -> np.ndarray:
        if n_placed == 0:
            return np.full(len(p), np.inf)
        d = np.abs(p[:, None, :] - placed[None, :n_placed, :])
        d = np.minimum(d, size_px - d)
        return np.sqrt(np.min(np.sum(d * d, axis=2), axis=1))

    chunk = 64
    for i in moving:
        cand = rng.uniform(0.0, size_px, size=(tries, 2))
        # the first candidate free of both the discs that stay and those put back so far,
        # looked for a chunk at a time (the same one a search of all candidates at once finds)
        found = None
        for k in range(0, tries, chunk):
            d_fixed, _ = tree.query(cand[k : k + chunk], k=1)
            part = k + np.nonzero(d_fixed >= min_dist_px)[0]
            if part.size:
                ok = part[clearance_to_placed(cand[part]) >= min_dist_px]
                if ok.size:
                    found = ok[0]
                    break
        if found is not None:
            c[i] = cand[found]
        elif clearance_to_placed(c[i][None, :])[0] < min_dist_px:
            # no free place and the old one taken: the roomiest candidate
            d_fixed, _ = tree.query(cand, k=1)
            c[i] = cand[int(np.argmax(np.minimum(d_fixed, clearance_to_placed(cand))))]
        placed[n_placed] = c[i]
        n_placed += 1
    return c


def _scene(cfg: ConditionParams, texture: str | Texture, slant_deg: float):
    return ApproachScene(
        texture=texture, slant_deg=slant_deg, tilt_deg=cfg.tilt_deg, start_mm=cfg.start_mm, step_mm=cfg.step_mm,
        end_mm=cfg.end_mm, camera=cfg.camera, window_px=cfg.window_px, supersample=cfg.supersample,
        margin_px=cfg.margin_px, frame_period_s=cfg.frame_period_s, seed=cfg.seed,
    )


def _truth(scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # noqa: ANN001
    t = np.arange(scene.n_frames) * scene.frame_period_s
    r = np.array([scene.range_at(x) for x in t])
    L = np.array([looming_from_range_fn(scene.range_at, x) for x in t])
    return t, r, L


def _render_clean(cfg: ConditionParams, scene, roll_deg_per_frame: float = 0.0, textures: Sequence[Texture] | None = None) -> list[np.ndarray]:  # noqa: ANN001
    """Float frames of ``scene`` (camera rolled by ``k * roll`` at frame ``k``; texture ``textures[k]`` if given)."""
    out = []
    for k in range(scene.n_frames):
        t = k * scene.frame_period_s
        tex = textures[k] if textures is not None else None
        if roll_deg_per_frame:
            pose = CameraPose(R_cam_from_world=rotation_about_axis((0.0, 0.0, 1.0), math.radians(roll_deg_per_frame * k)))
            plane = plane_from_slant_tilt(scene.range_at(t), scene.slant_at(t), math.radians(scene.tilt_deg))
            out.append(render_plane(scene.camera, tex or scene.texture, plane, pose=pose, supersample=scene.supersample, roi=scene.roi))
        else:
            out.append(scene.render(t, tex))
    return out


def _dynamic_textures(cfg: ConditionParams, n_frames: int, rng: np.random.Generator) -> list[Texture]:
    """The ``blobs`` sheet, then the same sheet with ``redraw_fraction`` of its discs moved, frame after frame."""
    size_px, radius_px, min_dist = 1024, 5.0, 4.8 * 5.0  # make_blobs' defaults, as load_texture("blobs")
    img, centres = make_blobs(size_px, radius_px, rng=0)
    texs = [Texture("blobs_dynamic", img, 0.5, "wrap")]
    for _ in range(1, n_frames):
        centres = redraw_discs(centres, cfg.redraw_fraction, size_px, min_dist, rng)
        texs.append(Texture("blobs_dynamic", draw_discs(size_px, centres, radius_px), 0.5, "wrap"))
    return texs


def is_brodatz(name: str) -> bool:
    return name.startswith("D") and name[1:].isdigit()


def bench_sequences(cfg: ConditionParams, skipped: list[str] | None = None) -> Iterator[BenchSequence]:
    """Render the sequences of ``cfg``, each once, grouped by texture and slant.

    Brodatz textures are skipped (and named in ``skipped``) when the plates are absent.
    """
    rng = np.random.default_rng(cfg.seed)
    conds = set(cfg.conditions)
    from_clean = conds & {"standard", "large_steps", "noise_blur", "low_contrast"}
    for tex_name in cfg.textures:
        if is_brodatz(tex_name) and brodatz_dir() is None:
            if skipped is not None:
                skipped.append(f"{tex_name}: the shared Brodatz plates are absent")
            continue
        for slant in cfg.slants_deg:
            scene = _scene(cfg, tex_name, slant)
            t, r, L = _truth(scene)

            def seq(cond: str, frames: list[np.ndarray], idx: slice | None = None) -> BenchSequence:
                sl = idx if idx is not None else slice(None)
                return BenchSequence(cond, tex_name, float(slant), t[sl], r[sl], L[sl], frames)

            if from_clean:
                clean = _render_clean(cfg, scene)
                if "standard" in conds:
                    yield seq("standard", [to_uint8(f) for f in clean])
                if "large_steps" in conds:
                    s = slice(None, None, cfg.large_step_stride)
                    yield seq("large_steps", [to_uint8(f) for f in clean[s]], s)
                if "noise_blur" in conds:
                    sig = rng.uniform(cfg.blur_px[0], cfg.blur_px[1], len(clean))
                    fx = [
                        to_uint8(apply_effects(f, CameraEffects(blur_sigma_px=float(b), noise_sigma=cfg.noise_grey_levels / 255.0), rng))
                        for f, b in zip(clean, sig)
                    ]
                    yield seq("noise_blur", fx)
                if "low_contrast" in conds:
                    k = cfg.contrast
                    eff = CameraEffects(gain=k, offset=0.5 * (1.0 - k))
                    yield seq("low_contrast", [to_uint8(apply_effects(f, eff)) for f in clean])
                del clean
            if "roll" in conds:
                yield seq("roll", [to_uint8(f) for f in _render_clean(cfg, scene, cfg.roll_deg_per_frame)])
    if "dynamic_texture" in conds:
        for slant in cfg.slants_deg:
            texs = _dynamic_textures(cfg, _scene(cfg, "blobs", slant).n_frames, rng)
            scene = _scene(cfg, texs[0], slant)
            t, r, L = _truth(scene)
            frames = [to_uint8(f) for f in _render_clean(cfg, scene, textures=texs)]
            yield BenchSequence("dynamic_texture", "blobs_dynamic", float(slant), t, r, L, frames)


