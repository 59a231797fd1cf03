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


# ---------------------------------------------------------------------------------------------------
# Every public name: each callable in a package's ``__all__`` (classes with their methods), every
# config dataclass and the file formats, called with hostile values.
# ---------------------------------------------------------------------------------------------------

#: the packages whose ``__all__`` is the public surface (``looming`` itself holds the core's names)
PUBLIC_PACKAGES = ("looming.video", "looming.synthetic", "looming.evaluation", "looming.sim", "looming.baselines", "looming.paper",
                   "looming.robust", "looming")
#: config dataclasses that no package exports by name but that a user fills in (each is fuzzed like a public name)
EXTRA_CONFIGS = ("looming.synthetic.conditions:ConditionParams", "looming.core.parallel:ParallelConfig",
                 "looming.baselines.horn:HornConfig", "looming.baselines.flow_divergence:FlowDivergenceConfig",
                 "looming.baselines.keypoint_scale:KeypointScaleConfig", "looming.baselines.ecc_affine:EccAffineConfig",
                 "looming.core.temporal:FilterConfig")
#: the file formats read by public loaders (a hostile file written, then read and used)
FILE_FORMATS = ("format:calibration", "format:truth", "format:gyro")
#: ``os_error``: an OSError of one line from the file system on a path given (no such folder, no permission,
#: a name too long): an answer about the environment, not a defect of the call
PUBLIC_OUTCOMES = ("ok", "looming_error", "os_error", "other_error", "non_finite")


def public_names() -> list[str]:
    """Every callable the packages export (a class once, under the subpackage that exports it; constants left
    out), the extra configs and the file formats, as ``"package:name"``."""
    import importlib

    out, seen = [], set()
    for pkg in PUBLIC_PACKAGES:
        mod = importlib.import_module(pkg)
        for name in mod.__all__:
            obj = getattr(mod, name)
            if not callable(obj) or id(obj) in seen or (isinstance(obj, type) and issubclass(obj, BaseException)):
                continue
            if getattr(obj, "_is_protocol", False):  # a typing.Protocol (RecordSink): a shape to implement, not a call
                continue
            seen.add(id(obj))
            out.append(f"{pkg}:{name}")
    return out + list(EXTRA_CONFIGS) + list(FILE_FORMATS)


def _resolve(qual: str) -> Any:
    import importlib

    mod, name = qual.split(":")
    return getattr(importlib.import_module(mod), name)


class _Fixtures:
    """Good inputs, built once per process: a small camera, textured frames of an approach, files."""

    def __init__(self) -> None:
        import tempfile

        self._tmp = tempfile.TemporaryDirectory(prefix="looming-fuzz-")
        self.tmp = __import__("pathlib").Path(self._tmp.name)
        self.cam = Camera(128, 96, 150.0)
        self._cache: dict[str, Any] = {}

    def get(self, key: str) -> Any:
        if key not in self._cache:
            self._cache[key] = getattr(self, "_make_" + key)()
        return self._cache[key]

    def _make_texture(self):
        from looming.synthetic import load_texture

        return load_texture("blobs")

    def _make_frames(self):
        from looming.synthetic import render_plane

        return [render_plane(self.cam, self.get("texture"), plane_from_slant_tilt(500.0 - 10.0 * k, 0.3, 0.5), supersample=1).astype(np.float32)
                for k in range(4)]

    def _make_gray(self):
        return self.get("frames")[0]

    def _make_u8(self):
        return (np.clip(self.get("gray"), 0, 1) * 255).astype(np.uint8)

    def _make_calibration(self):
        from looming.video import CameraCalibration

        return CameraCalibration.from_camera(self.cam)

    def _make_estimate(self):
        from looming import LoomingEstimate

        return LoomingEstimate(1.0, 0.2, 0.3, 0.5, True, "", 0.8, 1.0, 0.02, "paper", {"fixation_xy": [64.0, 48.0]}, 0.01, 0.1)

    def _make_records(self):
        from looming.video.records import frame_record

        est = self.get("estimate")
        return [frame_record(i, replace_t(est, 0.1 * i)) for i in range(3)]

    def _make_frames_dir(self):
        import cv2

        d = self.tmp / "frames"
        d.mkdir(exist_ok=True)
        for i, f in enumerate(self.get("frames")):
            cv2.imwrite(str(d / f"{i:03d}.png"), (np.clip(f, 0, 1) * 255).astype(np.uint8))
        return d

    def _make_video(self):
        import cv2

        p = self.tmp / "v.avi"
        vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"MJPG"), 10, (128, 96))
        for f in self.get("frames"):
            vw.write(cv2.cvtColor((np.clip(f, 0, 1) * 255).astype(np.uint8), cv2.COLOR_GRAY2BGR))
        vw.release()
        return p

    def _make_calibration_file(self):
        p = self.tmp / "cal.yaml"
        p.write_text("image_width: 128\nimage_height: 96\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [150, 0, 63.5, 0, 150, 47.5, 0, 0, 1]\n"
                     "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.01, 0, 0, 0, 0]\n")
        return p

    def _make_truth_file(self):
        import json

        p = self.tmp / "truth.json"
        p.write_text(json.dumps(_truth_doc(4)))
        return p

    def _make_gyro_file(self):
        p = self.tmp / "gyro.csv"
        p.write_text("t_s,wx_rad_s,wy_rad_s,wz_rad_s\n" + "".join(f"{0.05 * k},0.01,0.0,0.0\n" for k in range(10)))
        return p

    def _make_context(self):
        from looming.video.context import _FrameContext

        return _FrameContext(self.get("gray"), self.cam.shape)

    def _make_spectrum(self):
        from looming.robust import window_spectrum

        return window_spectrum(self.get("gray"), (64.0, 48.0), 64)

    def _make_sim_config(self):
        from looming.sim import CameraConfig, SimConfig, WorldConfig

        return SimConfig(world=WorldConfig(n_obstacles=2, course_length_m=4.0), camera=CameraConfig(width_px=160, height_px=120), time_limit_s=0.6)

    def out(self, suffix: str) -> str:
        import uuid

        return str(self.tmp / f"out-{uuid.uuid4().hex[:8]}{suffix}")


def replace_t(est: Any, t_s: float) -> Any:
    from dataclasses import replace

    return replace(est, t_s=t_s)


