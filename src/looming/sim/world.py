"""The course: a floor, textured vertical cylinders between a start and a goal.

Section 5 of the paper: cylinders painted black on white stand between the
two ends of the platform.  :func:`generate_world` places them at random from
a seed; :func:`world_mjcf` writes the MuJoCo model (MJCF) of a world with the
vehicle and its pan-tilt camera head.  Everything is pure: a world is a
frozen value, its model text is a function of it.

Frames: world ``x`` from the start toward the goal, ``y`` to the left, ``z``
up; metres, radians, seconds.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..core.results import LoomingError
from ..synthetic.textures import make_blobs

__all__ = ["WorldConfig", "Cylinder", "World", "generate_world", "make_world", "cylinder_texture", "world_mjcf", "TEXTURE_TILE_PX"]

TEXTURE_TILE_PX = 256


@dataclass(frozen=True)
class WorldConfig:
    """Knobs of the random course.

    Attributes
    ----------
    n_obstacles : int
        Number of cylinders (>= 0).
    course_length_m : float
        Distance from the start point ``(0, 0)`` to the goal point ``(L, 0)``.
    corridor_width_m : float
        Cylinder centres are drawn uniformly with ``|y| <= corridor_width_m / 2``
        (a narrow corridor makes the straight line a real test).
    start_clear_m, goal_clear_m : float
        No cylinder surface comes nearer than this to the start or the goal point.
    radius_m : tuple of float
        Cylinder radii are drawn uniformly from ``[radius_m[0], radius_m[1]]``.
    height_m : float
        Cylinder height.
    min_gap_m : float
        Least free space between two cylinder surfaces (so a path between any
        two exists for a vehicle narrower than this).
    moving : bool
        Cylinders move at constant velocity (drawn per cylinder).
    speed_m_s : tuple of float
        Range of the speed of moving cylinders; their directions are drawn
        mostly across the course (within 45 degrees of the ``y`` axis).
    texel_radius_mm : float
        Radius of the painted black discs.
    texel_fill : float
        Black area fraction of the paint.
    """

    n_obstacles: int = 5
    course_length_m: float = 9.0
    corridor_width_m: float = 2.6
    start_clear_m: float = 1.8
    goal_clear_m: float = 1.0
    radius_m: tuple[float, float] = (0.25, 0.35)
    height_m: float = 2.0
    min_gap_m: float = 0.8
    moving: bool = False
    speed_m_s: tuple[float, float] = (0.05, 0.15)
    texel_radius_mm: float = 16.0
    texel_fill: float = 0.08

    def __post_init__(self) -> None:
        if not isinstance(self.n_obstacles, (int, np.integer)) or self.n_obstacles < 0:
            raise LoomingError(f"n_obstacles must be an integer >= 0, got {self.n_obstacles!r}")
        for name in ("course_length_m", "corridor_width_m", "height_m", "texel_radius_mm"):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0:
                raise LoomingError(f"{name} must be positive, got {v!r}")
        for name in ("start_clear_m", "goal_clear_m", "min_gap_m"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise LoomingError(f"{name} must be >= 0, got {v!r}")
        lo, hi = self.radius_m
        if not (0 < lo <= hi):
            raise LoomingError(f"radius_m must be (low, high) with 0 < low <= high, got {self.radius_m!r}")
        slo, shi = self.speed_m_s
        if not (0 <= slo <= shi):
            raise LoomingError(f"speed_m_s must be (low, high) with 0 <= low <= high, got {self.speed_m_s!r}")
        if not 0 < self.texel_fill < 0.5:
            raise LoomingError(f"texel_fill must be in (0, 0.5), got {self.texel_fill!r}")
        if self.start_clear_m + self.goal_clear_m + 2 * hi >= self.course_length_m:
            raise LoomingError(
                f"the course of {self.course_length_m} m leaves no room for cylinders between the start and goal clearances"
            )


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder standing on the floor; it moves at ``velocity_m_s`` (x, y)."""

    x_m: float
    y_m: float
    radius_m: float
    height_m: float = 2.0
    velocity_m_s: tuple[float, float] = (0.0, 0.0)
    texture_offset: tuple[float, float] = (0.0, 0.0)

    def center_at(self, t_s: float) -> np.ndarray:
        """Axis position ``(x, y)`` at time ``t_s``."""
        return np.array([self.x_m + self.velocity_m_s[0] * t_s, self.y_m + self.velocity_m_s[1] * t_s])


