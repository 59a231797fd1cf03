"""Hostile calls of every public entry point, and how each one ended (shared by tests/test_fuzz.py and benchmarks/fuzz.py).

Each case is drawn from a NumPy generator and run by :func:`run_case`, which
returns one outcome:

``ok``            a result came back (valid and finite, or invalid with a reason)
``looming_error`` a :class:`looming.LoomingError` with a one-line message
``other_error``   any other exception: a defect
``non_finite``    a *valid* estimate that is not finite: a defect
``mutated``       an input array changed by the call: a defect
``aliased``       the estimator kept a reference to a caller's array: a defect
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import fields, is_dataclass
from typing import Any, Callable

import numpy as np

import looming
from looming import Camera, LoomingError, LoomingEstimator, plane_from_slant_tilt, relative_scale

RAISE = False  # re-raise other errors (to see them)
OUTCOMES = ("ok", "looming_error", "other_error", "non_finite", "mutated", "aliased")
METHODS = ("paper", "robust", "horn", "flow_divergence", "keypoint_scale", "ecc_affine")

_BAD_SCALARS: list[Any] = [None, "800", "abc", float("nan"), float("inf"), -float("inf"), -1, 0, 1e308, -1e308, 5e-324, 2**70, True, (1, 2), [3], {}, object()]


def _pick(rng: np.random.Generator, good: Any, bad: list[Any] = _BAD_SCALARS, p_bad: float = 0.08) -> Any:
    return bad[int(rng.integers(len(bad)))] if rng.random() < p_bad else good


def _frame(rng: np.random.Generator, h: int, w: int) -> Any:
    """A frame: mostly a textured grey image of the size asked for, sometimes anything but."""
    r = rng.random()
    if r < 0.85:
        img = rng.random((h, w)).astype(np.float32)
        img = (img * 255).astype(np.uint8) if rng.random() < 0.5 else img
        return img
    kinds: list[Callable[[], Any]] = [
        lambda: np.zeros((h, w), np.uint8),
        lambda: np.full((h, w), np.nan, np.float32),
        lambda: np.full((h, w), np.inf),
        lambda: rng.random((h, w, 3)).astype(np.float32),
        lambda: (rng.random((h, w, 4)) * 65535).astype(np.uint16),
        lambda: rng.random((h + 1, w)),
        lambda: rng.random((h,)),
        lambda: rng.random((h, w, 2)),
        lambda: np.zeros((0, 0)),
        lambda: rng.random((h, w)) > 0.5,
        lambda: (rng.random((h, w)) + 1j).astype(np.complex64),
        lambda: np.empty((h, w), dtype=object),
        lambda: rng.integers(-5, 5, (h, w)).astype(np.int32),
        lambda: "frame.png",
        lambda: None,
        lambda: [[0.5] * w] * h,
    ]
    return kinds[int(rng.integers(len(kinds)))]()


def _camera(rng: np.random.Generator) -> Any:
    if rng.random() < 0.9:
        return Camera(int(rng.integers(96, 161)), int(rng.integers(96, 161)), float(rng.uniform(100, 800)))
    return _pick(rng, None, _BAD_SCALARS + ["camera"], p_bad=1.0)


def _xy(rng: np.random.Generator, cam: Any) -> Any:
    if rng.random() < 0.6 or not isinstance(cam, Camera):
        return None
    r = rng.random()
    if r < 0.8:
        return (float(rng.uniform(0, cam.width)), float(rng.uniform(0, cam.height)))
    return [(float("nan"), 3.0), (1.0,), (float("inf"), 80.0), (-50.0, 10.0), "10,20", (1, 2, 3), (None, 1), (1e308, 1e308)][int(rng.integers(8))]


def _options(rng: np.random.Generator, method: str) -> dict[str, Any]:
    if rng.random() < 0.7:
        return {}
    names = {
        "paper": ["threshold", "average", "min_count", "n_lines", "use_image_slant_rate", "threshold_rule", "count"],
        "robust": ["min_wavelength_px", "history", "n_orient", "fusion_pairs", "blur_sigma_px", "use_image_slant_rate", "fusion_model"],
        "horn": ["levels", "model", "blur_sigma_px", "iterations"],
        "flow_divergence": ["preset", "fit_border_px", "scale_from"],
        "keypoint_scale": ["n_features", "min_matches", "fast_threshold"],
        "ecc_affine": ["levels", "gauss_filt_size", "init_scales", "eps"],
    }[method] + ["bogus"]
    values = [2.5, -1, 0, 3, 1e9, "abc", True, False, None, float("nan"), [1, 2], "fronto", "otsu", "transitions", 4, 0.2]
    k = names[int(rng.integers(len(names)))]
    return {k: values[int(rng.integers(len(values)))]}


def _arrays_in(obj: Any, depth: int = 0, seen: set | None = None) -> list[np.ndarray]:
    """Every NumPy array reachable from an object's attributes (a few levels deep)."""
    seen = set() if seen is None else seen
    if id(obj) in seen or depth > 6:
        return []
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        return [obj]
    out: list[np.ndarray] = []
    if isinstance(obj, dict):
        items = list(obj.values())
    elif isinstance(obj, (list, tuple, deque, set)):
        items = list(obj)
    elif is_dataclass(obj) and not isinstance(obj, type):
        items = [getattr(obj, f.name, None) for f in fields(obj)] + list(getattr(obj, "__dict__", {}).values())
    elif hasattr(obj, "__dict__") and type(obj).__module__.startswith("looming"):
        items = list(vars(obj).values())
    else:
        return []
    for v in items:
        out += _arrays_in(v, depth + 1, seen)
    return out