def _truth_doc(n: int, n_points: int = 1) -> dict[str, Any]:
    return {"fps": 10.0, "timestamps_s": [0.1 * k for k in range(n)], "width": 128, "height": 96, "focal_px": [150.0, 150.0],
            "principal_point_px": [63.5, 47.5],
            "points": [{"id": j, "uv_frame0": [64.0, 48.0], "uv": [[64.0, 48.0]] * n, "range_m": [0.5 - 0.01 * k for k in range(n)],
                        "looming_per_s": [0.2] * n} for j in range(n_points)]}


_FX: _Fixtures | None = None


def fixtures() -> _Fixtures:
    global _FX
    if _FX is None:
        _FX = _Fixtures()
    return _FX


def _nested(depth: int) -> list:
    v: list = []
    for _ in range(depth):
        v = [v]
    return v


#: hostile values for any argument
_HOSTILE_ANY: list[Callable[[], Any]] = [
    lambda: None, lambda: "abc", lambda: "", lambda: float("nan"), lambda: float("inf"), lambda: -float("inf"), lambda: -1, lambda: 0,
    lambda: 1e300, lambda: -1e300, lambda: 5e-324, lambda: 2**70, lambda: True, lambda: {}, lambda: {"x": 1}, lambda: [], lambda: (1,),
    lambda: object(), lambda: _nested(3000), lambda: np.zeros((0, 0)), lambda: np.full((3, 3), np.nan), lambda: b"\x00\xff",
]


def _hostile_for(good: Any, rng: np.random.Generator) -> Any:
    """A hostile value shaped after a good one (its type, scaled to extremes, of another shape), or any hostile value."""
    import dataclasses

    if rng.random() < 0.35:
        return _HOSTILE_ANY[int(rng.integers(len(_HOSTILE_ANY)))]()
    if isinstance(good, bool):
        return [None, 2, "yes", np.bool_(True), float("nan")][int(rng.integers(5))]
    if isinstance(good, (int, np.integer)):
        return [0, -1, -(2**31), 10**9, 2**31, 2**63, 10**18, 1, 2, 3, 7, good + 1, -good, float(good) + 0.5, np.uint8(255), np.int64(-5)][int(rng.integers(16))]
    if isinstance(good, (float, np.floating)):
        g = float(good) or 1.0
        return [g * 1e200, -g * 1e200, g * 1e-300, -g, 0.0, 1e308, -1e308, 5e-324, -5e-324, float("nan"), float("inf"), g * 1e6, g * 1e-9,
                10**400 if False else 2**1100, np.float32(3e38), np.float16(g)][int(rng.integers(16))]
    if isinstance(good, str):
        return ["", "nope", "x" * 5000, "\n", "a\nb", "robust:history=abc", ":", "paper:average=2.5", "sub/../traversal", "nan", 5][int(rng.integers(11))]
    if isinstance(good, np.ndarray):
        a = good
        kinds: list[Callable[[], Any]] = [
            lambda: np.zeros((0,) * max(a.ndim, 1), a.dtype), lambda: np.full(a.shape, np.nan), lambda: np.full(a.shape, np.inf),
            lambda: -a if a.dtype.kind in "fi" else a, lambda: a * 1e300 if a.dtype.kind == "f" else a, lambda: a.ravel()[:1],
            lambda: a.reshape(-1), lambda: a[..., None], lambda: np.stack([a, a, a], -1), lambda: a.T, lambda: a.astype(np.complex64),
            lambda: a.astype(object), lambda: (a > 0.5) if a.dtype.kind == "f" else a.astype(bool), lambda: a.astype(np.int64) - 5,
            lambda: a[::2] if a.ndim else a, lambda: np.zeros((1,) * max(a.ndim, 1)), lambda: a.tolist(), lambda: np.full(a.shape, 1e300),
            lambda: np.zeros((2, 2, 2, 2)),
        ]
        return kinds[int(rng.integers(len(kinds)))]()
    if isinstance(good, (tuple, list)):
        if good and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in good):
            n = len(good)
            kinds = [
                lambda: type(good)([float("nan")] * n), lambda: type(good)(list(good)[:-1]), lambda: type(good)(list(good) + [1]),
                lambda: type(good)([1e308] * n), lambda: type(good)([-1e6] + [1e6] * (n - 1)), lambda: type(good)([0] * n),
                lambda: type(good)([-1] * n), lambda: type(good)([10**9] * n), lambda: type(good)([5e-324] * n), lambda: "1,2",
                lambda: {"x": 1}, lambda: type(good)([None] * n), lambda: type(good)(["a"] * n), lambda: _nested(50), lambda: 5,
                lambda: type(good)([float("inf")] * n), lambda: np.array(good, dtype=float)[None], lambda: type(good)([2.5] * n),
            ]
            return kinds[int(rng.integers(len(kinds)))]()
        kinds = [lambda: type(good)(), lambda: type(good)([None]), lambda: type(good)(["x"]), lambda: list(good) * 200, lambda: (1, 2, 3),
                 lambda: [good], lambda: type(good)([{"x": float("nan")}])]
        return kinds[int(rng.integers(len(kinds)))]()
    if dataclasses.is_dataclass(good) and not isinstance(good, type):
        fs = [f for f in dataclasses.fields(good) if f.init]
        if fs:
            f = fs[int(rng.integers(len(fs)))]
            bad = _hostile_for(getattr(good, f.name), rng)
            return _Deferred(lambda: dataclasses.replace(good, **{f.name: bad.make() if isinstance(bad, _Deferred) else bad}),
                             f"{type(good).__name__}({f.name}={_short(bad)})")
    if isinstance(good, dict):
        return [{"x": 1}, {1: 2}, {"": None}, [], "x", {k: None for k in good}][int(rng.integers(6))]
    if callable(good):
        return [lambda *a, **k: "x", lambda *a, **k: (float("nan"), 0.0, 0.0), lambda *a, **k: None, 3][int(rng.integers(4))]
    return _HOSTILE_ANY[int(rng.integers(len(_HOSTILE_ANY)))]()


class _Deferred:
    """A value built inside the call (a config whose construction is itself under test)."""

    def __init__(self, make: Callable[[], Any], label: str) -> None:
        self.make, self.label = make, label

    def __repr__(self) -> str:
        return self.label


def _short(v: Any, n: int = 80) -> str:
    if isinstance(v, np.ndarray):
        return f"array(shape={v.shape}, dtype={v.dtype})"
    import reprlib

    r = reprlib.Repr()
    r.maxlevel, r.maxstring, r.maxother, r.maxlist, r.maxdict, r.maxtuple = 3, n, n, 6, 6, 6
    try:
        r = r.repr(v)
    except Exception:  # noqa: BLE001
        r = f"<{type(v).__name__}>"
    return r if len(r) <= n else r[: n - 3] + "..."


