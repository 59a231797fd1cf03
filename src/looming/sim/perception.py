"""Perception of the closed loop: scan, detect by texture density, fixate, measure looming.

Section 5 of the paper: the camera scans the scene ahead; a small window
whose texture density exceeds a threshold marks an obstacle; the camera
fixates it briefly and measures its looming with eq. (13) (``theta ~ 0``).

* :func:`edge_column_profile`, :func:`textured_runs`, :func:`run_at` are pure
  image functions: the density of edges per image column in the band of the
  measuring window, and the textured column runs (obstacles) in it.
* :class:`MeasuredPerception` is the scanning head: it sees only the camera
  image (and its own head angle).  It tracks the fixated obstacle in the
  image (re-centring it each frame), feeds the frames to a
  :class:`looming.LoomingEstimator` and reports a :class:`Sighting`.
* :class:`OraclePerception` reports the true looming and bearing of every
  cylinder in the scanned sector (the upper bound); :class:`NoPerception`
  reports nothing.

A :class:`Sighting` gives the world bearing of the obstacle's centre line,
its looming and its angular half-width; nothing else (no range, no position).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..core.estimator import LoomingEstimator
from ..core.geometry import Camera
from ..core.image import to_gray_float
from ..core.methods import DEFAULT_METHOD, available_methods
from ..core.results import LoomingEstimate
from ..paper.density import sobel_magnitude
from .config import CameraConfig, HeadConfig, PerceptionConfig

__all__ = [
    "Sighting",
    "HeadState",
    "edge_column_profile",
    "textured_runs",
    "run_at",
    "default_method",
    "MeasuredPerception",
    "OraclePerception",
    "NoPerception",
    "true_sighting",
    "true_obstacle_sighting",
]


def default_method() -> str:
    """The default method (``"robust"``) when it is available, else the paper's."""
    return DEFAULT_METHOD if DEFAULT_METHOD in available_methods() else "paper"


@dataclass(frozen=True)
class Sighting:
    """One measurement of one obstacle.

    Attributes
    ----------
    t_s : float
        Time of the measurement (the last frame of the fixation).
    bearing_rad : float
        World bearing (from world ``x`` toward ``y``) of the obstacle's centre line.
    looming_per_s : float
        Looming of the fixated surface point, 1/s (NaN when not measured).
    half_width_rad : float
        Half the angle the obstacle subtends.
    valid : bool
        False when the looming could not be measured (``reason`` says why).
    """

    t_s: float
    bearing_rad: float
    looming_per_s: float
    half_width_rad: float
    valid: bool = True
    reason: str = ""
    frames: int = 1

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class HeadState:
    """What the head reports to the loop after a perception frame."""

    pan_rad: float
    mode: str  # "scan" | "fixate"
    window_xy: tuple[float, float]
    edge_fraction: float
    looming_per_s: float = math.nan