def _check_estimate(e: Any) -> str:
    if getattr(e, "valid", False):
        vals = [e.looming_per_s]
        if not all(isinstance(v, float) and math.isfinite(v) for v in vals) or not (0.0 <= e.confidence <= 1.0):
            return "non_finite"
    elif not getattr(e, "reason", ""):
        return "non_finite"  # invalid without a reason is as bad
    return "ok"


_GEOMETRY = ("camera", "hfov", "plane")


def _geometry_call(kind: str, rng: np.random.Generator) -> None:
    """One hostile call of ``Camera``, ``Camera.from_hfov`` or ``plane_from_slant_tilt``."""
    if kind == "camera":
        Camera(_pick(rng, int(rng.integers(8, 2000))), _pick(rng, int(rng.integers(8, 2000))), _pick(rng, float(rng.uniform(1, 5000))),
               _pick(rng, None), _pick(rng, None))
    elif kind == "hfov":
        Camera.from_hfov(_pick(rng, int(rng.integers(8, 2000))), _pick(rng, 480), _pick(rng, float(rng.uniform(1, 179))))
    else:
        plane_from_slant_tilt(_pick(rng, float(rng.uniform(1, 1e4))), _pick(rng, float(rng.uniform(0, 1.5))), _pick(rng, 0.3), _pick(rng, 0.0))