# Good values: by "qualified name.param" first, then by parameter name; a default is kept otherwise.
def _good_table() -> dict[str, Callable[[_Fixtures], Any]]:
    import io as _io

    def cam(fx):
        return fx.cam

    def xy(fx):
        return (64.0, 48.0)

    def gray(fx):
        return fx.get("gray")

    def lazy(mod: str, name: str, *a: Any, **k: Any) -> Callable[[_Fixtures], Any]:
        return lambda fx: _resolve(f"{mod}:{name}")(*a, **k)

    return {
        # by parameter name
        "camera": cam, "calibration": lambda fx: fx.get("calibration"), "frame": gray, "gray": gray, "image": gray, "img": gray,
        "frame_a": gray, "frame_b": lambda fx: fx.get("frames")[1], "prev_gray": gray, "ref_gray": gray, "window": gray,
        "window_with_margin": gray, "patch": gray, "values": gray, "bgr": lambda fx: np.dstack([fx.get("u8")] * 3),
        "t_s": lambda fx: 0.1, "dt_s": lambda fx: 0.1, "fixation_xy": xy, "xy": xy, "center_xy": xy, "start_xy": xy, "prev_xy": xy,
        "ref_xy": xy, "point_xy": xy, "xy_ideal": xy, "half_extent_xy": lambda fx: (30.0, 20.0), "window_px": lambda fx: 32,
        "size_px": lambda fx: 32, "side_px": lambda fx: 32.0, "crop_px": lambda fx: 64, "texture": lambda fx: fx.get("texture"),
        "plane": lambda fx: plane_from_slant_tilt(500.0, 0.3), "pose": lambda fx: None, "range_mm": lambda fx: 500.0,
        "est": lambda fx: fx.get("estimate"), "estimate": lambda fx: fx.get("estimate"), "primary": lambda fx: fx.get("estimate"),
        "records": lambda fx: fx.get("records"), "rec": lambda fx: fx.get("records")[0], "ctx": lambda fx: fx.get("context"),
        "settings": lambda fx: _resolve("looming.video.points:_PointSettings")(fx.get("calibration"), 32, "paper"),
        "region": lambda fx: _resolve("looming.video.points:_Region")((64.0, 48.0), (30.0, 20.0)),
        "energy": lambda fx: fx.get("context").energy(32), "method": lambda fx: "paper", "methods": lambda fx: ["paper"],
        "textures": lambda fx: ["blobs"], "texture_fn": lambda fx: None, "name_or_path": lambda fx: "blobs", "rng": lambda fx: 0,
        "seed": lambda fx: 0, "stream": lambda fx: _io.StringIO(), "reading_at": lambda fx: (lambda t: (0.01, 0.0, 0.0)),
        "w_cam": lambda fx: (0.01, 0.02, 0.0), "R_v_prev": lambda fx: np.eye(3), "R_v_now": lambda fx: np.eye(3), "R": lambda fx: np.eye(3),
        "R_cam_from_world": lambda fx: np.eye(3), "center_world": lambda fx: np.zeros(3), "K": lambda fx: fx.cam.K, "dist": lambda fx: np.zeros(5),
        "H": lambda fx: _resolve("looming.video.virtual:virtual_fixation_homography")(fx.cam, (70.0, 50.0)),
        "points_cam": lambda fx: np.array([[10.0, 5.0, 500.0]]), "points_world": lambda fx: np.array([[10.0, 5.0, 500.0]]),
        "points_px": lambda fx: np.array([[10.0, 5.0]]), "origin": lambda fx: np.array([0.0, 0.0, 500.0]), "u_axis": lambda fx: np.array([1.0, 0.0, 0.0]),
        "v_axis": lambda fx: np.array([0.0, 1.0, 0.0]), "s_mm": lambda fx: np.zeros(3), "t_mm": lambda fx: np.zeros(3),
        "angles_rad": lambda fx: np.linspace(0, np.pi, 8, endpoint=False), "densities": lambda fx: 1.0 + 0.2 * np.cos(2 * np.linspace(0, np.pi, 8, endpoint=False)),
        "edges": lambda fx: _resolve("looming.paper:edge_map")(fx.get("gray"), 0.15), "edges_with_margin": lambda fx: _resolve("looming.paper:edge_map")(fx.get("gray"), 0.15),
        "margin_px": lambda fx: 8, "threshold": lambda fx: 0.15, "n_lines": lambda fx: 8, "spec": lambda fx: fx.get("spectrum"),
        "spec_a": lambda fx: fx.get("spectrum"), "spec_b": lambda fx: fx.get("spectrum"), "sub_ref": lambda fx: [fx.get("spectrum")] * 4,
        "cfg": lazy("looming.robust", "RobustConfig"), "log_scale": lambda fx: 0.05, "rotation_rad": lambda fx: 0.0, "focal_px": lambda fx: 150.0,
        "tpl": lambda fx: _resolve("looming.robust:direct_template")(fx.get("gray"), (64.0, 48.0), 32, _resolve("looming.robust:RobustConfig")()),
        "slant_rad": lambda fx: 0.3, "tilt_rad": lambda fx: 0.5, "dln_gamma": lambda fx: -0.1, "dln_rho": lambda fx: -0.05,
        "layers": lambda fx: [_resolve("looming.synthetic:PlaneLayer")(fx.get("texture"), plane_from_slant_tilt(500.0))],
        "effects": lazy("looming.synthetic", "CameraEffects", blur_sigma_px=1.0, noise_sigma=0.01),
        "cylinders": lambda fx: [_resolve("looming.sim:Cylinder")(2.0, 0.0, 0.3)], "results": lambda fx: [],
        "out_dir": lambda fx: fx.out(""), "base": lambda fx: fx.get("sim_config"), "episodes": lambda fx: 1,
        "gray_region": lambda fx: fx.get("context").gray_region, "n": lambda fx: 2, "count": lambda fx: 2,
        "x0": lambda fx: 0, "y0": lambda fx: 0, "x1": lambda fx: 64, "y1": lambda fx: 48, "index": lambda fx: 0, "point_id": lambda fx: 0,
        "timestamps_s": lambda fx: np.arange(4) * 0.1, "w_rad_s": lambda fx: np.zeros((4, 3)), "threshold_s": lambda fx: 5.0,
        "ttc_s": lambda fx: 5.0, "looming_per_s": lambda fx: 0.2, "fixation": lambda fx: (64.0, 48.0), "width": lambda fx: 128, "height": lambda fx: 96,
        "hfov_deg": lambda fx: 60.0, "mm_per_px": lambda fx: 0.5, "name": lambda fx: "t", "valid": lambda fx: True, "reason": lambda fx: "",
        "scale": lambda fx: 1.05, "d_min": lambda fx: 0.8, "d_max": lambda fx: 1.0, "weights": lambda fx: None, "interpolation": lambda fx: 2,
        "crop_xy": lambda fx: np.array([[1.0, 2.0], [3.0, 4.0]]), "twist_body": lambda fx: np.zeros(6), "action": lambda fx: np.zeros(2),
        "frames": lambda fx: [_resolve("looming.video:Frame")(i, 0.1 * i, f) for i, f in enumerate(fx.get("frames")[:3])],
        "estimator": lambda fx: _resolve("looming.video:VideoLoomingEstimator")(fx.cam, 32, "paper", fixation=(64.0, 48.0)),
        "scene": lambda fx: _small_scene(fx), "world": lambda fx: None, "config": lambda fx: None, "n_points": lambda fx: 0,
        "dslant_rad": lambda fx: None, "prev_log_scale": lambda fx: None, "gamma": lambda fx: 0.1, "directional": lambda fx: np.ones(8),
        "edge_fraction": lambda fx: 0.1, "bins": lambda fx: 32, "log_scale_step": lambda fx: 0.01, "fps": lambda fx: 10.0,
        # by qualified name and parameter (the good path kept small and cheap)
        "looming.video:load_calibration.path": lambda fx: str(fx.get("calibration_file")), "looming.video:load_truth.path": lambda fx: str(fx.get("truth_file")),
        "looming.video:GyroSeries.from_csv.path": lambda fx: str(fx.get("gyro_file")), "looming.video:CsvFrameWriter.path": lambda fx: fx.out(".csv"),
        "looming.video:OverlayWriter.path": lambda fx: fx.out(".avi"), "looming.video:write_result_json.path": lambda fx: fx.out(".json"),
        "looming.synthetic:write_labelled_sequence.path": lambda fx: fx.out(""),
        "looming.synthetic:write_labelled_sequence.params": lambda fx: _small_handheld(),
        "looming.synthetic:HandheldRealScene.params": lambda fx: _small_handheld(),
        "looming.video:open_source.spec": lambda fx: str(fx.get("frames_dir")), "looming.video:ImageSequenceSource.spec": lambda fx: str(fx.get("frames_dir")),
        "looming.video:VideoFileSource.path": lambda fx: str(fx.get("video")), "looming.video:CameraSource.index": lambda fx: 99,
        "looming.video:OverlayWriter.width": lambda fx: 128, "looming.video:OverlayWriter.height": lambda fx: 96,
        "looming.video:VideoLoomingEstimator.window_px": lambda fx: 32, "looming.video:VideoLoomingEstimator.method": lambda fx: "paper",
        "looming.video:VideoLoomingEstimator.fixation": lambda fx: (64.0, 48.0),
        "looming:LoomingEstimator.window_px": lambda fx: 32, "looming:LoomingEstimator.method": lambda fx: "paper",
        "looming:relative_scale.window_px": lambda fx: 64, "looming.robust:relative_scale.window_px": lambda fx: 64,
        "looming.robust:RobustMethod.window_px": lambda fx: 64, "looming.robust:window_spectrum.window_px": lambda fx: 64,
        "looming.robust:perspective_tan_slant.window_px": lambda fx: 64, "looming.robust:perspective_tan_slant.config": lazy("looming.robust", "RobustConfig"),
        "looming.robust:match_spectra.config": lambda fx: None,
        "looming.paper:paper_density.config": lazy("looming.paper", "PaperDensityConfig", margin_px=8),
        "looming.paper:threshold_from_window.config": lazy("looming.paper", "PaperDensityConfig"),
        "looming.video:FixationTracker.config": lazy("looming.video", "TrackerConfig", patch_px=48, search_px=16),
        "looming.video:FixationTracker.fixation_xy": xy, "looming.video:FrameContext.shape": lambda fx: fx.cam.shape,
        "looming.video:FrameContext.tracker_config": lambda fx: None, "looming.video:GyroFeed.estimator": lambda fx: _resolve("looming.video:VideoLoomingEstimator")(fx.cam, 32, "paper", fixation=(64.0, 48.0)),
        "looming.video:VirtualFixation.crop_px": lambda fx: 64, "looming.video:Region.window_px": lambda fx: 32.0,
        "looming.synthetic:ApproachScene.texture": lambda fx: "blobs", "looming.synthetic:ApproachScene.camera": cam,
        "looming.synthetic:ApproachScene.window_px": lambda fx: 32, "looming.synthetic:ApproachScene.margin_px": lambda fx: 8,
        "looming.synthetic:ApproachScene.supersample": lambda fx: 1, "looming.synthetic:ApproachScene.start_mm": lambda fx: 500.0,
        "looming.synthetic:ApproachScene.end_mm": lambda fx: 460.0, "looming.synthetic:FreeCameraScene.camera": cam,
        "looming.synthetic:FreeCameraScene.supersample": lambda fx: 1, "looming.synthetic:FreeCameraScene.start_mm": lambda fx: 500.0,
        "looming.synthetic:FreeCameraScene.end_mm": lambda fx: 460.0, "looming.synthetic:TwoPlaneScene.camera": cam,
        "looming.synthetic:TwoPlaneScene.n_frames": lambda fx: 3, "looming.synthetic:TwoPlaneScene.supersample": lambda fx: 1,
        "looming.synthetic:TwoPlaneScene.near_texture": lambda fx: "blobs", "looming.synthetic:TwoPlaneScene.far_texture": lambda fx: "blobs",
        "looming.synthetic:render_plane.supersample": lambda fx: 1, "looming.synthetic:render_layers.supersample": lambda fx: 1,
        "looming.synthetic:render_plane.effects": lambda fx: None, "looming.synthetic:Texture.image": lambda fx: fx.get("texture").image,
        "looming.synthetic:Texture.mm_per_px": lambda fx: 0.5, "looming.synthetic:RenderedScene.scene": lambda fx: _small_scene(fx),
        "looming.synthetic:RowPoses.R_cam_from_world": lambda fx: np.stack([np.eye(3)] * 96),
        "looming.synthetic:RowPoses.center_world": lambda fx: np.zeros((96, 3)), "looming.synthetic:camera_effects.name": lambda fx: "paper",
        "looming.evaluation:run_suite.cases": lambda fx: [(0.0, 0.0)], "looming.evaluation:run_suite.window_px": lambda fx: 32,
        "looming.evaluation:run_suite.**": lambda fx: dict(camera=fx.cam, supersample=1, margin_px=8, start_mm=500.0, end_mm=460.0),
        "looming.evaluation:run_approach.method": lambda fx: "paper",
        "looming.sim:run_episode.config": lambda fx: fx.get("sim_config"), "looming.sim:ClosedLoop.config": lambda fx: fx.get("sim_config"),
        "looming.sim:LoomingAvoidanceEnv.config": lambda fx: fx.get("sim_config"), "looming.sim:run_demo_episode.time_limit_s": lambda fx: 0.6,
        "looming.sim:run_demo_episode.n_obstacles": lambda fx: 2, "looming.sim:run_demo_episode.method": lambda fx: "paper",
        "looming.sim:generate_world.config": lazy("looming.sim", "WorldConfig"), "looming.sim:run_episodes.obstacles": lambda fx: (1, 2),
        "looming.sim:SimConfig.camera": lazy("looming.sim", "CameraConfig", width_px=160, height_px=120),
        "looming.sim:SimConfig.time_limit_s": lambda fx: 0.6, "looming.sim:PerceptionConfig.method": lambda fx: "paper",
        "looming.sim:LoomingAvoidanceEnv.n_obstacles": lambda fx: 2,
        "looming.sim:World.cylinders": lambda fx: (_resolve("looming.sim:Cylinder")(2.0, 0.0, 0.3),),
        "looming.baselines:ScaleStepMethod.config": lambda fx: None, "looming.baselines:ScaleStepMethod.window_px": lambda fx: 32,
        "looming.paper:PaperMethod.window_px": lambda fx: 32, "looming:PaperMethod.window_px": lambda fx: 32,
        "looming.paper:PaperMethod.config": lambda fx: None, "looming.paper:otsu_threshold.values": gray,
        "looming.paper:count_primitives.margin_px": lambda fx: 8, "looming.paper:row_column_transitions.margin_px": lambda fx: 8,
        "looming.synthetic.conditions:ConditionParams.camera": lambda fx: None,
        "looming:register_method.name": lambda fx: "fuzz_method", "looming:register_method.cls": lambda fx: _resolve("looming.paper:PaperMethod"),
    }