@dataclass(frozen=True)
class World:
    """A course: start and goal points, cylinders, the paint's random seed."""

    cylinders: tuple[Cylinder, ...]
    start_xy_m: tuple[float, float] = (0.0, 0.0)
    goal_xy_m: tuple[float, float] = (7.0, 0.0)
    goal_radius_m: float = 0.5
    texture_seed: int = 0
    texel_radius_mm: float = 16.0
    texel_fill: float = 0.08
    seed: int | None = None

    def centers_at(self, t_s: float) -> np.ndarray:
        """(N, 2) cylinder axis positions at ``t_s``."""
        if not self.cylinders:
            return np.zeros((0, 2))
        return np.stack([c.center_at(t_s) for c in self.cylinders])

    @property
    def radii_m(self) -> np.ndarray:
        return np.array([c.radius_m for c in self.cylinders], dtype=float)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def make_world(
    cylinders: list[Cylinder] | tuple[Cylinder, ...],
    start_xy_m: tuple[float, float] = (0.0, 0.0),
    goal_xy_m: tuple[float, float] = (7.0, 0.0),
    vehicle_radius_m: float = 0.2,
    **kw: Any,
) -> World:
    """A world from explicit cylinders, checked: none may overlap the start or
    the goal (within ``vehicle_radius_m``) or another cylinder.

    Raises
    ------
    LoomingError
        For an impossible world.
    """
    s, g = np.asarray(start_xy_m, float), np.asarray(goal_xy_m, float)
    for i, c in enumerate(cylinders):
        if not (c.radius_m > 0 and math.isfinite(c.x_m) and math.isfinite(c.y_m)):
            raise LoomingError(f"cylinder {i} has a bad position or radius: {c}")
        p = np.array([c.x_m, c.y_m])
        if np.linalg.norm(p - s) < c.radius_m + vehicle_radius_m:
            raise LoomingError(f"cylinder {i} at ({c.x_m:.2f}, {c.y_m:.2f}) m overlaps the start {tuple(s)}")
        if np.linalg.norm(p - g) < c.radius_m + vehicle_radius_m:
            raise LoomingError(f"cylinder {i} at ({c.x_m:.2f}, {c.y_m:.2f}) m overlaps the goal {tuple(g)}")
        for j in range(i):
            o = cylinders[j]
            if np.hypot(c.x_m - o.x_m, c.y_m - o.y_m) < c.radius_m + o.radius_m:
                raise LoomingError(f"cylinders {j} and {i} overlap")
    return World(tuple(cylinders), tuple(map(float, s)), tuple(map(float, g)), **kw)