def run_case(rng: np.random.Generator) -> tuple[str, str]:
    """Draw one hostile call, run it, and return ``(entry point, outcome)``."""
    kind = ["camera", "plane", "estimator", "relative_scale", "hfov", "video"][int(rng.integers(6))]
    inputs: list[np.ndarray] = []
    keep: list[np.ndarray] = []
    try:
        if kind in _GEOMETRY:
            _geometry_call(kind, rng)
            return kind, "ok"
        cam = _camera(rng)
        method = _pick(rng, METHODS[int(rng.integers(len(METHODS)))], ["nope", "paper:average=2.5", "robust:history=abc", ":", "", None, 3], 0.1)
        window = _pick(rng, int(rng.integers(16, 97)) if rng.random() < 0.2 else int(rng.integers(64, 97)), [0, 15, 10**5, 2000, -3, 64.0, "64", None], 0.05)
        h, w = (cam.height, cam.width) if isinstance(cam, Camera) else (120, 120)
        if kind == "relative_scale":
            a, bb = _frame(rng, h, w), _frame(rng, h, w)
            inputs = [x.copy() for x in (a, bb) if isinstance(x, np.ndarray)]
            keep = [x for x in (a, bb) if isinstance(x, np.ndarray)]
            s = relative_scale(a, bb, cam, _xy(rng, cam), _xy(rng, cam), _pick(rng, "robust", ["paper", None, 3], 0.1), window_px=window)
            out = "ok" if (s.valid and math.isfinite(s.scale)) or (not s.valid and s.reason) else "non_finite"
        elif kind == "estimator":
            opts = _options(rng, method) if method in METHODS else {}
            est = LoomingEstimator(cam, window, method, **opts)
            t = 0.0
            out = "ok"
            for _ in range(int(rng.integers(1, 5))):
                f = _frame(rng, h, w)
                if isinstance(f, np.ndarray):
                    inputs.append(f.copy())
                    keep.append(f)
                t = _pick(rng, t + float(rng.uniform(0.001, 1.0)), [None, float("nan"), float("inf"), t, t - 1.0, "1.0", t + 5e-324], 0.1)
                e = est.update(f, t, _xy(rng, cam), _pick(rng, None, [float("nan"), 1e308, "0.1", 0.01, -0.02, float("inf")], 0.2))
                out = _check_estimate(e)
                if out != "ok":
                    break
            if out == "ok" and keep and any(np.shares_memory(x, a) for x in keep for a in _arrays_in(est)):
                out = "aliased"
        else:  # video
            from looming.video import VideoLoomingEstimator

            fix = _pick(rng, "auto", [(float("nan"), 1.0), (1e9, 1e9), "centre", (5.0,), None], 0.2)
            est = VideoLoomingEstimator(cam, window, method, fixation=fix)
            t = 0.0
            out = "ok"
            for _ in range(int(rng.integers(1, 4))):
                f = _frame(rng, h, w)
                if isinstance(f, np.ndarray):
                    inputs.append(f.copy())
                    keep.append(f)
                t = t + float(rng.uniform(0.001, 1.0))
                e = est.update(f, t)
                out = _check_estimate(e)
                if out != "ok":
                    break
            if out == "ok" and keep and any(np.shares_memory(x, a) for x in keep for a in _arrays_in(est)):
                out = "aliased"
    except LoomingError as exc:
        msg = str(exc)
        out = "looming_error" if msg and "\n" not in msg else "other_error"
    except Exception:  # noqa: BLE001 - the point: anything else is a defect
        if RAISE:
            raise
        out = "other_error"
    if out in ("ok", "looming_error") and any(not np.array_equal(a, b, equal_nan=True) for a, b in zip(inputs, keep) if a.dtype != object):
        out = "mutated"
    return kind, out


def describe_defect(seed: int) -> str:
    """Re-run a case and say what went wrong (for a failing test's message)."""
    import traceback

    rng = np.random.default_rng(seed)
    try:
        kind, out = run_case(rng)
        return f"seed {seed}: {kind} -> {out}"
    except Exception:  # noqa: BLE001
        return f"seed {seed}: {traceback.format_exc()}"


assert looming  # the package under test


_SPEC_VALUES = ["2.5", "-1", "0", "3", "1e9", "abc", "true", "false", "nan", "inf", "", "otsu", "transitions", "fronto", "4", "0.2", "1,2"]


def run_cheap_case(rng: np.random.Generator) -> tuple[str, str]:
    """One hostile call of the cheap entry points: cameras, planes, and every method's options
    (as keywords and as the command line's ``name:key=value`` spec), built but not run.

    Thousands of these take a second or two, so ``make test`` can afford them beside the
    heavier :func:`run_case` (which feeds frames)."""
    from looming.core.methods import parse_method_spec
    from looming.core.options import config_from_options
    from looming.robust.config import RobustConfig

    kind = ["camera", "hfov", "plane", "options", "spec"][int(rng.integers(5))]
    try:
        if kind in _GEOMETRY:
            _geometry_call(kind, rng)
        else:
            method = METHODS[int(rng.integers(len(METHODS)))]
            if kind == "options":
                opts = _options(rng, method)
            else:
                key = _options(rng, method) or {"bogus": 1}
                spec = method + "".join(f":{k}={_SPEC_VALUES[int(rng.integers(len(_SPEC_VALUES)))]}" for k in key)
                name, opts = parse_method_spec(_pick(rng, spec, [":", "", "::", "robust:", "paper:=3", "nope:a=1", None, 5], 0.1))
                method = name
            if method == "robust":  # its grid costs ~8 ms to build: check the options the way its constructor does
                config_from_options(RobustConfig, "robust", None, opts)
            else:
                LoomingEstimator(_camera(rng) if rng.random() < 0.1 else Camera(128, 128, 300.0), 64, method, **opts)
        return kind, "ok"
    except LoomingError as exc:
        msg = str(exc)
        return kind, ("looming_error" if msg and "\n" not in msg else "other_error")
    except Exception:  # noqa: BLE001 - the point: anything else is a defect
        if RAISE:
            raise
        return kind, "other_error"