def _small_scene(fx: _Fixtures) -> Any:
    from looming.synthetic import ApproachScene

    return ApproachScene("blobs", camera=fx.cam, window_px=32, margin_px=8, supersample=1, start_mm=500.0, end_mm=460.0, step_mm=20.0)


def _small_handheld() -> Any:
    from looming.synthetic import HandheldRealParams

    return HandheldRealParams(n_frames=3, camera=Camera(128, 96, 150.0), window_px=32)


_GOOD: dict[str, Callable[[_Fixtures], Any]] | None = None
_MISSING = object()


def _good_value(qual: str, pname: str, param: Any, fx: _Fixtures) -> Any:
    import inspect

    global _GOOD
    if _GOOD is None:
        _GOOD = _good_table()
    for key in (f"{qual}.{pname}", pname if param.default is inspect.Parameter.empty else None):
        if key and key in _GOOD:
            return _GOOD[key](fx)
    if f"{qual}.{pname}" in _GOOD:
        return _GOOD[f"{qual}.{pname}"](fx)
    if param.default is not inspect.Parameter.empty:
        return _MISSING  # the default
    if pname in _GOOD:
        return _GOOD[pname](fx)
    ann = str(param.annotation)
    for k, v in (("int", 3), ("float", 0.5), ("str", "x"), ("bool", True), ("ndarray", fx.get("gray"))):
        if ann.startswith(k) or ann.startswith("np." + k):
            return v
    return None


