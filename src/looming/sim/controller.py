r"""The paper's threat rule: rank obstacles by looming, steer between them past a threshold.

Section 5 of the paper: "The looming values of the obstacles are sorted and
the one with the highest looming is considered the highest threat and the
robot changes its course accordingly.  In that process the clearance between
two obstacles is also measured to maintain a safe distance from each of them."

A sighting gives bearing, looming ``L`` and angular half-width ``alpha``
only.  Each obstacle has a track (:class:`~looming.sim.tracker.ObstacleTrack`,
a small Kalman filter over its sightings and the vehicle's own motion) that
holds where it is, how it moves and how large it is; a first sighting places
it as if it stood still, eq. (1) with the own speed ``v``:

.. math:: R = \frac{v \cos\beta}{L},\qquad D = \frac{R}{1 - \sin\alpha},\qquad r = D \sin\alpha

(:func:`obstacle_from_sighting`), and later sightings correct position,
velocity and radius together: a steady bearing under a rising looming is a
collision course, a drifting bearing a crossing.  An error in ``L`` scales
``D`` and ``r`` together, so the obstacle's angular extent, and hence the
heading that clears its surface, is exact whatever the looming error.

The threat rule: the tracks are ranked by the looming they will have now
(predicted from the track, :meth:`ThreatMap.predicted_looming`); one whose
looming crosses ``looming_threshold_per_s``, or whose predicted motion brings
it within the clearance of the vehicle's straight path within the look-ahead
(a collision course), is a threat until it is passed.  :func:`choose_heading`
then picks the heading nearest the goal whose straight path, flown at the
cruise speed, keeps ``clearance_m`` from every known obstacle *as it moves*.
The same controller runs for the ``oracle`` and ``measured`` perception.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .config import ControllerConfig, VehicleConfig
from .perception import Sighting
from .tracker import ObstacleTrack, TrackerConfig, TrackSet

__all__ = [
    "Track",
    "ThreatMap",
    "obstacle_from_sighting",
    "segment_clearance_m",
    "closest_approach",
    "choose_heading",
    "ThreatController",
    "twist_command",
]

#: the tracks of :mod:`looming.sim.tracker` (the name the controller has always used)
Track = ObstacleTrack


def obstacle_from_sighting(
    sighting: Sighting, cam_xy_m: np.ndarray, speed_m_s: float, heading_rad: float, max_range_m: float = 12.0, range_factor: float = 1.0
) -> tuple[np.ndarray, float] | None:
    """Axis position and radius of a static obstacle from one sighting and the own speed.

    Eq. (1) with the own velocity ``v`` toward bearing ``heading_rad``:
    ``R = v cos(beta) / L``; None when the looming says it is not approached
    (``L <= 0``) or it lies beyond ``max_range_m``.  ``range_factor`` scales the
    range (1: as measured; the controller uses 1).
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


