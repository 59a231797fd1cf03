"""The causal temporal filter of log range: relative measurements in, looming with its standard error and latency out.

A method measures log range ratios ``ell = ln(R_ref / R_now)`` between the
newest frame and one or more earlier reference frames (keyframes).  With
``y(t) = -ln R(t)`` (up to a constant) every such measurement is a
difference ``ell = y(t_now) - y(t_ref)``, and the looming is the slope,
``L = dy/dt = -(dR/dt)/R``, exactly (no small-step approximation).

:class:`LoomingFilter` is an extended Kalman filter on the state ``(y, L)``
whose mean moves at a constant closing speed (``R(t + dt) = R(t) - v dt``:
``y' = y - ln(1 - L dt)`` and ``L' = L / (1 - L dt)``, so that a constant
closing speed, whose looming rises as the range falls, is followed without
lag) and whose looming also takes a random walk beyond it (a change of
speed: it drifts by about ``q sqrt(T)`` over ``T`` seconds), with
*stochastic cloning* for the references: when a frame becomes a keyframe its
``y`` is appended to the state as a copy (a clone, fully correlated with the
current ``y``), and a later measurement against it is the linear observation
``y_now - y_clone``.  So

* a measurement over any baseline is used exactly, several baselines of one
  frame (against several keyframes) are fused with their correlations, and the
  renewal of a keyframe leaves no step in the estimate: a new keyframe is a
  copy of the filter's own estimate, not a new measurement;
* two models run side by side (an interacting multiple model filter, Blom and
  Bar-Shalom 1988): a *steady* one whose speed hardly changes
  (``steady_process_noise``) and a *manoeuvring* one (``process_noise``), each
  weighted by how well it predicted the measurements, switching at
  ``switch_rate_per_s``: smooth where the speed is steady (a vehicle cruising,
  the paper's approach), quick where it is not (a hand-held camera);
* the estimate comes with its standard error (the mixture's variance of
  ``L``), calibrated when the models and the measurements' sigmas are right;
* its latency is computed, not guessed: each model's linearised error
  dynamics are run, with the same gains, on a shadow input whose looming
  rises (beyond the constant-speed model) at 1/s per second; the shadow
  estimate's shortfall (in s) is how far behind a change of speed the
  estimate is, ``latency_s`` (the models' weighted mean);
* outliers are weighted down (Huber on the normalised innovation) and rejected
  beyond ``reject_sigma``.

The first frame of a run fixes ``y = 0`` exactly (only differences of ``y``
are observable); the looming's prior is ``N(0, initial_looming_std^2)``.  An
estimate is *supported* once the filter's standard error of ``L`` is below
``max_valid_std_per_s`` and at least ``min_measurements`` measurements are in:
before that a method should report no estimate rather than a number the data
do not yet hold.

References
----------
H. A. P. Blom and Y. Bar-Shalom, "The interacting multiple model algorithm
for systems with Markovian switching coefficients", IEEE Trans. Automatic
Control 33(8), 1988.  S. I. Roumeliotis and J. W. Burdick, "Stochastic
cloning: a generalized framework for processing relative state
measurements", ICRA 2002.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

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
        ``q`` of the manoeuvring model, in 1/s^1.5: the looming's random-walk
        rate beyond constant closing speed (its variance grows by ``q^2 dt``).
    steady_process_noise : float
        ``q`` of the steady model (a speed that hardly changes); 0 runs the
        manoeuvring model alone.
    switch_rate_per_s : float
        How often the motion switches between steady and manoeuvring (per s).
    initial_looming_std : float
        Prior standard deviation of the looming at the start of a run (1/s).
    huber_sigma : float
        A measurement whose innovation is beyond this many of its predicted
        standard deviations counts less (Huber).
    reject_sigma : float
        ... and beyond this many it is not used.
    max_valid_std_per_s, max_valid_rel_std : float
        The estimate is supported once its standard error is below the larger of
        ``max_valid_std_per_s`` (1/s) and ``max_valid_rel_std`` times the looming
        itself: the looming known to a fraction of itself, or to within a
        hundredth per second of zero.
    min_measurements : int
        ... and at least this many measurements went in since the start of the run.
    max_clones : int
        At most this many references are kept; adding one more drops the oldest.
    """

    process_noise: float = 0.05
    steady_process_noise: float = 0.001
    switch_rate_per_s: float = 0.2
    initial_looming_std: float = 1.0
    huber_sigma: float = 2.5
    reject_sigma: float = 8.0
    max_valid_std_per_s: float = 0.1
    max_valid_rel_std: float = 0.0
    min_measurements: int = 1
    max_clones: int = 4

    def __post_init__(self) -> None:
        check_ranges(self, {
            "process_noise": (0.0, 100.0), "steady_process_noise": (0.0, 100.0), "switch_rate_per_s": (0.0, 1e3),
            "initial_looming_std": (1e-6, 1e3), "huber_sigma": (0.1, 1e3),
            "reject_sigma": (0.1, 1e6), "max_valid_std_per_s": (0.0, 1e6), "max_valid_rel_std": (0.0, 1e3), "min_measurements": (1, 1000), "max_clones": (1, 32),
        })
        if not self.reject_sigma >= self.huber_sigma:
            raise LoomingError(f"reject_sigma ({self.reject_sigma}) must be >= huber_sigma ({self.huber_sigma})")
        if not self.process_noise > 0:
            raise LoomingError(f"process_noise must be > 0, got {self.process_noise!r}")