def _call_with(fn: Any, qual: str, fx: _Fixtures, rng: np.random.Generator, log: list[str], n_bad: int | None = None) -> Any:
    """Call ``fn`` with good arguments except ``n_bad`` hostile ones; the call logged."""
    import inspect

    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        log.append(f"{qual}()")
        return fn()
    params = [p for p in sig.parameters.values() if p.kind not in (p.VAR_POSITIONAL,)]
    named = [p for p in params if p.kind != p.VAR_KEYWORD]
    if n_bad is None:
        n_bad = int(rng.choice([0, 1, 1, 1, 2]))
    bad = set(rng.choice(len(named), size=min(n_bad, len(named)), replace=False).tolist()) if named else set()
    kwargs: dict[str, Any] = {}
    for i, p in enumerate(named):
        good = _good_value(qual, p.name, p, fx)
        if i in bad:
            base = p.default if good is _MISSING else good
            kwargs[p.name] = _hostile_for(base, rng)
        elif good is not _MISSING:
            kwargs[p.name] = good
    extra = (_GOOD or {}).get(f"{qual}.**")
    if extra is not None:
        kwargs.update(extra(fx))
    if any(p.kind == p.VAR_KEYWORD for p in params) and rng.random() < 0.15:
        kwargs[["bogus", "threshold", "history", "camera", "n_orient"][int(rng.integers(5))]] = _hostile_for(1.0, rng)
    kwargs = {k: (v.make() if isinstance(v, _Deferred) else v) for k, v in kwargs.items()}
    log.append(f"{qual}(" + ", ".join(f"{k}={_short(v)}" for k, v in kwargs.items()) + ")")
    pos = [p.name for p in named if p.kind == p.POSITIONAL_ONLY]
    return fn(*[kwargs.pop(k) for k in pos if k in kwargs], **kwargs)


#: valid results: the fields that must then be finite (others may be NaN: "not measured")
_RESULT_FIELDS = {"LoomingEstimate": ("looming_per_s",), "ScaleEstimate": ("scale",), "SlantEstimate": ("slant_rad", "tilt_rad"),
                  "TrackStep": ("xy",), "SpectralMatch": ("log_scale",), "ScaleStep": ("log_scale",)}