def closest_approach(rel_xy: np.ndarray, rel_vel: np.ndarray, horizon_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Time in ``[0, horizon_s]`` and distance of the closest approach of points at ``rel_xy``
    moving at ``rel_vel`` (both ``(..., 2)``) to the origin."""
    v2 = np.maximum((rel_vel * rel_vel).sum(axis=-1), 1e-12)
    t = np.clip(-(rel_xy * rel_vel).sum(axis=-1) / v2, 0.0, horizon_s)
    d = np.linalg.norm(rel_xy + t[..., None] * rel_vel, axis=-1)
    return t, d


def choose_heading(
    pos_xy_m: np.ndarray,
    heading_rad: float,
    goal_xy_m: np.ndarray,
    centers_xy_m: np.ndarray,
    radii_m: np.ndarray,
    vehicle_radius_m: float,
    config: ControllerConfig = ControllerConfig(),
    previous_rad: float | None = None,
    velocities_m_s: np.ndarray | None = None,
    speed_m_s: float = 0.5,
) -> tuple[float, float]:
    """Heading nearest the goal whose straight path clears every obstacle.

    Candidates are the goal bearing plus offsets all round in 2 degree steps; a
    candidate's path runs ``lookahead_m`` (or to the goal, if nearer) at
    ``speed_m_s``, while each obstacle moves on at ``velocities_m_s`` (none: all
    static, and the check is the distance from each centre to the path segment).
    It is acceptable when it keeps ``clearance_m`` between the vehicle's surface and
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
    speed = max(float(speed_m_s), 1e-3)
    horizon = length / speed  # (M,)
    rel = np.asarray(centers_xy_m, float)[None, :, :] - p[None, None, :]  # (1, N, 2)
    w = np.zeros_like(rel) if velocities_m_s is None else np.asarray(velocities_m_s, float).reshape(1, -1, 2)
    v = speed * np.stack([np.cos(th), np.sin(th)], axis=1)[:, None, :]  # (M, 1, 2)
    reach = (np.asarray(radii_m, float) + vehicle_radius_m)[None, :]
    rel_vel = w - v  # obstacle relative to the vehicle, (M, N, 2)
    v2 = np.maximum((rel_vel * rel_vel).sum(axis=2), 1e-12)
    t = np.clip(-(rel * rel_vel).sum(axis=2) / v2, 0.0, horizon[:, None])
    gap = np.linalg.norm(rel + t[:, :, None] * rel_vel, axis=2) - reach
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
    """The tracked obstacles (:class:`~looming.sim.tracker.TrackSet`) and what the
    controller asks of them: where each is now, its looming now, when it was last seen."""

    def __init__(self, config: ControllerConfig, vehicle: VehicleConfig, tracker: TrackerConfig | None = None) -> None:
        self.config, self.vehicle = config, vehicle
        self.set = TrackSet(tracker or TrackerConfig())
        self.t_s = 0.0

    @property
    def tracks(self) -> list[ObstacleTrack]:
        return self.set.tracks

    def reset(self) -> None:
        self.set.reset()
        self.t_s = 0.0

    def add(self, sighting: Sighting, cam_xy_m: np.ndarray, speed_m_s: float, heading_rad: float, cam_vel_m_s: np.ndarray | None = None) -> ObstacleTrack | None:
        """Fold a sighting into the tracks.  ``cam_vel_m_s`` is the camera's world velocity
        (default: ``speed_m_s`` along ``heading_rad``)."""
        if cam_vel_m_s is None:
            cam_vel_m_s = speed_m_s * np.array([math.cos(heading_rad), math.sin(heading_rad)])
        rf = self.config.range_factor
        if rf != 1.0 and sighting.valid and math.isfinite(sighting.looming_per_s):
            sighting = Sighting(sighting.t_s, sighting.bearing_rad, sighting.looming_per_s / rf, sighting.half_width_rad, True, sighting.reason, sighting.frames)
        return self.set.add(sighting, np.asarray(cam_xy_m, float), np.asarray(cam_vel_m_s, float)[:2])

    def add_many(self, sightings: list[Sighting], cam_xy_m: np.ndarray, cam_vel_m_s: np.ndarray) -> list[ObstacleTrack | None]:
        """Fold in the sightings of one instant (each to a different track)."""
        rf = self.config.range_factor
        if rf != 1.0:
            sightings = [
                Sighting(s.t_s, s.bearing_rad, s.looming_per_s / rf, s.half_width_rad, s.valid, s.reason, s.frames) if s.valid else s for s in sightings
            ]
        return self.set.add_many(sightings, np.asarray(cam_xy_m, float), np.asarray(cam_vel_m_s, float)[:2])

    def state_now(self, tr: ObstacleTrack, t_s: float | None = None) -> tuple[np.ndarray, np.ndarray, float, float]:
        """``(centre, velocity, radius, position sigma)`` of a track predicted to ``t_s`` (default: the map's time)."""
        x, P = tr.predicted(self.t_s if t_s is None else t_s)
        sig = float(math.sqrt(max(np.linalg.eigvalsh(P[:2, :2]).max(), 0.0)))
        return x[:2], x[2:4], float(max(x[4], 0.02)), sig

    def predicted_looming(self, tr: ObstacleTrack, pos_xy_m: np.ndarray, speed_m_s: float, heading_rad: float, t_s: float | None = None) -> float:
        """Looming of a track now, eq. (1) with its motion: ``u . (v - w) / (|c - p| - r)``."""
        c, w, r, _ = self.state_now(tr, t_s)
        rel = c - np.asarray(pos_xy_m, float)
        d = float(np.linalg.norm(rel))
        R = max(d - r, 0.05)
        v = speed_m_s * np.array([math.cos(heading_rad), math.sin(heading_rad)])
        return float((rel / max(d, 1e-9)) @ (v - w)) / R

    def prune(self, pos_xy_m: np.ndarray, goal_xy_m: np.ndarray) -> None:
        """Drop obstacles left behind: more than ``forget_behind_m`` behind the
        vehicle along the direction to the goal."""
        to_goal = np.asarray(goal_xy_m, float) - pos_xy_m
        n = float(np.linalg.norm(to_goal))
        if n < 1e-9:
            return
        u = to_goal / n
        keep = []
        forget = self.set.config.forget_s
        for tr in self.set.tracks:
            if self.t_s - tr.last_seen_s > forget:
                continue  # not seen for long: what it was is no guide any more
            c, _, r, _ = self.state_now(tr)
            if float((c - pos_xy_m) @ u) > -(r + self.config.forget_behind_m):
                keep.append(tr)
        self.set.tracks = keep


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
    refixate_xy_m: np.ndarray | None = None


class ThreatController:
    """Heads for the goal; when the highest looming crosses the threshold (or a tracked
    obstacle is on a collision course), steers between the known obstacles keeping
    ``clearance_m`` from each as they move."""

    def __init__(self, config: ControllerConfig, vehicle: VehicleConfig) -> None:
        self.config, self.vehicle = config, vehicle
        self.map = ThreatMap(config, vehicle)
        self._previous: float | None = None

    def reset(self) -> None:
        self.map.reset()
        self._previous: float | None = None

    def decide(self, pos_xy_m: np.ndarray, yaw_rad: float, goal_xy_m: np.ndarray, speed_m_s: float, t_s: float | None = None) -> ControlDecision:
        cfg = self.config
        m = self.map
        if t_s is not None:
            m.t_s = float(t_s)
        pos_xy_m = np.asarray(pos_xy_m, float)
        m.prune(pos_xy_m, goal_xy_m)
        g = np.asarray(goal_xy_m, float)
        to_goal = g - pos_xy_m
        theta_g = math.atan2(to_goal[1], to_goal[0])
        cruise = self.vehicle.cruise_speed_m_s
        states = {tr.id: m.state_now(tr) for tr in m.tracks}
        # looming each track will have with the vehicle flying on at the cruise speed
        ranked = sorted(((m.predicted_looming(t, pos_xy_m, cruise, yaw_rad), t) for t in m.tracks), key=lambda x: -x[0])
        top = ranked[0][0] if ranked else 0.0
        horizon = cfg.lookahead_m / cruise
        u_g = cruise * np.array([math.cos(theta_g), math.sin(theta_g)])
        for L, t in ranked:  # the threat rule: a threat stays one until passed
            if L >= cfg.looming_threshold_per_s:
                t.threat = True
                continue
            c, w, r, sig = states[t.id]
            tc, dc = closest_approach((c - pos_xy_m)[None], (w - u_g)[None], horizon)
            if dc[0] < r + self.vehicle.radius_m + cfg.clearance_m + min(sig, cfg.uncertainty_cap_m) and tc[0] > 0:
                t.threat = True  # a collision course on the way to the goal
        threats = [t for _, t in ranked if t.threat]
        refix = self._refixate(threats, pos_xy_m, yaw_rad)
        if not threats:
            self._previous = None
            return ControlDecision(theta_g, cruise, False, top, math.inf, [], refix)
        near = [t for t in m.tracks if t.threat or float(np.linalg.norm(states[t.id][0] - pos_xy_m)) < cfg.lookahead_m + 1.0]
        centers = np.array([states[t.id][0] for t in near])
        vels = np.array([states[t.id][1] for t in near])
        radii = np.array([states[t.id][2] + min(states[t.id][3], cfg.uncertainty_cap_m) for t in near])
        heading, clr = choose_heading(pos_xy_m, yaw_rad, g, centers, radii, self.vehicle.radius_m, cfg, self._previous, vels, cruise)
        self._previous = heading
        # turn first, then go: slow down while the heading is far off
        err = math.remainder(heading - yaw_rad, 2 * math.pi)
        speed = cruise * float(np.clip(math.cos(err), 0.2, 1.0))
        return ControlDecision(heading, speed, True, top, clr, [t.id for t in threats], refix)

    def _refixate(self, threats: list[ObstacleTrack], pos_xy_m: np.ndarray, yaw_rad: float) -> np.ndarray | None:
        """Where (world ``xy``, now) the head should look again: the threat with the highest
        looming among those not seen for ``refixate_s`` that move (or whose place has
        grown uncertain) and are still ahead (within ``refixate_sector_rad`` of the
        heading; one being passed needs no more looks)."""
        for t in threats:
            if self.map.t_s - t.last_seen_s < self.config.refixate_s:
                continue
            c, w, _, sig = self.map.state_now(t)
            if float(np.hypot(*w)) < self.config.refixate_speed_m_s and sig < self.config.refixate_sigma_m:
                continue  # a still obstacle, well placed: the scan comes back to it anyway
            rel = c - pos_xy_m
            if abs(math.remainder(math.atan2(rel[1], rel[0]) - yaw_rad, 2 * math.pi)) <= self.config.refixate_sector_rad:
                return np.asarray(c, float)
        return None