class _Model:
    """One extended Kalman filter of ``(y, L, clones...)`` with its own process noise, and its shadow."""

    def __init__(self, q: float, s0: float) -> None:
        self.q = q
        self.x = np.zeros(2)
        self.P = np.diag([0.0, s0 * s0])
        self.xr = np.zeros(2)  # the shadow (ramp) estimate, for the latency
        self.loglik = 0.0  # of this frame's measurements

    def predict(self, dt: float) -> tuple[float, float]:
        """Advance by ``dt``; returns the linearised ``(F_yL, F_LL)`` it used."""
        x, P = self.x, self.P
        # constant closing speed: y' = y - ln(1 - L dt), L' = L / (1 - L dt) (a time to contact below
        # 1.1 frames is held there: beyond it the model has no meaning)
        g = 1.0 - min(float(x[1]) * dt, 0.9)
        fyl, fll = dt / g, 1.0 / (g * g)
        x[0] -= math.log(g)
        x[1] /= g
        # the linearised dynamics F = [[1, fyl], [0, fll]] on (y, L); clones unchanged
        xr = self.xr
        xr[0] += fyl * xr[1]
        xr[1] *= fll
        P[0, :] += fyl * P[1, :]
        P[1, :] *= fll
        P[:, 0] += fyl * P[:, 1]
        P[:, 1] *= fll
        q2 = self.q * self.q
        P[0, 0] += q2 * dt ** 3 / 3.0
        P[0, 1] += q2 * dt ** 2 / 2.0
        P[1, 0] += q2 * dt ** 2 / 2.0
        P[1, 1] += q2 * dt
        self.loglik = 0.0
        return fyl, fll

    def clone(self) -> None:
        n = self.x.size
        P = np.zeros((n + 1, n + 1))
        P[:n, :n] = self.P
        P[n, :n] = self.P[0, :]
        P[:n, n] = self.P[:, 0]
        P[n, n] = self.P[0, 0]
        self.x, self.P = np.append(self.x, self.x[0]), P
        self.xr = np.append(self.xr, self.xr[0])

    def drop(self, j: int) -> None:
        i = 2 + j
        keep = np.r_[0:i, i + 1 : self.x.size]
        self.x, self.xr = self.x[keep], self.xr[keep]
        self.P = self.P[np.ix_(keep, keep)]

    def measure(self, j: int, ell: float, r: float, huber: float, reject: float, zr: float) -> tuple[float, bool]:
        """Update with ``ell = y - y_clone_j`` of variance ``r`` (and the shadow with its true
        difference ``zr``): (normalised innovation, used)."""
        i = 2 + j
        x, P = self.x, self.P
        nu = float(ell - (x[0] - x[i]))
        ph = P[:, 0] - P[:, i]  # P H^T
        hph = float(ph[0] - ph[i])
        s = hph + r
        z = abs(nu) / math.sqrt(s)
        if z > reject:
            return z, False
        if z > huber:
            # Huber: weight huber / z, i.e. the measurement's variance inflated until its innovation sits at the threshold's weight
            r = s * z / huber - hph
            s = hph + r
        self.loglik += -0.5 * (nu * nu / s + math.log(2.0 * math.pi * s))
        k = ph / s
        self.x = x + k * nu
        self.xr = self.xr + k * (zr - (self.xr[0] - self.xr[i]))
        P = P - np.outer(k, ph)
        self.P = 0.5 * (P + P.T)
        return z, True


