"""The paper's threat rule: sort obstacles by looming, steer between them past a threshold.

Section 5 of the paper: "The looming values of the obstacles are sorted and
the one with the highest looming is considered the highest threat and the
robot changes its course accordingly.  In that process the clearance between
two obstacles is also measured to maintain a safe distance from each of them."

A sighting gives bearing, looming ``L`` and angular half-width ``alpha`` only.
With the vehicle's own speed ``v`` (odometry, not the obstacle's position) a
static obstacle's surface range follows from eq. (1):

.. math:: R = \\frac{v \\cos\\beta}{L},\\qquad D = \\frac{R}{1 - \\sin\\alpha},\\qquad r = D \\sin\\alpha

with ``beta`` the bearing from the direction of travel, ``D`` the distance of
the axis and ``r`` the radius.  An error in ``L`` scales ``D`` and ``r``
together, so the obstacle's angular extent, and hence the heading that
clears its surface, is exact whatever the looming error at the moment of the
sighting; only the clearance margin is in error, and, as the vehicle moves on,
where the obstacle is.  ``ControllerConfig.range_factor`` (0.75) plans with
the obstacle nearer than measured, a margin for a looming that runs low.  :func:`choose_heading` then picks the heading nearest the
goal whose straight path clears every known obstacle by ``clearance_m``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .config import ControllerConfig, VehicleConfig
from .perception import Sighting

__all__ = ["Track", "ThreatMap", "obstacle_from_sighting", "segment_clearance_m", "choose_heading", "ThreatController", "twist_command"]


@dataclass
class Track:
    """What the vehicle believes about one obstacle (world frame)."""

    id: int
    xy_m: np.ndarray
    radius_m: float
    looming_per_s: float
    t_s: float
    n_sightings: int = 1
    threat: bool = False

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["xy_m"] = [float(v) for v in self.xy_m]
        return d


def obstacle_from_sighting(
    sighting: Sighting, cam_xy_m: np.ndarray, speed_m_s: float, heading_rad: float, max_range_m: float = 12.0, range_factor: float = 1.0
) -> tuple[np.ndarray, float] | None:
    """Axis position and radius of a static obstacle from one sighting and the own speed.

    Eq. (1) with the own velocity ``v`` toward bearing ``heading_rad``:
    ``R = v cos(beta) / L``; None when the looming says it is not approached
    (``L <= 0``) or it lies beyond ``max_range_m``.  ``range_factor < 1`` places
    the obstacle nearer than its looming says: a safety margin for a looming that
    runs low (the robust method's runs 15-25 % low on the simulator's cylinders).
    """
    if not sighting.valid or not math.isfinite(sighting.looming_per_s):
        return None
    beta = math.remainder(sighting.bearing_rad - heading_rad, 2 * math.pi)
    closing = speed_m_s * math.cos(beta)
    L = sighting.looming_per_s
    if L <= 1e-6 or closing <= 1e-6:
        return None
    R = range_factor * closing / L
    s = math.sin(min(sighting.half_width_rad, 1.2))
    D = R / (1.0 - s)
    if D > max_range_m:
        return None
    xy = np.asarray(cam_xy_m, float) + D * np.array([math.cos(sighting.bearing_rad), math.sin(sighting.bearing_rad)])
    return xy, D * s


def segment_clearance_m(p0: np.ndarray, p1: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Distance from the segment ``p0 -> p1`` to each circle's boundary (negative inside)."""
    if len(centers) == 0:
        return np.zeros(0)
    d = p1 - p0
    L2 = float(d @ d)
    t = np.clip(((centers - p0) @ d) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(centers))
    closest = p0[None, :] + t[:, None] * d[None, :]
    return np.linalg.norm(centers - closest, axis=1) - radii