def check_public_result(x: Any, depth: int = 0, where: str = "result") -> str:
    """``""`` when ``x`` holds no defect, else where the non-finite value is: a valid result whose value is not
    finite (or whose confidence is outside [0, 1]), an invalid one without a reason, an accepted config or a
    returned number or array that is not finite (NaN is allowed where a field's default is NaN: "unknown")."""
    import dataclasses

    if depth > 4:
        return ""
    if isinstance(x, (bool, np.bool_, str, type(None))):
        return ""
    if isinstance(x, (int, np.integer)):
        return ""
    if isinstance(x, (float, np.floating)):
        return "" if math.isfinite(float(x)) else f"{where} = {float(x)!r}"
    if isinstance(x, np.ndarray):
        if x.dtype.kind in "fc" and x.size and not np.isfinite(x).all():
            return f"{where}: array with non-finite values"
        return ""
    if isinstance(x, (list, tuple)):
        for i, v in enumerate(x[:50]):
            r = check_public_result(v, depth + 1, f"{where}[{i}]")
            if r:
                return r
        return ""
    if isinstance(x, dict):
        for k, v in list(x.items())[:80]:
            if isinstance(v, (float, np.floating)) and not math.isfinite(float(v)) and depth > 0:
                continue  # NaN in a record's dict is its documented "unknown"
            r = check_public_result(v, depth + 1, f"{where}[{k!r}]") if not isinstance(v, (float, np.floating)) else (
                "" if math.isfinite(float(v)) else f"{where}[{k!r}] = {v!r}")
            if r:
                return r
        return ""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        name = type(x).__name__
        valid = getattr(x, "valid", None)
        if valid is not None and not isinstance(valid, (bool, np.bool_)):
            return f"{where}: {name}.valid is {valid!r}"
        if valid is False:
            return "" if getattr(x, "reason", "x") else f"{where}: invalid {name} without a reason"
        if valid is True and name in _RESULT_FIELDS:
            for f in _RESULT_FIELDS[name]:
                v = getattr(x, f)
                vals = v if isinstance(v, tuple) else (v,)
                if not all(isinstance(u, (int, float, np.floating, np.integer)) and not isinstance(u, bool) and math.isfinite(float(u)) for u in vals):
                    return f"{where}: valid {name}.{f} = {v!r}"
            c = getattr(x, "confidence", 0.0)
            if not (isinstance(c, (int, float, np.floating)) and 0.0 <= float(c) <= 1.0):
                return f"{where}: valid {name}.confidence = {c!r}"
            return ""
        if valid is None:
            for f in dataclasses.fields(x):
                v = getattr(x, f.name, None)
                nan_ok = isinstance(f.default, float) and math.isnan(f.default)
                if isinstance(v, (float, np.floating)) and not math.isfinite(float(v)) and not (nan_ok and math.isnan(float(v))):
                    return f"{where}: {name}.{f.name} = {float(v)!r}"
                if isinstance(v, (np.ndarray, tuple)) or (dataclasses.is_dataclass(v) and not isinstance(v, type)):
                    r = check_public_result(v, depth + 1, f"{where}.{f.name}")
                    if r and not nan_ok:
                        return r
        return ""
    return ""


def _followups(obj: Any, qual: str, fx: _Fixtures, rng: np.random.Generator, log: list[str]) -> list[Any]:
    """Use what a constructor returned: a stream of frames for the estimators, items of the iterators, each
    public method once (its arguments good except one hostile now and then); the results to check."""
    import inspect

    out: list[Any] = []
    cls = type(obj)
    name = qual.split(":")[1]
    frames = fx.get("frames")
    if name in ("LoomingEstimator", "VideoLoomingEstimator", "GyroFeed", "PaperMethod", "RobustMethod", "ScaleStepMethod", "FixationTracker"):
        t = 0.0
        for k in range(int(rng.integers(2, 5))):
            f = frames[k % len(frames)]
            t += 0.1
            if name == "FixationTracker":
                args = [f if rng.random() > 0.1 else _hostile_for(f, rng)]
                log.append(f"  .update({_short(args[0])})")
                out.append(obj.update(*args))
                continue
            ft = t if rng.random() > 0.1 else _hostile_for(t, rng)
            ff = f if rng.random() > 0.1 else _hostile_for(f, rng)
            extra: list[Any] = []
            if name in ("PaperMethod", "RobustMethod", "ScaleStepMethod"):
                extra = [(64.0, 48.0) if rng.random() > 0.1 else _hostile_for((64.0, 48.0), rng), None if rng.random() > 0.1 else _hostile_for(0.1, rng)]
            elif rng.random() < 0.1:
                extra = [None, _hostile_for((0.0, 0.0, 0.0), rng)] if name != "GyroFeed" else [_hostile_for(0.1, rng)]
            log.append(f"  .update({_short(ff)}, {_short(ft)}, " + ", ".join(_short(e) for e in extra) + ")")
            out.append(obj.update(ff, ft, *extra))
            if isinstance(ft, float) and math.isfinite(ft):
                t = max(t, ft)
        return out
    if hasattr(obj, "frames") and callable(obj.frames) and name.endswith("Scene"):
        log.append("  .frames() x 2")
        for k, fr in enumerate(obj.frames()):
            out.append(fr)
            if k >= 1:
                break
    if name in ("ImageSequenceSource", "VideoFileSource", "CameraSource"):
        log.append("  iter x 2")
        try:
            for k, fr in enumerate(obj):
                out.append(fr)
                if k >= 1:
                    break
        finally:
            obj.close()
        return out
    if name in ("LoomingAvoidanceEnv",):
        log.append("  .reset(); .step() x 2")
        out.append(obj.reset(seed=int(rng.integers(100))))
        for _ in range(2):
            a = obj.action_space.sample() if rng.random() > 0.3 else _hostile_for(np.zeros(obj.action_space.shape), rng)
            log.append(f"  .step({_short(a)})")
            out.append(obj.step(a))
        obj.close()
        return out
    methods = [m for m, v in vars(cls).items() if not m.startswith("_") and (callable(v) or isinstance(v, (property, staticmethod, classmethod)))]
    for m in methods[:8]:
        v = inspect.getattr_static(obj, m)
        if isinstance(v, property):
            log.append(f"  .{m}")
            val = getattr(obj, m)
            if not ("ttc" in m or getattr(obj, "valid", True) is False):  # time to contact: inf (receding) and NaN (invalid) are its values
                out.append(val)
            continue
        if m in ("close", "reset", "frames", "rendered", "run", "render_radiance", "from_csv", "lost", "invalid") or m.startswith("to_"):
            if m.startswith("to_") or m in ("reset",):
                log.append(f"  .{m}()")
                out.append(getattr(obj, m)())
            continue
        out.append(_call_with(getattr(obj, m), f"{qual}.{m}", fx, rng, log, n_bad=int(rng.choice([0, 0, 1]))))
    if hasattr(obj, "close") and callable(obj.close):
        obj.close()
    return out