def edge_column_profile(gray: np.ndarray, row_center: float, band_px: int, edge_threshold: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-column statistics of the horizontal band of ``band_px`` rows centred on ``row_center``.

    Edges are pixels whose Sobel magnitude exceeds ``edge_threshold`` (the
    paper's thresholded Sobel image).  Returns, per column, the fraction of
    edge pixels (the texture density along the column), whether it holds any
    edge, and its brightness: the 90th percentile (the light ground of a paint,
    black discs on white or a photo printed on the light half of the scale)."""
    h = gray.shape[0]
    r0 = max(0, int(round(row_center - band_px / 2.0)))
    r1 = min(h, r0 + band_px)
    lo = max(0, r0 - 1)
    band = gray[lo : min(h, r1 + 1)]
    edges = (sobel_magnitude(band) > edge_threshold)[r0 - lo : r0 - lo + (r1 - r0)]
    return edges.mean(axis=0), edges.any(axis=0), np.percentile(gray[r0:r1], 90.0, axis=0)


def textured_runs(has_edge: np.ndarray, brightness: np.ndarray, min_brightness: float = 0.66, reach_px: int = 10) -> list[tuple[int, int]]:
    """Obstacles in the band: runs ``[x0, x1)`` of columns that are bright (the white
    paint, not the grey background) and within ``reach_px`` of a column holding an
    edge (the black texels).  A nearer cylinder in front of a farther one is
    split from it by its own darker, grazing-lit silhouette."""
    k = 2 * int(reach_px) + 1
    near_edge = np.convolve(np.asarray(has_edge, dtype=float), np.ones(k), mode="same") > 0.5
    on = near_edge & (np.asarray(brightness) >= min_brightness)
    runs: list[tuple[int, int]] = []
    x, n = 0, on.size
    while x < n:
        if on[x]:
            x0 = x
            while x < n and on[x]:
                x += 1
            runs.append((x0, x))
        else:
            x += 1
    return runs


def run_at(runs: list[tuple[int, int]], x: float, tolerance_px: float) -> tuple[int, int] | None:
    """The run that holds column ``x``, else the nearest within ``tolerance_px``, else None."""
    best, best_d = None, math.inf
    for r in runs:
        d = 0.0 if r[0] <= x < r[1] else min(abs(x - r[0]), abs(x - (r[1] - 1)))
        if d < best_d:
            best, best_d = r, d
    return best if best_d <= tolerance_px else None


class _Scanner:
    """The triangle-wave pan scan shared by the perception modes: it sweeps
    ``center_rad +- scan_amplitude_rad`` (``center_rad``, relative to the body, is
    where the vehicle is about to go; the loop sets it)."""

    def __init__(self, head: HeadConfig) -> None:
        self.head = head
        self.pan_rad = 0.0
        self.direction = 1.0
        self.center_rad = 0.0

    def advance(self, dt_s: float) -> float:
        a = self.head.scan_amplitude_rad
        self.pan_rad += self.direction * self.head.scan_rate_rad_s * dt_s
        lo, hi = self.center_rad - a, self.center_rad + a
        if self.pan_rad > hi:
            self.pan_rad, self.direction = max(lo, 2 * hi - self.pan_rad), -1.0
        elif self.pan_rad < lo:
            self.pan_rad, self.direction = min(hi, 2 * lo - self.pan_rad), 1.0
        return self.pan_rad


class MeasuredPerception:
    """The scanning, fixating head that sees only the camera image.

    Call :meth:`frame` with each rendered image; it returns the head angle to
    hold until the next frame and, at the end of a fixation, a
    :class:`Sighting`.
    """

    def __init__(self, camera: CameraConfig, head: HeadConfig, config: PerceptionConfig) -> None:
        self.camera_cfg, self.head, self.config = camera, head, config
        self.camera = Camera(camera.width_px, camera.height_px, camera.focal_px)
        self.method = config.method or default_method()
        options = dict(config.method_options)
        if self.method == "robust" and not options:
            # a 48 px window: wavelengths up to a quarter of it (the default tenth is below 5 px); a fixation
            # is 6 frames long, so an estimate from its second frame on (a standard error below 0.1/s) and
            # one keyframe: with the defaults (three keyframes, no estimate until the error is below
            # max(0.03/s, half the looming)) the paper's static cylinders read 97 of 100 episodes, 100 with these
            options = {"max_wavelength_frac": 0.25, "max_valid_std_per_s": 0.1, "max_valid_rel_std": 0.0, "max_keyframes": 1}
        self.estimator = LoomingEstimator(self.camera, config.window_px, self.method, **options)
        self.reset()

    def reset(self) -> None:
        self.scanner = _Scanner(self.head)
        self.mode = "scan"
        self._recent: list[tuple[float, float, float]] = []  # (t_s, bearing_rad, half_width_rad) of past fixations
        self.fix_frames = 0
        self.fix_x = self.camera.cx
        self.loomings: list[float] = []
        self.log_scale: list[tuple[float, float]] = []
        self.widths: list[float] = []
        self.reasons: list[str] = []
        self.n_fixations = 0
        self.n_method_failures = 0
        self.last = HeadState(0.0, "scan", (self.camera.cx, self.camera.cy), 0.0)
        self._t_prev = 0.0
        self._request: float | None = None
        self._requested = False
        self._request_blocked_until = -math.inf
        self.n_refixations = 0

    @property
    def pan_rad(self) -> float:
        return self.scanner.pan_rad

    def request(self, bearing_rad: float, t_s: float) -> None:
        """Ask the head to look at world bearing ``bearing_rad`` (a threat to follow): honoured
        at the next scanning frame by a saccade, unless a request failed in the last half second."""
        if t_s >= self._request_blocked_until and self.mode == "scan" and not self._requested:
            self._request = float(bearing_rad)

    def _bearing(self, yaw_rad: float, pan_rad: float, x_px: float) -> float:
        # image x to the right is a bearing to the right (negative about world z)
        return yaw_rad + pan_rad - math.atan((x_px - self.camera.cx) / self.camera.focal_px)

    def frame(self, rgb: np.ndarray, t_s: float, yaw_rad: float, dt_s: float) -> tuple[float, Sighting | None]:
        """Process the image taken at ``t_s`` with the vehicle at heading ``yaw_rad``;
        return the pan angle for the next ``dt_s`` and a sighting when a fixation ends."""
        cfg = self.config
        cam = self.camera
        gray = to_gray_float(rgb)
        prof, has_edge, bright = edge_column_profile(gray, cam.cy, cfg.window_px, cfg.edge_threshold)
        runs = textured_runs(has_edge, bright, cfg.paint_min_brightness)
        half = cfg.window_px // 2
        c0 = int(round(cam.cx))
        center_frac = float(prof[c0 - half : c0 + half].mean())
        sighting: Sighting | None = None
        if self.mode == "scan" and self._request is not None:
            # a saccade to a threat the controller wants to see again
            lim = self.head.scan_amplitude_rad + 0.5
            pan = float(np.clip(math.remainder(self._request - yaw_rad, 2 * math.pi), -lim, lim))
            self._request, self._requested = None, True
            self._request_blocked_until = t_s + 2.0 * self.config.revisit_s / 3.0  # leave time to scan between requests
            self.scanner.pan_rad = pan
            self.last = HeadState(pan, "scan", (cam.cx, cam.cy), center_frac)
            return pan, None
        if self.mode == "scan":
            requested, self._requested = self._requested, False
            if requested:  # after a requested saccade: the run nearest the centre, inhibition lifted
                run = run_at(runs, cam.cx, 0.25 * cfg.window_px)
                if run is None or run[1] - run[0] < 0.5 * cfg.min_width_px:
                    self._request_blocked_until = t_s + 0.5
                    run = None
                else:
                    self.n_refixations += 1
            else:
                run = run_at(runs, cam.cx, 0.0) if center_frac > cfg.detect_edge_fraction else None
            if run is not None and (requested or (run[1] - run[0] >= cfg.min_width_px and not self._inhibited(t_s, yaw_rad, run))):
                self.mode = "fixate"
                self.fix_frames = 0
                self.fix_x = 0.5 * (run[0] + run[1] - 1)
                self.loomings, self.widths, self.reasons, self.log_scale = [], [], [], []
                self.estimator.reset()
                self.n_fixations += 1
            else:
                pan = self.scanner.advance(dt_s)
                self.last = HeadState(pan, "scan", (cam.cx, cam.cy), center_frac)
                return pan, None
        # fixate: track the obstacle's textured run, measure, re-centre the head
        run = run_at(runs, self.fix_x, 0.25 * cfg.window_px)
        if run is None:
            sighting = self._end(t_s, yaw_rad, "lost the obstacle while fixating")
            pan = self.scanner.advance(dt_s)
            self.last = HeadState(pan, "scan", (cam.cx, cam.cy), center_frac)
            return pan, sighting
        x_t = 0.5 * (run[0] + run[1] - 1)
        width = float(run[1] - run[0])
        self.fix_frames += 1
        self.widths.append(width)
        bearing = self._bearing(yaw_rad, self.scanner.pan_rad, x_t)
        # the window may overhang the obstacle by a tenth of its side on each side
        # (the robust method's Hann weighting makes the overhang count little)
        slack = 0.1 * cfg.window_px
        fully_inside = run[0] <= x_t - half + slack and x_t + half - slack <= run[1] and half <= x_t <= cam.width - half - 1
        # measure only once the saccade has centred the obstacle: the first frame of a
        # fixation usually sees the obstacle's side, a different patch from the next ones
        centred = abs(x_t - cam.cx) <= 0.25 * cfg.window_px
        if not centred and self.fix_frames == 1:
            self.fix_frames = 0
        L = math.nan
        if fully_inside and not centred:
            self.estimator.reset()
            self.log_scale = []
        elif fully_inside:
            t_est = t_s
            try:
                e = self.estimator.update(rgb, t_est, fixation_xy=(x_t, cam.cy))
            except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                # a method that fails on one frame must not stop the vehicle; the frame counts as unmeasured
                self.estimator.reset()
                e = LoomingEstimate.invalid(t_est, f"{self.method} failed: {type(exc).__name__}: {exc}", self.method)
                self.n_method_failures += 1
            if e.valid and math.isfinite(e.looming_per_s):
                L = float(e.looming_per_s)
                self.loomings.append(L)
                if not self.log_scale:  # the chain starts at the previous (reference) frame
                    self.log_scale = [(self._t_prev, 0.0)]
                step = e.log_scale_step if math.isfinite(e.log_scale_step) else L * (t_est - self._t_prev)
                self.log_scale.append((t_est, self.log_scale[-1][1] + float(step)))
            else:
                self.reasons.append(e.reason)
                self.log_scale = []
            self._t_prev = t_est
        else:
            self.estimator.reset()
            self.log_scale = []
            self.reasons.append("the obstacle is narrower than the window")
        # re-centre: turn the head by the obstacle's angle off the optical axis
        new_pan = self.scanner.pan_rad - math.atan((x_t - cam.cx) / cam.focal_px)
        new_pan = float(np.clip(new_pan, -self.head.scan_amplitude_rad - 0.5, self.head.scan_amplitude_rad + 0.5))
        self.fix_x = cam.cx  # where it will be after re-centring (the vehicle moves little in a frame)
        self.last = HeadState(new_pan, "fixate", (x_t, cam.cy), center_frac, L)
        self._last_bearing = bearing
        if self.fix_frames >= self.head.fixation_frames:
            sighting = self._end(t_s, yaw_rad, "")
        self.scanner.pan_rad = new_pan
        return new_pan, sighting

    def stabilise(self, dyaw_rad: float) -> float:
        """Counter-rotate the head by the vehicle's yaw change ``dyaw_rad``; returns the new pan."""
        self.scanner.pan_rad -= dyaw_rad
        return self.scanner.pan_rad

    def _inhibited(self, t_s: float, yaw_rad: float, run: tuple[int, int]) -> bool:
        """Inhibition of return: the obstacle under the window was fixated in the
        last ``revisit_s`` seconds (same world bearing, within its half-width)."""
        b = self._bearing(yaw_rad, self.scanner.pan_rad, 0.5 * (run[0] + run[1] - 1))
        self._recent = [r for r in self._recent if t_s - r[0] < self.config.revisit_s]
        return any(abs(math.remainder(b - rb, 2 * math.pi)) <= rw + math.radians(2.0) for _, rb, rw in self._recent)

    def _end(self, t_s: float, yaw_rad: float, reason: str) -> Sighting | None:
        self.mode = "scan"
        if not self.widths:
            return None
        bearing = getattr(self, "_last_bearing", yaw_rad + self.scanner.pan_rad)
        half_w = math.atan(0.5 * float(np.median(self.widths)) / self.camera.focal_px)
        self._recent.append((t_s, bearing, half_w))
        if len(self.log_scale) >= 3:
            # least-squares slope of the accumulated log magnification over the fixation
            # (L = d ln(R0/R)/dt, eq. 1): uses every frame, not only the two ends
            ts, ls = np.array(self.log_scale).T
            slope = float(np.polyfit(ts - ts[0], ls, 1)[0])
            return Sighting(t_s, bearing, slope, half_w, True, "", len(self.widths))
        if self.loomings:
            return Sighting(t_s, bearing, float(np.mean(self.loomings)), half_w, True, "", len(self.widths))
        why = reason or (self.reasons[-1] if self.reasons else "no looming measured")
        return Sighting(t_s, bearing, math.nan, half_w, False, why, len(self.widths))


def true_sighting(
    t_s: float, cam_xy_m: np.ndarray, cam_vel_m_s: np.ndarray, center_xy_m: np.ndarray, center_vel_m_s: np.ndarray, radius_m: float
) -> Sighting:
    """The exact sighting of a cylinder: bearing of its axis, looming of the surface
    point nearest the camera, eq. (1): ``L = -(dR/dt)/R`` with ``R = |c - p| - r``."""
    rel = np.asarray(center_xy_m, float) - np.asarray(cam_xy_m, float)
    dist = float(np.linalg.norm(rel))
    R = max(dist - radius_m, 1e-6)
    rel_vel = np.asarray(center_vel_m_s, float) - np.asarray(cam_vel_m_s, float)
    dR = float(rel @ rel_vel) / max(dist, 1e-9)
    half = math.asin(min(1.0, radius_m / max(dist, 1e-9)))
    return Sighting(t_s, math.atan2(rel[1], rel[0]), -dR / R, half, True, "", 1)


def true_obstacle_sighting(t_s: float, cam_xy_m: np.ndarray, cam_vel_m_s: np.ndarray, obstacle: Any, center_xy_m: np.ndarray) -> Sighting:
    """:func:`true_sighting` of any obstacle of :mod:`looming.sim.world`: for a box, the
    bearing of the middle of its angular extent, half that extent, and the looming
    ``-(dR/dt)/R`` of its nearest surface point (``R`` the distance to the turned square)."""
    vel = np.asarray(obstacle.velocity_m_s, float)
    if getattr(obstacle, "shape", "cylinder") != "box":
        return true_sighting(t_s, cam_xy_m, cam_vel_m_s, center_xy_m, vel, obstacle.radius_m)
    p = np.asarray(cam_xy_m, float)
    c = np.asarray(center_xy_m, float)
    h, ca, sa = obstacle.radius_m, math.cos(obstacle.yaw_rad), math.sin(obstacle.yaw_rad)

    def dist(pp: np.ndarray, cc: np.ndarray) -> float:
        rel = pp - cc
        q = np.abs(np.array([ca * rel[0] + sa * rel[1], -sa * rel[0] + ca * rel[1]])) - h
        return float(np.linalg.norm(np.maximum(q, 0.0)) + min(max(q[0], q[1]), 0.0))

    b0 = math.atan2(c[1] - p[1], c[0] - p[0])
    corners = [c + np.array([ca * x - sa * y, sa * x + ca * y]) for x, y in ((h, h), (h, -h), (-h, h), (-h, -h))]
    angs = [math.remainder(math.atan2(k[1] - p[1], k[0] - p[0]) - b0, 2 * math.pi) for k in corners]
    lo, hi = min(angs), max(angs)
    R = max(dist(p, c), 1e-6)
    eps = 1e-3
    dR = (dist(p + eps * np.asarray(cam_vel_m_s, float), c + eps * vel) - dist(p - eps * np.asarray(cam_vel_m_s, float), c - eps * vel)) / (2 * eps)
    return Sighting(t_s, b0 + 0.5 * (lo + hi), -dR / R, 0.5 * (hi - lo), True, "", 1)


class NoPerception:
    """Sees nothing (the ``none`` comparison mode); the head still scans."""

    def __init__(self, head: HeadConfig) -> None:
        self.head = head
        self.reset()

    def reset(self) -> None:
        self.scanner = _Scanner(self.head)
        self.n_fixations = 0
        self.last = HeadState(0.0, "scan", (math.nan, math.nan), 0.0)

    @property
    def pan_rad(self) -> float:
        return self.scanner.pan_rad


class OraclePerception(NoPerception):
    """True looming and bearing of every cylinder in the scanned sector within
    ``sense_range_m``, at every perception frame (the head still scans, for the video)."""

    def __init__(self, head: HeadConfig, config: PerceptionConfig) -> None:
        self.config = config
        super().__init__(head)

    def observe(
        self, t_s: float, yaw_rad: float, cam_xy_m: np.ndarray, cam_vel_m_s: np.ndarray, centers_xy_m: np.ndarray, obstacles: Any, dt_s: float, min_top_m: float = 0.0
    ) -> tuple[float, list[Sighting]]:
        """Sightings of the obstacles (of :mod:`looming.sim.world`, at ``centers_xy_m``) taller
        than ``min_top_m`` (lower ones are flown over) in the scanned sector."""
        out = []
        sector = self.head.scan_amplitude_rad
        for c, ob in zip(centers_xy_m, obstacles):
            if ob.height_m <= min_top_m:
                continue
            s = true_obstacle_sighting(t_s, cam_xy_m, cam_vel_m_s, ob, c)
            dist = float(np.linalg.norm(np.asarray(c) - cam_xy_m))
            off = math.remainder(s.bearing_rad - yaw_rad - self.scanner.center_rad, 2 * math.pi)
            if dist - ob.bounding_radius_m <= self.config.sense_range_m and abs(off) <= sector + s.half_width_rad:
                out.append(s)
        self.n_fixations += len(out)
        pan = self.scanner.advance(dt_s)
        self.last = HeadState(pan, "scan", (math.nan, math.nan), 0.0)
        return pan, out