class LoomingFilter:
    """Interacting multiple model Kalman filter of ``(y = -ln R, L)`` with cloned references (module docstring).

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
        self._models: list[_Model] = []
        self._mu = np.zeros(0)  # model probabilities
        self._ids: list[int] = []  # clone id per clone slot
        self._next_id = 0
        self._t = math.nan
        self._pending = False  # measurements since the last model-probability update
        self._xt = np.zeros(2)  # the shadow's true (y, L): its looming rises at 1/s per second beyond the model
        self._clone_yt: list[float] = []  # the shadow's true y at each clone
        self.n_measurements = 0
        self.n_rejected = 0

    @property
    def started(self) -> bool:
        return bool(self._models)

    @property
    def model_probabilities(self) -> tuple[float, ...]:
        """The weight of each model (steady first, when there are two)."""
        self._settle()
        return tuple(float(v) for v in self._mu)

    def start(self, t_s: float) -> int:
        """Begin a run at ``t_s`` (``y = 0`` exactly); returns the id of the first frame as a reference."""
        self.reset()
        cfg = self.config
        qs = [cfg.steady_process_noise, cfg.process_noise] if cfg.steady_process_noise > 0 else [cfg.process_noise]
        self._models = [_Model(q, cfg.initial_looming_std) for q in qs]
        self._mu = np.full(len(qs), 1.0 / len(qs))
        self._t = float(t_s)
        return self.clone()

    def _settle(self) -> None:
        """Fold the measurements' likelihoods into the model probabilities."""
        if not self._pending or len(self._models) < 2:
            self._pending = False
            return
        ll = np.array([m.loglik for m in self._models])
        w = self._mu * np.exp(ll - ll.max())
        s = float(w.sum())
        if s > 0 and np.all(np.isfinite(w)):
            self._mu = np.maximum(w / s, 1e-6)
            self._mu /= self._mu.sum()
        self._pending = False

    def predict(self, t_s: float) -> None:
        """Advance the state to ``t_s`` (not before the last time)."""
        if not self.started:
            raise LoomingError("LoomingFilter.predict before start")
        dt = float(t_s) - self._t
        if dt < 0:
            raise LoomingError(f"LoomingFilter: time went back ({t_s!r} after {self._t!r})")
        if dt == 0:
            return
        self._settle()
        if len(self._models) == 2:
            # the IMM's mixing: each model starts from the others' estimates, weighted by the chance of a switch
            p = 1.0 - math.exp(-self.config.switch_rate_per_s * dt)
            T = np.array([[1.0 - p, p], [p, 1.0 - p]])
            c = self._mu @ T  # predicted model probabilities
            mix = (self._mu[:, None] * T) / np.maximum(c[None, :], 1e-300)  # mix[i, j] = P(i before | j now)
            xs = [m.x.copy() for m in self._models]
            Ps = [m.P.copy() for m in self._models]
            xrs = [m.xr.copy() for m in self._models]
            for j, m in enumerate(self._models):
                x0 = mix[0, j] * xs[0] + mix[1, j] * xs[1]
                P0 = sum(mix[i, j] * (Ps[i] + np.outer(xs[i] - x0, xs[i] - x0)) for i in range(2))
                m.x, m.P = x0, P0
                m.xr = mix[0, j] * xrs[0] + mix[1, j] * xrs[1]
            self._mu = c
        lin = [m.predict(dt) for m in self._models]
        fyl, fll = (float(self._mu @ np.array([v[i] for v in lin])) for i in (0, 1))
        xt = self._xt
        xt[0] += fyl * xt[1] + 0.5 * dt * dt
        xt[1] = fll * xt[1] + dt
        self._t = float(t_s)

    def clone(self) -> int:
        """Make the current frame a reference: its ``y`` copied into the state; returns its id."""
        if not self.started:
            raise LoomingError("LoomingFilter.clone before start")
        if len(self._ids) >= self.config.max_clones:
            self.drop(self._ids[0])
        for m in self._models:
            m.clone()
        self._clone_yt.append(float(self._xt[0]))
        cid = self._next_id
        self._next_id += 1
        self._ids.append(cid)
        return cid

    def has(self, ref_id: int) -> bool:
        return ref_id in self._ids

    def drop(self, ref_id: int) -> None:
        """Forget a reference (no later measurement can use it)."""
        if ref_id not in self._ids:
            return
        j = self._ids.index(ref_id)
        for m in self._models:
            m.drop(j)
        del self._clone_yt[j]
        self._ids.remove(ref_id)

    def measure(self, ref_id: int, ell: float, sigma: float) -> float:
        """Use ``ell = ln(R_ref / R_now) = y_now - y_ref`` with standard deviation ``sigma``.

        Returns the normalised innovation of the more probable model (NaN when the
        reference is unknown or the measurement not finite); a measurement beyond
        ``reject_sigma`` in every model is not used (counted in :attr:`n_rejected`).
        """
        if ref_id not in self._ids or not (math.isfinite(ell) and math.isfinite(sigma) and sigma > 0):
            return math.nan
        cfg = self.config
        j = self._ids.index(ref_id)
        zr = float(self._xt[0]) - self._clone_yt[j]  # the shadow's true difference
        out = [m.measure(j, ell, sigma * sigma, cfg.huber_sigma, cfg.reject_sigma, zr) for m in self._models]
        if any(used for _, used in out):
            self.n_measurements += 1
            self._pending = True
        else:
            self.n_rejected += 1
        return out[int(np.argmax(self._mu))][0]

    def _combined(self) -> tuple[float, float, float, float]:
        """(y, L, var L, latency) of the mixture."""
        self._settle()
        mu = self._mu
        ys = np.array([m.x[0] for m in self._models])
        Ls = np.array([m.x[1] for m in self._models])
        L = float(mu @ Ls)
        var = float(mu @ (np.array([m.P[1, 1] for m in self._models]) + (Ls - L) ** 2))
        lat = float(self._xt[1] - mu @ np.array([m.xr[1] for m in self._models]))
        return float(mu @ ys), L, var, lat

    @property
    def looming(self) -> float:
        return self._combined()[1] if self.started else math.nan

    @property
    def std(self) -> float:
        return math.sqrt(max(self._combined()[2], 0.0)) if self.started else math.nan

    @property
    def latency_s(self) -> float:
        """How far behind a looming that rises at a constant rate (beyond constant speed) the estimate is (s)."""
        return self._combined()[3] if self.started else math.nan

    @property
    def log_range(self) -> float:
        """``y = ln(R_first / R)`` at the last predicted time (NaN before the start)."""
        return self._combined()[0] if self.started else math.nan

    @property
    def supported(self) -> bool:
        if not (self.started and self.n_measurements >= self.config.min_measurements):
            return False
        _, L, var, _ = self._combined()
        cfg = self.config
        return math.sqrt(max(var, 0.0)) <= max(cfg.max_valid_std_per_s, cfg.max_valid_rel_std * abs(L))

    def predicted_log_range(self, ref_id: int, t_s: float) -> float:
        """``ln(R_ref / R(t_s))`` the filter predicts at constant closing speed (NaN for an unknown reference)."""
        if ref_id not in self._ids:
            return math.nan
        self._settle()
        j = 2 + self._ids.index(ref_id)
        out = 0.0
        for w, m in zip(self._mu, self._models):
            g = 1.0 - min(float(m.x[1]) * (float(t_s) - self._t), 0.9)
            out += float(w) * float(m.x[0] - math.log(g) - m.x[j])
        return out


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
    f = LoomingFilter(replace(cfg, max_clones=max(cfg.max_clones, max_lag)))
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