def _format_case(kind: str, fx: _Fixtures, rng: np.random.Generator, log: list[str]) -> list[Any]:
    """A hostile file of a format, read by its loader and used."""
    import json

    if kind == "format:truth":
        n = int(rng.integers(1, 6))
        doc: Any = _truth_doc(n, int(rng.integers(1, 3)))
        k = int(rng.integers(14))
        if k == 0:
            doc["points"] = _truth_doc(n, 2000)["points"]
        elif k == 1:
            doc["fps"] = [float("nan"), "10", 0, -5, 1e-300, None, [1], 1e308][int(rng.integers(8))]
        elif k == 2:
            doc["timestamps_s"] = [1e300 * j for j in range(n)] if rng.random() < 0.5 else [[0.1]] * n
        elif k == 3:
            doc["focal_px"] = [[1e-300, 1e-300], [0, 0], ["a", 1], [-5, 5], 3, None][int(rng.integers(6))]
        elif k == 4:
            doc["principal_point_px"] = [[1e6, -1e6], [float("nan"), 1], "x"][int(rng.integers(3))]
        elif k == 5:
            doc["width"] = ["wide", -5, 0, 1e9, True, 10**12][int(rng.integers(6))]
        elif k == 6:
            depth = int(rng.choice([50, 3000]))
            doc["points"] = "@NESTED@"
            doc = json.dumps(doc).replace('"@NESTED@"', "[" * depth + "]" * depth)
        elif k == 7:
            doc["points"][0]["uv"] = [[1e300, -1e300]] * n if rng.random() < 0.5 else [["a", "b"]] * n
        elif k == 8:
            doc["points"][0]["range_m"] = [-1.0] * n
        elif k == 9:
            doc["n_frames"] = 999
            doc["points"].append(dict(doc["points"][0]))
        elif k == 10:
            doc = [1, 2, 3] if rng.random() < 0.5 else "x"
        elif k == 11:
            doc["window_px"] = [10**12, 2.5, "64", -1][int(rng.integers(4))]
        elif k == 12:
            doc["points"][0]["id"] = [-1, None, {"a": 1}, [1]][int(rng.integers(4))]
        else:
            doc["angular_velocity_rad_s"] = [[0.0, 0.0, float(rng.choice([0.1, 1e300]))]] * n
        p = fx.tmp / f"truth-{int(rng.integers(1 << 30))}.json"
        text = (doc if isinstance(doc, str) else json.dumps(doc)) if rng.random() > 0.05 else "{" * 100000
        p.write_text(text)
        log.append(f"load_truth({_short(text, 160)})")
        from looming.video import load_truth
        from looming.video.truth import compare_with_truth

        tr = load_truth(p)
        out = [tr, tr.n_frames, tr.nearest(0, (64.0, 48.0))]
        out.append(compare_with_truth(fx.get("records"), tr, 32))
        return out
    if kind == "format:calibration":
        K = [150, 0, 63.5, 0, 150, 47.5, 0, 0, 1]
        k = int(rng.integers(10))
        if k == 0:
            K = [1, 2, 3]
        elif k == 1:
            K[int(rng.integers(9))] = [float("nan"), 1e300, -150, 0, "x", None, 1e-300][int(rng.integers(7))]
        size = "image_width: 128\nimage_height: 96\n"
        if k == 2:
            size = ["image_width: -5\nimage_height: 96\n", "image_width: 1e9\nimage_height: 1e9\n", "image_width: abc\nimage_height: 96\n",
                    "image_width: 127\nimage_height: 96\n", "image_width: 128\nimage_height: 95\n"][int(rng.integers(5))]
        dist = "[0.01, 0, 0, 0, 0]"
        if k == 3:
            dist = ["[1e300, 0, 0, 0, 0]", "[nan, 0, 0, 0, 0]", "[1, 2, 3]", "[]", "[50, -50, 1, 1, 20]", "abc"][int(rng.integers(6))]
        if k == 4:
            text = ["[1, 2, 3]", "", "%YAML:1.0\n---\n", "camera_matrix: " + "[" * 2000 + "]" * 2000, "\x00\xff", "{" * 50000][int(rng.integers(6))]
        else:
            text = size + f"camera_matrix:\n  rows: 3\n  cols: 3\n  data: {json.dumps(K) if k != 1 else str(K)}\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: {dist}\n"
        if k == 5:
            text += "distortion_model: equidistant\n"
        p = fx.tmp / f"cal-{int(rng.integers(1 << 30))}.yaml"
        p.write_text(text, errors="surrogateescape")
        log.append(f"load_calibration({_short(text, 160)})")
        from looming.video import VideoLoomingEstimator, load_calibration

        cal = load_calibration(p)
        cal = cal.for_size(128, 96)
        est = VideoLoomingEstimator(cal, 32, "paper", fixation=(64.0, 48.0))
        return [cal.K, [est.update(f, 0.1 * (i + 1)) for i, f in enumerate(fx.get("frames")[:2])]]
    # gyro CSV
    rows = ["t_s,wx_rad_s,wy_rad_s,wz_rad_s"] + [f"{0.05 * j},0.01,0.0,0.0" for j in range(6)]
    k = int(rng.integers(6))
    if k == 0:
        rows[2] = "1e300,0,0,0"
    elif k == 1:
        rows[3] = "0.1,nan,0,0"
    elif k == 2:
        rows = rows[:1]
    elif k == 3:
        rows[1] = "0," + "9" * 400 + ",0,0"
    elif k == 4:
        rows.append("0.5,1,2")
    p = fx.tmp / f"gyro-{int(rng.integers(1 << 30))}.csv"
    p.write_text("\n".join(rows) + "\n")
    log.append(f"GyroSeries.from_csv({rows[:3]!r} ...)")
    from looming.video import GyroSeries

    g = GyroSeries.from_csv(p)
    return [g.at(0.1), g.span_s, g.shifted(0.01)(0.1)]


