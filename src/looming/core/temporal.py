"""The causal temporal filter of log range: relative measurements in, looming with its standard error and latency out.

A method measures log range ratios ``ell = ln(R_ref / R_now)`` between the
newest frame and one or more earlier reference frames (keyframes).  With
``y(t) = -ln R(t)`` (up to a constant) every such measurement is a
difference ``ell = y(t_now) - y(t_ref)``, and the looming is the slope,
``L = dy/dt = -(dR/dt)/R``, exactly (no small-step approximation).

:class:`LoomingFilter` is a Kalman filter on the state ``(y, L)`` whose
looming follows a random walk (an integrated random walk for ``y``: the
looming drifts by about ``process_noise * sqrt(T)`` over ``T`` seconds), with
*stochastic cloning* for the references: when a frame becomes a keyframe its
``y`` is appended to the state as a copy (a clone, fully correlated with the
current ``y``), and a later measurement against it is the linear observation
``y_now - y_clone``.  So

* a measurement over any baseline is used exactly, several baselines of one
  frame (against several keyframes) are fused with their correlations, and the
  renewal of a keyframe leaves no step in the estimate: a new keyframe is a
  copy of the filter's own estimate, not a new measurement;
* the estimate comes with its standard error (``sqrt`` of the filter's
  variance of ``L``), which is calibrated when ``process_noise`` and the
  measurements' sigmas are right;
* its latency is computed, not guessed: the filter is run, with the same
  gains, on a shadow input whose looming rises at 1/s per second; the shadow
  estimate's shortfall (in s) is how far behind a changing looming the
  estimate is, ``latency_s``;
* outliers are weighted down (Huber on the normalised innovation) and rejected
  beyond ``reject_sigma``.

The first frame of a run fixes ``y = 0`` exactly (only differences of ``y``
are observable); the looming's prior is ``N(0, initial_looming_std^2)``.  An
estimate is *supported* once the filter's standard error of ``L`` is below
``max_valid_std_per_s`` and at least ``min_measurements`` measurements are in:
before that a method should report no estimate rather than a number the data
do not yet hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .results import LoomingError
from .validate import check_ranges

__all__ = ["FilterConfig", "LoomingFilter", "filter_track"]


@dataclass(frozen=True)
class FilterConfig:
    """Settings of :class:`LoomingFilter`.

    Attributes
    ----------
    process_noise : float
        ``q`` in 1/s^1.5: the looming's random-walk rate (its variance grows by
        ``q^2 dt`` per interval).  Larger follows a changing looming sooner and
        is noisier; smaller is smoother and later.
    initial_looming_std : float
        Prior standard deviation of the looming at the start of a run (1/s).
    huber_sigma : float
        A measurement whose innovation is beyond this many of its predicted
        standard deviations counts less (Huber).
    reject_sigma : float
        ... and beyond this many it is not used.
    max_valid_std_per_s : float
        The estimate is supported once its standard error is below this (1/s).
    min_measurements : int
        ... and at least this many measurements went in since the start of the run.
    max_clones : int
        At most this many references are kept; adding one more drops the oldest.
    """

    process_noise: float = 0.15
    initial_looming_std: float = 1.0
    huber_sigma: float = 2.5
    reject_sigma: float = 8.0
    max_valid_std_per_s: float = 0.1
    min_measurements: int = 2
    max_clones: int = 4

    def __post_init__(self) -> None:
        check_ranges(self, {
            "process_noise": (0.0, 100.0), "initial_looming_std": (1e-6, 1e3), "huber_sigma": (0.1, 1e3),
            "reject_sigma": (0.1, 1e6), "max_valid_std_per_s": (0.0, 1e6), "min_measurements": (1, 1000), "max_clones": (1, 32),
        })
        if not self.reject_sigma >= self.huber_sigma:
            raise LoomingError(f"reject_sigma ({self.reject_sigma}) must be >= huber_sigma ({self.huber_sigma})")
        if not self.process_noise > 0:
            raise LoomingError(f"process_noise must be > 0, got {self.process_noise!r}")


class LoomingFilter:
    """Kalman filter of ``(y = -ln R, L)`` with cloned references (module docstring).

    Use: :meth:`start` at the first frame of a run, then per frame
    :meth:`predict` to its time, :meth:`measure` against any live reference,
    and :meth:`clone` when the frame becomes a keyframe.  :attr:`looming`,
    :attr:`std`, :attr:`latency_s` and :attr:`supported` describe the
    estimate at the last predicted time.
    """

    def __init__(self, config: FilterConfig | None = None) -> None:
        self.config = config if config is not None else FilterConfig()
        self.reset()

    def reset(self) -> None:
        """Forget everything (the next :meth:`start` begins a new run)."""
        self._x = np.zeros(0)
        self._P = np.zeros((0, 0))
        self._xr = np.zeros(0)  # the shadow (ramp) estimate, for the latency
        self._ids: list[int] = []  # clone id per state index >= 2
        self._clone_t: dict[int, float] = {}
        self._next_id = 0
        self._t0 = math.nan
        self._t = math.nan
        self.n_measurements = 0
        self.n_rejected = 0

    @property
    def started(self) -> bool:
        return self._x.size >= 2

    def start(self, t_s: float) -> int:
        """Begin a run at ``t_s`` (``y = 0`` exactly); returns the id of the first frame as a reference."""
        self.reset()
        s0 = self.config.initial_looming_std
        self._x = np.zeros(2)
        self._P = np.diag([0.0, s0 * s0])
        self._xr = np.zeros(2)
        self._t0 = self._t = float(t_s)
        return self.clone()

    def predict(self, t_s: float) -> None:
        """Advance the state to ``t_s`` (not before the last time)."""
        if not self.started:
            raise LoomingError("LoomingFilter.predict before start")
        dt = float(t_s) - self._t
        if dt < 0:
            raise LoomingError(f"LoomingFilter: time went back ({t_s!r} after {self._t!r})")
        if dt == 0:
            return
        q2 = self.config.process_noise ** 2
        x, P = self._x, self._P
        # F = [[1, dt], [0, 1]] on (y, L); clones unchanged
        x[0] += dt * x[1]
        self._xr[0] += dt * self._xr[1]
        P[0, :] += dt * P[1, :]
        P[:, 0] += dt * P[:, 1]
        P[0, 0] += q2 * dt ** 3 / 3.0
        P[0, 1] += q2 * dt ** 2 / 2.0
        P[1, 0] += q2 * dt ** 2 / 2.0
        P[1, 1] += q2 * dt
        self._t = float(t_s)

    def clone(self) -> int:
        """Make the current frame a reference: its ``y`` copied into the state; returns its id."""
        if not self.started:
            raise LoomingError("LoomingFilter.clone before start")
        if len(self._ids) >= self.config.max_clones:
            self.drop(self._ids[0])
        n = self._x.size
        x = np.append(self._x, self._x[0])
        P = np.zeros((n + 1, n + 1))
        P[:n, :n] = self._P
        P[n, :n] = self._P[0, :]
        P[:n, n] = self._P[:, 0]
        P[n, n] = self._P[0, 0]
        self._x, self._P = x, P
        self._xr = np.append(self._xr, self._xr[0])
        cid = self._next_id
        self._next_id += 1
        self._ids.append(cid)
        self._clone_t[cid] = self._t
        return cid

    def has(self, ref_id: int) -> bool:
        return ref_id in self._ids

    def drop(self, ref_id: int) -> None:
        """Forget a reference (no later measurement can use it)."""
        if ref_id not in self._ids:
            return
        i = 2 + self._ids.index(ref_id)
        keep = np.r_[0:i, i + 1 : self._x.size]
        self._x, self._xr = self._x[keep], self._xr[keep]
        self._P = self._P[np.ix_(keep, keep)]
        self._ids.remove(ref_id)
        self._clone_t.pop(ref_id, None)

    def measure(self, ref_id: int, ell: float, sigma: float) -> float:
        """Use ``ell = ln(R_ref / R_now) = y_now - y_ref`` with standard deviation ``sigma``.

        Returns the normalised innovation (NaN when the reference is unknown or
        the measurement not finite); a measurement beyond ``reject_sigma`` is
        not used (counted in :attr:`n_rejected`).
        """
        if ref_id not in self._ids or not (math.isfinite(ell) and math.isfinite(sigma) and sigma > 0):
            return math.nan
        cfg = self.config
        i = 2 + self._ids.index(ref_id)
        x, P = self._x, self._P
        nu = float(ell - (x[0] - x[i]))
        ph = P[:, 0] - P[:, i]  # P H^T
        hph = float(ph[0] - ph[i])
        r = sigma * sigma
        s = hph + r
        z = abs(nu) / math.sqrt(s)
        if z > cfg.reject_sigma:
            self.n_rejected += 1
            return z
        if z > cfg.huber_sigma:
            # Huber: weight huber / z, i.e. the measurement's variance inflated until its innovation sits at the threshold's weight
            r = s * z / cfg.huber_sigma - hph
            s = hph + r
        k = ph / s
        self._x = x + k * nu
        t0, tr = self._t0, self._clone_t[ref_id]
        zr = 0.5 * (self._t - t0) ** 2 - 0.5 * (tr - t0) ** 2  # the shadow ramp's exact difference
        self._xr = self._xr + k * (zr - (self._xr[0] - self._xr[i]))
        self._P = P - np.outer(k, ph)
        self._P = 0.5 * (self._P + self._P.T)
        self.n_measurements += 1
        return z

    @property
    def looming(self) -> float:
        return float(self._x[1]) if self.started else math.nan

    @property
    def std(self) -> float:
        return math.sqrt(max(float(self._P[1, 1]), 0.0)) if self.started else math.nan

    @property
    def latency_s(self) -> float:
        """How far behind a looming that rises at a constant rate the estimate is (s)."""
        if not self.started:
            return math.nan
        return float((self._t - self._t0) - self._xr[1])

    @property
    def supported(self) -> bool:
        return (self.started and self.n_measurements >= self.config.min_measurements
                and self.std <= self.config.max_valid_std_per_s)

    def predicted_log_range(self, ref_id: int, t_s: float) -> float:
        """``ln(R_ref / R(t_s))`` the filter predicts (NaN for an unknown reference)."""
        if ref_id not in self._ids:
            return math.nan
        i = 2 + self._ids.index(ref_id)
        return float(self._x[0] + (float(t_s) - self._t) * self._x[1] - self._x[i])


def filter_track(t_s: np.ndarray, log_range: np.ndarray, sigma: float, config: FilterConfig | None = None,
                 max_lag: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:class:`LoomingFilter` over a whole track: each frame measured against the last ``max_lag``
    frames with a finite ``log_range`` (``ln(R_0 / R_k)``, any offset), with ``sigma`` each.

    Returns ``(looming, std, latency)`` per frame, NaN where the estimate is not supported.
    """
    t = np.asarray(t_s, dtype=float).ravel()
    y = np.asarray(log_range, dtype=float).ravel()
    if t.shape != y.shape:
        raise LoomingError(f"t_s and log_range differ in length ({t.size} and {y.size})")
    cfg = config if config is not None else FilterConfig()
    if max_lag < 1:
        raise LoomingError(f"max_lag must be >= 1, got {max_lag!r}")
    f = LoomingFilter(FilterConfig(**{**cfg.__dict__, "max_clones": max(cfg.max_clones, max_lag)}))
    n = t.size
    L, sd, lat = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    refs: list[tuple[int, float]] = []  # (clone id, y)
    for k in range(n):
        if not (math.isfinite(t[k]) and math.isfinite(y[k])):
            continue
        if not f.started:
            refs = [(f.start(t[k]), y[k])]
            continue
        f.predict(t[k])
        for cid, yr in refs[-max_lag:]:
            f.measure(cid, y[k] - yr, sigma)
        if f.supported:
            L[k], sd[k], lat[k] = f.looming, f.std, f.latency_s
        refs.append((f.clone(), y[k]))
        refs = refs[-max_lag:]
    return L, sd, lat