def choose_heading(
    pos_xy_m: np.ndarray,
    heading_rad: float,
    goal_xy_m: np.ndarray,
    centers_xy_m: np.ndarray,
    radii_m: np.ndarray,
    vehicle_radius_m: float,
    config: ControllerConfig = ControllerConfig(),
    previous_rad: float | None = None,
) -> tuple[float, float]:
    """Heading nearest the goal whose straight path clears every obstacle.

    Candidates are the goal bearing plus offsets all round in 2 degree steps; a
    candidate's path runs ``lookahead_m`` (or to the goal, if nearer).  It is
    acceptable when it keeps ``clearance_m`` between the vehicle's surface and
    every obstacle's (or, from an obstacle already nearer than that, comes no
    nearer); among those the one nearest the goal bearing (with a small cost
    for turning, and one for leaving ``previous_rad``, the last choice, so that
    the vehicle does not dither between two gaps) wins; if none is, the one
    that violates least.
    Returns ``(heading_rad, clearance_m)`` of the choice.
    """
    p = np.asarray(pos_xy_m, float)
    g = np.asarray(goal_xy_m, float)
    to_goal = g - p
    goal_dist = float(np.linalg.norm(to_goal))
    theta_g = math.atan2(to_goal[1], to_goal[0])
    if len(centers_xy_m) == 0:
        return theta_g, math.inf
    offsets = np.radians(np.concatenate([[0.0], np.arange(2.0, 181.0, 2.0).repeat(2) * np.tile([1.0, -1.0], 90)]))
    th = theta_g + offsets
    length = np.full(offsets.shape, config.lookahead_m)
    length[0] = min(config.lookahead_m, goal_dist)
    d = length[:, None] * np.stack([np.cos(th), np.sin(th)], axis=1)  # (M, 2) path vectors
    rel = np.asarray(centers_xy_m, float)[None, :, :] - p[None, None, :]  # (1, N, 2)
    reach = (np.asarray(radii_m, float) + vehicle_radius_m)[None, :]
    L2 = np.maximum((d * d).sum(axis=1), 1e-12)[:, None]
    t = np.clip((rel * d[:, None, :]).sum(axis=2) / L2, 0.0, 1.0)  # (M, N)
    gap = np.linalg.norm(rel - t[:, :, None] * d[:, None, :], axis=2) - reach
    # keep clearance_m from each obstacle, or, when already nearer, come no nearer
    now = np.linalg.norm(rel[0], axis=1) - reach[0]
    need = np.minimum(config.clearance_m, now - 0.01)[None, :]
    ok = (gap >= need).all(axis=1)
    clr = gap.min(axis=1)
    if not ok.any():
        i = int(np.argmax((gap - need).min(axis=1)))
        return float(th[i]), float(clr[i])
    turn = np.abs(np.remainder(th - heading_rad + np.pi, 2 * np.pi) - np.pi)
    cost = np.abs(offsets) + 0.25 * turn
    if previous_rad is not None:  # hysteresis: keep to the side already chosen
        cost = cost + 0.75 * np.abs(np.remainder(th - previous_rad + np.pi, 2 * np.pi) - np.pi)
    cost = np.where(ok, cost, np.inf)
    i = int(np.argmin(cost))
    return float(th[i]), float(clr[i])


class ThreatMap:
    """Obstacles seen so far, associated by bearing, with their looming."""

    def __init__(self, config: ControllerConfig, vehicle: VehicleConfig) -> None:
        self.config, self.vehicle = config, vehicle
        self.tracks: list[Track] = []
        self._next = 0

    def reset(self) -> None:
        self.tracks, self._next = [], 0

    def add(self, sighting: Sighting, cam_xy_m: np.ndarray, speed_m_s: float, heading_rad: float) -> Track | None:
        est = obstacle_from_sighting(sighting, cam_xy_m, speed_m_s, heading_rad, range_factor=self.config.range_factor)
        if est is None:
            return None
        xy, r = est
        dist = float(np.linalg.norm(xy - cam_xy_m))
        for tr in self.tracks:  # same obstacle: its believed extent overlaps the sighting's bearing
            rel = tr.xy_m - cam_xy_m
            d_tr = float(np.linalg.norm(rel))
            b_tr = math.atan2(rel[1], rel[0])
            tol = math.asin(min(1.0, tr.radius_m / max(d_tr, 1e-6))) + sighting.half_width_rad
            if abs(math.remainder(b_tr - sighting.bearing_rad, 2 * math.pi)) <= tol and 0.5 < dist / max(d_tr, 1e-6) < 2.0:
                w_new = 1.0 / max(dist, 0.3)
                w_old = 1.0 / max(d_tr, 0.3)
                tr.xy_m = (w_old * tr.xy_m + 2.0 * w_new * xy) / (w_old + 2.0 * w_new)
                tr.radius_m = (w_old * tr.radius_m + 2.0 * w_new * r) / (w_old + 2.0 * w_new)
                tr.looming_per_s, tr.t_s = sighting.looming_per_s, sighting.t_s
                tr.n_sightings += 1
                return tr
        tr = Track(self._next, xy, r, sighting.looming_per_s, sighting.t_s)
        self._next += 1
        self.tracks.append(tr)
        return tr

    def predicted_looming(self, tr: Track, pos_xy_m: np.ndarray, speed_m_s: float, heading_rad: float) -> float:
        """Looming of a (static) track now, eq. (1): ``v cos(beta) / (|c - p| - r)``."""
        rel = tr.xy_m - pos_xy_m
        R = max(float(np.linalg.norm(rel)) - tr.radius_m, 0.05)
        beta = math.atan2(rel[1], rel[0]) - heading_rad
        return speed_m_s * math.cos(beta) / R

    def prune(self, pos_xy_m: np.ndarray, goal_xy_m: np.ndarray) -> None:
        """Drop obstacles left behind: more than ``forget_behind_m`` behind the
        vehicle along the direction to the goal."""
        to_goal = np.asarray(goal_xy_m, float) - pos_xy_m
        n = float(np.linalg.norm(to_goal))
        if n < 1e-9:
            return
        u = to_goal / n
        self.tracks = [tr for tr in self.tracks if float((tr.xy_m - pos_xy_m) @ u) > -(tr.radius_m + self.config.forget_behind_m)]