def generate_world(config: WorldConfig = WorldConfig(), rng: np.random.Generator | int | None = None) -> World:
    """Place ``config.n_obstacles`` cylinders at random between start and goal.

    Centres are drawn uniformly in the corridor ``start_clear + r <= x <=
    L - goal_clear - r``, ``|y| <= corridor_width / 2`` and rejected when they
    come nearer than ``min_gap_m`` (surface to surface) to another cylinder.

    Raises
    ------
    LoomingError
        When the cylinders cannot all be placed (more than fit).
    """
    seed = rng if isinstance(rng, (int, np.integer)) else None
    rng = np.random.default_rng(rng)
    c = config
    lo_r, hi_r = c.radius_m
    x_lo, x_hi = c.start_clear_m + hi_r, c.course_length_m - c.goal_clear_m - hi_r
    half_w = c.corridor_width_m / 2.0
    # quick bound: each cylinder needs a disc of radius r + gap/2 that no other shares
    area = (x_hi - x_lo + 2 * hi_r + c.min_gap_m) * (c.corridor_width_m + 2 * hi_r + c.min_gap_m)
    need = c.n_obstacles * math.pi * (lo_r + c.min_gap_m / 2.0) ** 2 / 0.9069  # hexagonal packing density
    if need > area:
        raise LoomingError(
            f"{c.n_obstacles} cylinders (radius >= {lo_r} m, gap {c.min_gap_m} m) do not fit in a "
            f"{x_hi - x_lo:.1f} x {c.corridor_width_m:.1f} m corridor; use fewer obstacles or a larger course"
        )
    placed: list[Cylinder] = []
    tries = 0
    while len(placed) < c.n_obstacles:
        tries += 1
        if tries > 5000:
            raise LoomingError(
                f"could place only {len(placed)} of {c.n_obstacles} cylinders with gap {c.min_gap_m} m "
                f"in the {x_hi - x_lo:.1f} x {c.corridor_width_m:.1f} m corridor; use fewer obstacles or a larger course"
            )
        r = float(rng.uniform(lo_r, hi_r))
        x = float(rng.uniform(x_lo, x_hi))
        y = float(rng.uniform(-half_w, half_w))
        if any(math.hypot(x - o.x_m, y - o.y_m) < r + o.radius_m + c.min_gap_m for o in placed):
            continue
        vel = (0.0, 0.0)
        if c.moving:
            speed = float(rng.uniform(*c.speed_m_s))
            ang = float(rng.uniform(math.pi / 4, 3 * math.pi / 4)) * (1 if rng.random() < 0.5 else -1)
            vel = (speed * math.cos(ang), speed * math.sin(ang))
        off = (float(rng.random()), float(rng.random()))
        placed.append(Cylinder(x, y, r, c.height_m, vel, off))
    return World(
        tuple(placed),
        (0.0, 0.0),
        (float(c.course_length_m), 0.0),
        texture_seed=int(rng.integers(0, 2**31 - 1)),
        texel_radius_mm=c.texel_radius_mm,
        texel_fill=c.texel_fill,
        seed=None if seed is None else int(seed),
    )


def cylinder_texture(world: World) -> tuple[np.ndarray, float]:
    """The paint: a periodic tile of random black discs on white (as the paper's
    cylinders), ``(uint8 image (T, T), tile side in metres)``.

    The discs have radius ``world.texel_radius_mm`` and, sparser, half that; the
    tile holds ``TEXTURE_TILE_PX`` pixels of 4 per big disc radius.
    """
    radius_px = 4.0
    img, _ = make_blobs(TEXTURE_TILE_PX, radius_px, world.texel_fill, world.texture_seed)
    # a second, finer generation of discs (half the radius) so that the paint has
    # texture at the scale of the window both far (the big discs) and near (the small)
    fine, _ = make_blobs(TEXTURE_TILE_PX, radius_px / 2.0, 0.5 * world.texel_fill, world.texture_seed + 1)
    img = np.minimum(img, fine)
    tile_m = TEXTURE_TILE_PX * world.texel_radius_mm / radius_px / 1000.0
    return (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8), tile_m


def _fmt(a: Any) -> str:
    return " ".join(f"{v:.6g}" for v in np.ravel(a))


def _cylinder_mesh(radius_m: float, height_m: float, tile_m: float, offset: tuple[float, float], n_seg: int = 48) -> tuple[str, str, str]:
    """Side of a cylinder as a mesh with texture coordinates that wrap the tile an
    integer number of times around (so the paint has no seam and a density
    within a few percent of the flat tile's)."""
    repeats = max(1, round(2 * math.pi * radius_m / tile_m))
    verts, uv, faces = [], [], []
    for i in range(n_seg + 1):
        a = 2 * math.pi * i / n_seg
        for z in (0.0, height_m):
            verts.append((radius_m * math.cos(a), radius_m * math.sin(a), z))
            uv.append((offset[0] + repeats * i / n_seg, offset[1] + z / tile_m))
    for i in range(n_seg):
        a, b, c, d = 2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3
        faces += [(a, c, b), (b, c, d)]
    return _fmt(verts), _fmt(uv), _fmt(faces)


