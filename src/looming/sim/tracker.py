"""One small filter per obstacle: where it is, how it moves, from bearing, width and looming.

A :class:`~looming.sim.perception.Sighting` gives three numbers about one
obstacle: its world bearing ``b``, its angular half-width ``alpha`` and (when
the window fitted on it) its looming ``L``.  With the vehicle's own position
``p`` and velocity ``v`` (odometry) these are functions of the obstacle's
state ``x = (c_x, c_y, w_x, w_y, r)`` (axis position, velocity, radius):

.. math::

    b = \\operatorname{atan2}(c - p),\\quad
    \\sin\\alpha = r / D,\\quad
    L = -\\frac{\\dot R}{R} = \\frac{u \\cdot (v - w)}{D - r}

with ``D = |c - p|``, ``u = (c - p) / D``.  :class:`ObstacleTrack` is an
extended Kalman filter on ``x`` with a constant-velocity model: the first
sighting places the obstacle as if it stood still (``R = v cos(beta) / L``,
eq. 1) with a wide range and velocity uncertainty; every later sighting
corrects position, velocity and radius together.  A steady bearing while the
looming rises (a collision course) and a bearing that drifts (a crossing)
both end up in ``w``.  Nothing here knows whether the sightings come from the
images or from the simulator.

:class:`TrackSet` associates sightings with tracks by bearing and width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .perception import Sighting

__all__ = ["TrackerConfig", "ObstacleTrack", "TrackSet", "sighting_model", "initial_state"]


@dataclass(frozen=True)
class TrackerConfig:
    """Noise of the sightings and priors of the fit (the same for every perception mode).

    Attributes
    ----------
    bearing_sigma_rad : float
        Standard deviation of a sighting's bearing.
    width_sigma_frac, width_sigma_rad : float
        Of its half-width: ``frac * alpha + rad``.
    looming_sigma_per_s, looming_sigma_frac : float
        Of its looming: ``per_s + frac * |L|``.
    speed_sigma_m_s : float
        Prior spread of each velocity component (obstacles are taken still unless
        their sightings say otherwise).
    gain_sigma : float
        Prior spread of the log of the looming gain ``k`` (measured looming = ``k`` x
        true looming): a method that reads low or high is found out from the
        obstacle's growing width and its bearings, and the range follows those.
    radius_prior_m, radius_sigma_log : float
        Prior on the radius (log-normal): it fixes the range of an obstacle seen
        without looming (too narrow for the window); ten times wider once a
        looming has been measured.
    window : int
        Sightings kept per track (the most recent).
    min_spacing_s : float
        A sighting less than this after the track's last kept one replaces it
        (the oracle sees every obstacle on every frame).
    max_range_m : float
        Ranges are capped here.
    max_speed_m_s, radius_bounds_m, gain_bounds : float, tuple
        Bounds of the fit: obstacle speed per axis, radius, looming gain.
    forget_s : float
        A track not sighted for this long is dropped.
    """

    bearing_sigma_rad: float = math.radians(1.0)
    width_sigma_frac: float = 0.12
    width_sigma_rad: float = math.radians(0.3)
    looming_sigma_per_s: float = 0.02
    looming_sigma_frac: float = 0.15
    speed_sigma_m_s: float = 0.12
    gain_sigma: float = 0.3
    radius_prior_m: float = 0.2
    radius_sigma_log: float = 0.7
    window: int = 14
    min_spacing_s: float = 0.25
    max_range_m: float = 12.0
    max_speed_m_s: float = 0.4
    radius_bounds_m: tuple[float, float] = (0.03, 1.0)
    gain_bounds: tuple[float, float] = (0.3, 3.0)
    forget_s: float = 8.0


def sighting_model(x: np.ndarray, cam_xy_m: np.ndarray, cam_vel_m_s: np.ndarray) -> np.ndarray:
    """``(bearing, half-width, looming)`` of an obstacle in state ``x = (c_x, c_y, w_x, w_y, r)``
    seen from ``cam_xy_m`` moving at ``cam_vel_m_s``."""
    rel = x[:2] - cam_xy_m
    D = max(float(math.hypot(rel[0], rel[1])), 1e-6)
    r = max(float(x[4]), 1e-3)
    u = rel / D
    R = max(D - r, 0.05)
    L = float(u @ (np.asarray(cam_vel_m_s, float) - x[2:4])) / R
    return np.array([math.atan2(rel[1], rel[0]), math.asin(min(r / D, 0.999)), L])


def initial_state(s: Sighting, cam_xy_m: np.ndarray, cam_vel_m_s: np.ndarray, cfg: TrackerConfig, gain: float = 1.0) -> np.ndarray:
    """State ``(c_x, c_y, w_x, w_y, r)`` of a new track from its first sighting, the obstacle
    taken still (eq. 1, ``R = v cos(beta) / (L / gain)``) or, without a looming, of the prior radius."""
    b, a = s.bearing_rad, max(min(s.half_width_rad, 1.2), 1e-3)
    ub = np.array([math.cos(b), math.sin(b)])
    closing = float(np.asarray(cam_vel_m_s, float) @ ub)
    sa = math.sin(a)
    if s.valid and math.isfinite(s.looming_per_s) and s.looming_per_s > 1e-3 and closing > 1e-3:
        D = min(gain * closing / s.looming_per_s / (1.0 - sa), cfg.max_range_m)
    else:
        D = float(np.clip(cfg.radius_prior_m / sa, 0.8, cfg.max_range_m))
    return np.array([cam_xy_m[0] + D * ub[0], cam_xy_m[1] + D * ub[1], 0.0, 0.0, D * sa])


@dataclass
class _Obs:
    t: float
    b: float
    a: float
    L: float  # NaN: not measured
    p: np.ndarray
    v: np.ndarray


@dataclass
class ObstacleTrack:
    """One obstacle as the vehicle believes it: the least-squares fit of a still-or-steadily
    moving cylinder ``(c_x, c_y, w_x, w_y, r)`` (and the looming gain ``k``) to its recent
    sightings, the centre given at ``t_s`` (its last sighting)."""

    id: int
    x: np.ndarray
    t_s: float
    looming_per_s: float
    last_seen_s: float
    n_sightings: int = 1
    threat: bool = False
    gain: float = 1.0
    cov: np.ndarray = field(default_factory=lambda: np.diag([1.0, 1.0, 0.0144, 0.0144]))  # of (c_x, c_y, w_x, w_y)
    obs: list[_Obs] = field(default_factory=list, repr=False)

    @property
    def xy_m(self) -> np.ndarray:
        return self.x[:2].copy()

    @property
    def velocity_m_s(self) -> np.ndarray:
        return self.x[2:4].copy()

    @property
    def radius_m(self) -> float:
        return float(max(self.x[4], 0.02))

    def predicted(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """State at ``t_s`` (constant velocity) and the 2 x 2 covariance of its centre."""
        dt = t_s - self.t_s
        x = self.x.copy()
        x[:2] = x[:2] + dt * x[2:4]
        J = np.array([[1.0, 0.0, dt, 0.0], [0.0, 1.0, 0.0, dt]])
        return x, J @ self.cov @ J.T

    def position_sigma_m(self, t_s: float | None = None) -> float:
        _, P = self.predicted(self.t_s if t_s is None else t_s)
        return float(math.sqrt(max(np.linalg.eigvalsh(P).max(), 0.0)))

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "xy_m": [float(v) for v in self.x[:2]],
            "velocity_m_s": [float(v) for v in self.x[2:4]],
            "radius_m": self.radius_m,
            "looming_gain": float(self.gain),
            "looming_per_s": float(self.looming_per_s),
            "t_s": float(self.t_s),
            "n_sightings": self.n_sightings,
            "threat": self.threat,
        }

    # --- the fit ----------------------------------------------------------------------
    def add(self, s: Sighting, cam_xy_m: np.ndarray, cam_vel_m_s: np.ndarray, cfg: TrackerConfig, gain_prior: float = 1.0) -> None:
        """Add a sighting and refit."""
        L = float(s.looming_per_s) if (s.valid and math.isfinite(s.looming_per_s)) else math.nan
        o = _Obs(float(s.t_s), float(s.bearing_rad), float(s.half_width_rad), L, np.asarray(cam_xy_m, float).copy(), np.asarray(cam_vel_m_s, float).copy())
        if self.obs and o.t - self.obs[-1].t < cfg.min_spacing_s and len(self.obs) > 1:
            self.obs[-1] = o
        else:
            self.obs.append(o)
        del self.obs[: -cfg.window]
        self.n_sightings += 1
        self.last_seen_s = o.t
        if math.isfinite(L):
            self.looming_per_s = L
        self.fit(cfg, gain_prior)

    def fit(self, cfg: TrackerConfig, gain_prior: float = 1.0) -> None:
        from scipy.optimize import least_squares

        obs = self.obs
        t_ref = obs[-1].t
        ts = np.array([o.t - t_ref for o in obs])
        bs = np.array([o.b for o in obs])
        as_ = np.array([o.a for o in obs])
        Ls = np.array([o.L for o in obs])
        ps = np.array([o.p for o in obs])
        vs = np.array([o.v for o in obs])
        mL = np.isfinite(Ls)
        sb = cfg.bearing_sigma_rad
        sa = cfg.width_sigma_frac * as_ + cfg.width_sigma_rad
        sl = cfg.looming_sigma_per_s + cfg.looming_sigma_frac * np.abs(np.where(mL, Ls, 0.0))
        lr0 = math.log(cfg.radius_prior_m)
        lk0 = math.log(gain_prior)
        sr = cfg.radius_sigma_log if not mL.any() else 10.0 * cfg.radius_sigma_log  # the size prior only ranges what looming did not

        def resid(th: np.ndarray) -> np.ndarray:
            c = th[:2][None, :] + ts[:, None] * th[2:4][None, :]
            rel = c - ps
            D = np.maximum(np.hypot(rel[:, 0], rel[:, 1]), 1e-6)
            r = math.exp(th[4])
            u = rel / D[:, None]
            R = np.maximum(D - r, 0.05)
            Lm = math.exp(th[5]) * ((u * (vs - th[2:4][None, :])).sum(axis=1)) / R
            eb = np.remainder(np.arctan2(rel[:, 1], rel[:, 0]) - bs + np.pi, 2 * np.pi) - np.pi
            ea = np.arcsin(np.minimum(r / D, 0.999)) - as_
            el = np.where(mL, Lm - np.where(mL, Ls, 0.0), 0.0) / sl
            prior = [th[2] / cfg.speed_sigma_m_s, th[3] / cfg.speed_sigma_m_s, (th[5] - lk0) / cfg.gain_sigma, (th[4] - lr0) / sr]
            return np.concatenate([eb / sb, ea / sa, el, prior])

        x = self.x
        # the previous fit carried to the new reference time, as the start
        th0 = np.array([x[0] + (t_ref - self.t_s) * x[2], x[1] + (t_ref - self.t_s) * x[3], x[2], x[3], math.log(max(x[4], 0.02)), math.log(max(self.gain, 0.05))])
        # physical bounds: obstacles slower than max_speed_m_s, radii in radius_bounds_m, gains in gain_bounds
        vmax = cfg.max_speed_m_s
        lo = np.array([-np.inf, -np.inf, -vmax, -vmax, math.log(cfg.radius_bounds_m[0]), math.log(cfg.gain_bounds[0])])
        hi = np.array([np.inf, np.inf, vmax, vmax, math.log(cfg.radius_bounds_m[1]), math.log(cfg.gain_bounds[1])])
        th0 = np.clip(th0, lo + 1e-9, hi - 1e-9)
        try:
            # a robust loss: a looming or a width far off (a merged run, a failed match) weighs little
            sol = least_squares(resid, th0, bounds=(lo, hi), method="trf", loss="soft_l1", f_scale=2.0, xtol=1e-6, ftol=1e-6, max_nfev=60)
            th = sol.x
            J = sol.jac
            cov6 = np.linalg.pinv(J.T @ J)
        except (ValueError, np.linalg.LinAlgError):  # pragma: no cover - keeps the previous fit
            return
        p_last = obs[-1].p
        rel = th[:2] - p_last
        D = float(np.hypot(*rel))
        r = float(math.exp(th[4]))
        if not np.all(np.isfinite(th)) or D < r + 0.05 or D > cfg.max_range_m:
            r = min(r, 0.5 * min(D, cfg.max_range_m)) if math.isfinite(D) else r
            D = float(np.clip(D, r + 0.05, cfg.max_range_m)) if math.isfinite(D) else r + 1.0
            if not np.all(np.isfinite(th)):
                return
            th[:2] = p_last + rel / max(float(np.hypot(*rel)), 1e-6) * D
        self.x = np.array([th[0], th[1], th[2], th[3], r])
        self.gain = float(math.exp(th[5]))
        self.cov = cov6[:4, :4]
        self.t_s = t_ref


class TrackSet:
    """The tracks of the obstacles seen so far; each sighting goes to the track whose
    predicted bearing and width it overlaps best, or starts a new one."""

    def __init__(self, config: TrackerConfig = TrackerConfig()) -> None:
        self.config = config
        self.tracks: list[ObstacleTrack] = []
        self._next = 0
        self._gains: dict[int, float] = {}

    def reset(self) -> None:
        self.tracks, self._next = [], 0
        self._gains = {}

    @property
    def gain(self) -> float:
        """The looming gain of the episode so far: the median over the tracks whose fit has
        seen the obstacle long enough (at least 4 sightings over 1.5 s) to tell it; 1 before."""
        g = list(self._gains.values())
        return float(math.exp(np.median(np.log(g)))) if g else 1.0

    def _note_gain(self, tr: ObstacleTrack) -> None:
        if len(tr.obs) >= 4 and tr.obs[-1].t - tr.obs[0].t >= 1.5 and sum(math.isfinite(o.L) for o in tr.obs) >= 3:
            self._gains[tr.id] = tr.gain

    def _cost(self, tr: ObstacleTrack, s: Sighting, cam_xy_m: np.ndarray, cam_vel_m_s: np.ndarray) -> float:
        """How well a sighting fits a track's prediction (inf: outside the gate): bearing within
        the two half-widths, width within a factor 1.6, looming within three sigmas."""
        cfg = self.config
        x, _ = tr.predicted(s.t_s)
        b, a, L = sighting_model(x, cam_xy_m, cam_vel_m_s)
        L *= tr.gain
        db = abs(math.remainder(b - s.bearing_rad, 2 * math.pi))
        gate = a + s.half_width_rad + math.radians(3.0)
        ratio = abs(math.log(max(s.half_width_rad, 1e-4) / max(a, 1e-4)))
        if db > gate or ratio > math.log(1.6):
            return math.inf
        cost = db / gate + ratio / math.log(1.6)
        if s.valid and math.isfinite(s.looming_per_s) and tr.n_sightings >= 3:
            sl = cfg.looming_sigma_per_s + cfg.looming_sigma_frac * abs(s.looming_per_s)
            dl = abs(L - s.looming_per_s) / sl
            if dl > 3.0:
                return math.inf
            cost += dl / 3.0
        return cost

    def add(self, s: Sighting, cam_xy_m: np.ndarray, cam_vel_m_s: np.ndarray) -> ObstacleTrack | None:
        """Fold a sighting in; returns its track (None for a sighting that says nothing)."""
        out = self.add_many([s], cam_xy_m, cam_vel_m_s)
        return out[0] if out else None

    def add_many(self, sightings: list[Sighting], cam_xy_m: np.ndarray, cam_vel_m_s: np.ndarray) -> list[ObstacleTrack | None]:
        """Fold in the sightings of one instant, each to a different track (best fits first)."""
        cam_xy_m = np.asarray(cam_xy_m, float)
        cam_vel_m_s = np.asarray(cam_vel_m_s, float)
        if sightings:
            now = max(s.t_s for s in sightings)
            self.tracks = [tr for tr in self.tracks if now - tr.last_seen_s <= self.config.forget_s]
        out: list[ObstacleTrack | None] = [None] * len(sightings)
        ok = [i for i, s in enumerate(sightings) if math.isfinite(s.bearing_rad) and math.isfinite(s.half_width_rad) and s.half_width_rad > 0]
        pairs = sorted((self._cost(tr, sightings[i], cam_xy_m, cam_vel_m_s), i, k) for i in ok for k, tr in enumerate(self.tracks))
        used_s, used_t = set(), set()
        for cost, i, k in pairs:
            if not math.isfinite(cost) or i in used_s or k in used_t:
                continue
            used_s.add(i)
            used_t.add(k)
            tr = self.tracks[k]
            tr.add(sightings[i], cam_xy_m, cam_vel_m_s, self.config, self.gain)
            self._note_gain(tr)
            out[i] = tr
        for i in ok:
            if i in used_s:
                continue
            s = sightings[i]
            L = s.looming_per_s if (s.valid and math.isfinite(s.looming_per_s)) else math.nan
            ub = np.array([math.cos(s.bearing_rad), math.sin(s.bearing_rad)])
            if math.isfinite(L) and float(cam_vel_m_s @ ub) < 0.05:
                continue  # a looming measured while hardly moving toward it says nothing of its range
            g = self.gain
            x = initial_state(s, cam_xy_m, cam_vel_m_s, self.config, g)
            tr = ObstacleTrack(self._next, x, s.t_s, L, s.t_s, gain=g)
            tr.obs.append(_Obs(float(s.t_s), float(s.bearing_rad), float(s.half_width_rad), L, cam_xy_m.copy(), cam_vel_m_s.copy()))
            tr.fit(self.config, g)
            self._next += 1
            self.tracks.append(tr)
            out[i] = tr
        return out