def twist_command(
    pos_m: np.ndarray, yaw_rad: float, roll_rad: float, pitch_rad: float, heading_rad: float, speed_m_s: float, vehicle: VehicleConfig, config: ControllerConfig
) -> np.ndarray:
    """Body twist that flies at ``speed_m_s`` toward ``heading_rad``, level, at ``vehicle.height_m``."""
    k = config.attitude_gain_per_s
    yaw_rate = config.heading_gain_per_s * math.remainder(heading_rad - yaw_rad, 2 * math.pi)
    tw = np.array([speed_m_s, 0.0, k * (vehicle.height_m - float(pos_m[2])), -k * roll_rad, -k * pitch_rad, yaw_rate])
    tw[:3] = np.clip(tw[:3], -vehicle.max_speed_m_s, vehicle.max_speed_m_s)
    tw[3:] = np.clip(tw[3:], -vehicle.max_rate_rad_s, vehicle.max_rate_rad_s)
    return tw


@dataclass
class ControlDecision:
    heading_rad: float
    speed_m_s: float
    avoiding: bool
    top_looming_per_s: float
    clearance_m: float
    threats: list[int] = field(default_factory=list)


class ThreatController:
    """Heads for the goal; when the highest looming crosses the threshold, steers
    between the known obstacles keeping ``clearance_m`` from each."""

    def __init__(self, config: ControllerConfig, vehicle: VehicleConfig) -> None:
        self.config, self.vehicle = config, vehicle
        self.map = ThreatMap(config, vehicle)
        self._previous: float | None = None

    def reset(self) -> None:
        self.map.reset()
        self._previous: float | None = None

    def decide(self, pos_xy_m: np.ndarray, yaw_rad: float, goal_xy_m: np.ndarray, speed_m_s: float) -> ControlDecision:
        cfg = self.config
        m = self.map
        m.prune(pos_xy_m, goal_xy_m)
        ranked = sorted(((m.predicted_looming(t, pos_xy_m, speed_m_s, yaw_rad), t) for t in m.tracks), key=lambda x: -x[0])
        top = ranked[0][0] if ranked else 0.0
        for L, t in ranked:  # the threat rule: a track whose looming crossed the threshold stays a threat until passed
            if L >= cfg.looming_threshold_per_s:
                t.threat = True
        threats = [t for _, t in ranked if t.threat]
        g = np.asarray(goal_xy_m, float)
        if not threats:
            self._previous = None
            to_goal = g - pos_xy_m
            return ControlDecision(math.atan2(to_goal[1], to_goal[0]), self.vehicle.cruise_speed_m_s, False, top, math.inf)
        near = [t for t in m.tracks if t.threat or float(np.linalg.norm(t.xy_m - pos_xy_m)) < cfg.lookahead_m + 1.0]
        centers = np.array([t.xy_m for t in near])
        radii = np.array([t.radius_m for t in near])
        heading, clr = choose_heading(pos_xy_m, yaw_rad, g, centers, radii, self.vehicle.radius_m, cfg, self._previous)
        self._previous = heading
        # turn first, then go: slow down while the heading is far off
        err = math.remainder(heading - yaw_rad, 2 * math.pi)
        speed = self.vehicle.cruise_speed_m_s * float(np.clip(math.cos(err), 0.2, 1.0))
        return ControlDecision(heading, speed, True, top, clr, [t.id for t in threats])