def _config_use(obj: Any, qual: str, fx: _Fixtures, log: list[str]) -> list[Any]:
    """Use an accepted config the way its consumer does (a cheap run): a bad value must be refused at
    construction or be harmless here."""
    name = qual.split(":")[1]
    frames = fx.get("frames")
    if name == "TrackerConfig":
        from looming.video import VideoLoomingEstimator

        log.append("  -> VideoLoomingEstimator(cam, 32, 'paper', fixation=(64, 48), tracker=cfg) x 3 frames")
        est = VideoLoomingEstimator(fx.cam, 32, "paper", fixation=(64.0, 48.0), tracker=obj)
        return [est.update(f, 0.1 * (i + 1)) for i, f in enumerate(frames[:3])]
    if name in ("RobustConfig", "PaperConfig", "HornConfig", "FlowDivergenceConfig", "KeypointScaleConfig", "EccAffineConfig"):
        from looming.core.methods import method_class

        key = {"RobustConfig": "robust", "PaperConfig": "paper", "HornConfig": "horn", "FlowDivergenceConfig": "flow_divergence",
               "KeypointScaleConfig": "keypoint_scale", "EccAffineConfig": "ecc_affine"}[name]
        cls = method_class(key)
        cls_name = cls.__name__
        log.append(f"  -> {cls_name}(cam, 64, config=cfg) x 3 frames")
        m = cls(fx.cam, 64, config=obj)
        return [m.update(f, 0.1 * (i + 1), (64.0, 48.0), None) for i, f in enumerate(frames[:3])]
    if name == "PaperDensityConfig":
        from looming.paper import paper_density

        log.append("  -> paper_density(gray, cfg)")
        return [paper_density(fx.get("gray"), obj)]
    if name == "CameraEffects":
        from looming.synthetic import apply_effects

        log.append("  -> apply_effects(gray, cfg)")
        return [apply_effects(fx.get("gray"), obj, 0)]
    if name in ("WorldConfig",):
        from looming.sim import generate_world

        log.append("  -> generate_world(cfg)")
        return [generate_world(obj, 0)]
    if name in ("SimConfig", "VehicleConfig", "CameraConfig", "HeadConfig", "PerceptionConfig", "ControllerConfig"):
        import dataclasses

        from looming.sim.episode import ClosedLoop

        if name == "SimConfig":
            log.append("  -> ClosedLoop(cfg).step() x 2")
            sim_cfg = obj
        else:
            field_name = {"VehicleConfig": "vehicle", "CameraConfig": "camera", "HeadConfig": "head", "PerceptionConfig": "perception",
                          "ControllerConfig": "controller"}[name]
            log.append(f"  -> ClosedLoop(SimConfig({field_name}=cfg)).step() x 2")
            sim_cfg = dataclasses.replace(fx.get("sim_config"), **{field_name: obj})
        loop = ClosedLoop(sim_cfg, seed=0)
        try:
            loop.step()
            loop.step()
            return [loop.t_s]
        finally:
            loop.close()
    if name == "HandheldRealParams":
        from looming.synthetic import HandheldRealScene

        log.append("  -> HandheldRealScene(cfg).frames() x 1")
        if obj.camera.width * obj.camera.height > 200_000 or obj.n_frames > 200:
            return []  # a big but valid clip: its cost is the user's choice
        sc = HandheldRealScene(obj)
        return [next(iter(sc.frames()))]
    return []


CONFIG_NAMES = ("TrackerConfig", "RobustConfig", "PaperConfig", "PaperDensityConfig", "HornConfig", "FlowDivergenceConfig", "KeypointScaleConfig",
                "EccAffineConfig", "CameraEffects", "WorldConfig", "SimConfig", "VehicleConfig", "CameraConfig", "HeadConfig", "PerceptionConfig",
                "ControllerConfig", "HandheldRealParams", "ConditionParams", "ParallelConfig", "FilterConfig")


def run_public_case(seed: int, names: list[str] | None = None) -> tuple[str, str, str, list[str]]:
    """One hostile call of a public name (``names[seed % len(names)]``) and its follow-ups: ``(name, outcome,
    detail, the calls made)``.  ``outcome`` is one of :data:`PUBLIC_OUTCOMES`; ``detail`` the exception's type
    and first line, or where a non-finite value was."""
    import os
    import warnings

    names = names or public_names()
    qual = names[seed % len(names)]
    rng = np.random.default_rng(seed)
    fx = fixtures()
    log: list[str] = []
    from looming.core import methods as _methods

    registered = dict(_methods._REGISTERED)  # register_method's registry: restored after the call (no method "nope" left behind)
    cwd = os.getcwd()
    os.chdir(fx.tmp)  # a hostile path ("-1", "nan", ":") is relative: it lands in the fuzzer's folder, not the repository
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if qual.startswith("format:"):
                results = _format_case(qual, fx, rng, log)
            else:
                obj = _resolve(qual)
                res = _call_with(obj, qual, fx, rng, log)
                results = [res]
                if isinstance(obj, type) and type(res) is obj or (isinstance(obj, type) and isinstance(res, obj)):
                    if qual.split(":")[1] in CONFIG_NAMES:
                        results += _config_use(res, qual, fx, log)
                    else:
                        results += _followups(res, qual, fx, rng, log)
                elif hasattr(res, "__next__"):
                    results += [next(res, None)]
        for r in results:
            d = check_public_result(r)
            if d:
                return qual, "non_finite", d, log
        return qual, "ok", "", log
    except LoomingError as exc:
        msg = str(exc)
        if msg and "\n" not in msg:
            return qual, "looming_error", "", log
        return qual, "other_error", f"LoomingError of {msg.count(chr(10)) + 1} lines: {msg[:200]!r}", log
    except RecursionError:
        return qual, "other_error", "RecursionError", log
    except OSError as exc:  # the file system's answer on a path (no such folder, permission, name too long): not an argument defect
        msg = str(exc)
        if "\n" not in msg and not isinstance(exc, (ConnectionError,)):
            return qual, "os_error", "", log
        return qual, "other_error", f"{type(exc).__name__}: {msg[:200]}", log
    except Exception as exc:  # noqa: BLE001 - the point: anything else is a defect
        if RAISE:
            raise
        first = (str(exc).strip().splitlines() or [""])[0][:200]
        return qual, "other_error", f"{type(exc).__name__}: {first}", log
    finally:
        os.chdir(cwd)
        _methods._REGISTERED.clear()
        _methods._REGISTERED.update(registered)