@dataclass(frozen=True)
class _MjcfParts:
    xml: str
    assets: dict[str, bytes] = field(repr=False)


def world_mjcf(
    world: World,
    vehicle_radius_m: float,
    camera_height_m: float,
    fovy_rad: float,
    width_px: int,
    height_px: int,
) -> _MjcfParts:
    """MJCF text (and its texture asset) of a world with the vehicle.

    The vehicle is a mocap body (moved kinematically by the commanded twist,
    like the paper's velocity-controlled gantry) carrying a pan joint (about
    its ``z``) and a tilt joint (about the pan body's ``y``) that hold the
    camera ``eye``, which looks along the body's ``+x``.  Every cylinder is a
    mocap body too (so moving ones are set directly) with a textured visual
    mesh and a hidden primitive cylinder (group 3) for distance queries.
    """
    import cv2

    tex, tile_m = cylinder_texture(world)
    ok, png = cv2.imencode(".png", tex)
    if not ok:  # pragma: no cover - cv2 always encodes a uint8 image
        raise LoomingError("cannot encode the cylinder texture")
    span = max(abs(world.goal_xy_m[0]), abs(world.goal_xy_m[1])) + 10.0
    meshes, bodies = [], []
    for i, c in enumerate(world.cylinders):
        v, uv, f = _cylinder_mesh(c.radius_m, c.height_m, tile_m, c.texture_offset)
        meshes.append(f'<mesh name="cyl{i}" vertex="{v}" texcoord="{uv}" face="{f}"/>')
        bodies.append(
            f'<body name="cyl{i}" mocap="true" pos="{c.x_m:.6g} {c.y_m:.6g} 0">'
            f'<geom name="cyl{i}_paint" type="mesh" mesh="cyl{i}" material="paint" contype="0" conaffinity="0"/>'
            f'<geom name="cyl{i}" type="cylinder" size="{c.radius_m:.6g} {c.height_m / 2:.6g}" pos="0 0 {c.height_m / 2:.6g}" '
            f'group="3" rgba="1 0 0 0.3" contype="0" conaffinity="0"/></body>'
        )
    gx, gy = world.goal_xy_m
    inertial = '<inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>'
    xml = f"""<mujoco model="looming_course">
  <compiler angle="radian"/>
  <option timestep="0.01" gravity="0 0 0"/>
  <visual>
    <global offwidth="{width_px}" offheight="{height_px}"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.55 0.55 0.55" diffuse="0.45 0.45 0.45" specular="0 0 0"/>
    <map znear="0.02" zfar="60"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="flat" rgb1="0.62 0.62 0.62" rgb2="0.62 0.62 0.62" width="8" height="8"/>
    <texture name="paint" type="2d" file="paint.png"/>
    <material name="paint" texture="paint" specular="0" shininess="0"/>
    {''.join(meshes)}
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="{span:.6g} {span:.6g} 0.1" rgba="0.6 0.6 0.6 1" contype="0" conaffinity="0"/>
    <geom name="goal" type="cylinder" size="{world.goal_radius_m:.6g} 0.002" pos="{gx:.6g} {gy:.6g} 0.002" rgba="0.55 0.65 0.55 1" contype="0" conaffinity="0"/>
    {''.join(bodies)}
    <body name="vehicle" mocap="true" pos="{world.start_xy_m[0]:.6g} {world.start_xy_m[1]:.6g} {camera_height_m:.6g}">
      <geom name="vehicle" type="sphere" size="{vehicle_radius_m:.6g}" group="3" rgba="0 0 1 0.3" contype="0" conaffinity="0"/>
      <body name="pan">{inertial}
        <joint name="pan" type="hinge" axis="0 0 1"/>
        <body name="tilt">{inertial}
          <joint name="tilt" type="hinge" axis="0 -1 0"/>
          <camera name="eye" pos="0 0 0" fovy="{math.degrees(fovy_rad):.6g}" xyaxes="0 -1 0 0 0 1"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>"""
    return _MjcfParts(xml, {"paint.png": png.tobytes()})
