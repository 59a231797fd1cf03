"""Run an estimator causally over a rendered approach and compare with ground truth.

Each estimate uses only the frames up to its own.  ``rel_err = |est - true| /
|true|`` over the valid frames; the slant error over the valid frames whose
slant was measured.  Following the paper's protocol (section 4), the slant
rate comes from the "encoder" (the scene's true ``d(theta)/dt``) unless
``slant_rate="image"``: the paper's translation-only runs take
``d(theta)/dt = 0`` and its rotating run takes it from an encoder.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Iterable, Sequence

import numpy as np

from ..estimator import LoomingEstimator
from ..methods import parse_method_spec
from ..types import LoomingError
from .scenes import ApproachScene

__all__ = ["ApproachResult", "SuiteRow", "run_approach", "run_suite", "suite_cases", "summarize"]

SLANT_RATE_SOURCES = ("external", "image")


@dataclass(frozen=True)
class ApproachResult:
    """Frames and summary of one approach, as the JSON of ``looming experiment approach``."""

    texture: str
    slant_deg: float
    rotation_deg_per_step: float
    method: str
    frames: list[dict[str, Any]]
    summary: dict[str, float]
    densities: list[float] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("densities")
        return d


@dataclass(frozen=True)
class SuiteRow:
    texture: str
    slant_deg: float
    rotation_deg_per_step: float
    method: str
    median_rel_err: float | None
    p90_rel_err: float | None
    slant_mae_deg: float | None
    valid_fraction: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _nan_to_none(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def summarize(frames: Sequence[dict[str, Any]]) -> dict[str, float | None]:
    """``median_rel_err``, ``p90_rel_err``, ``slant_mae_deg``, ``valid_fraction`` of scored frames."""
    valid = [f for f in frames if f["valid"]]
    rel = np.array([abs(f["looming_est"] - f["looming_true"]) / abs(f["looming_true"]) for f in valid if f["looming_true"]])
    sl = np.array([abs(f["slant_est_deg"] - f["slant_true_deg"]) for f in valid if f["slant_est_deg"] is not None])
    return {
        "median_rel_err": _nan_to_none(float(np.median(rel))) if rel.size else None,
        "p90_rel_err": _nan_to_none(float(np.percentile(rel, 90))) if rel.size else None,
        "slant_mae_deg": _nan_to_none(float(np.mean(sl))) if sl.size else None,
        "valid_fraction": float(len(valid) / len(frames)) if frames else 0.0,
    }


def run_approach(
    scene: ApproachScene,
    method: str = "paper",
    slant_rate: str = "external",
    progress: Any = None,
    **options: Any,
) -> ApproachResult:
    """Render ``scene`` frame by frame and run ``method`` over it causally.

    Parameters
    ----------
    scene : ApproachScene
    method : str
        Any name of :func:`looming.methods.available_methods`, optionally with
        options: ``"robust:blur_sigma_px=1.5"`` (the label kept in the result).
    slant_rate : {"external", "image"}
        Where ``d(theta)/dt`` comes from: the scene's encoder (the paper's
        protocol) or the image.
    progress : callable, optional
        Called with the frame index after each frame.
    **options
        Passed to the method.
    """
    if slant_rate not in SLANT_RATE_SOURCES:
        raise LoomingError(f"slant rate source must be one of {SLANT_RATE_SOURCES}, got {slant_rate!r}")
    name, spec_options = parse_method_spec(method)
    est = LoomingEstimator(scene.camera, scene.window_px, method=name, **{**spec_options, **options})
    frames: list[dict[str, Any]] = []
    densities: list[float] = []
    for fr in scene.frames():
        rate = fr.slant_rate_rad_s if slant_rate == "external" else None
        e = est.update(fr.image, fr.t_s, slant_rate_rad_s=rate)
        frames.append(
            {
                "range_mm": fr.range_mm,
                "looming_true": fr.looming_true_per_s,
                "looming_est": float(e.looming_per_s) if e.valid else None,
                "slant_true_deg": math.degrees(fr.slant_rad),
                "slant_est_deg": math.degrees(e.slant_rad) if math.isfinite(e.slant_rad) else None,
                "valid": bool(e.valid),
                "reason": e.reason,
            }
        )
        densities.append(float(e.density))
        if progress is not None:
            progress(fr.index)
    name = scene.texture.name if hasattr(scene.texture, "name") else str(scene.texture)
    return ApproachResult(
        texture=name, slant_deg=float(scene.slant_deg), rotation_deg_per_step=float(scene.rotation_deg_per_step),
        method=method, frames=frames, summary=summarize(frames), densities=densities,
    )


def suite_cases() -> list[tuple[float, float]]:
    """The paper's cases: ``(slant_deg, rotation_deg_per_step)``.

    Slants 0, 30 and 45 under translation (figs. 9-13), and a surface tilted
    30 degrees turning 1 degree per step toward fronto-parallel while the camera
    translates (fig. 14), its slant rate from the "encoder".
    """
    return [(0.0, 0.0), (30.0, 0.0), (45.0, 0.0), (30.0, -1.0)]


def run_suite(
    textures: Iterable[str],
    methods: Iterable[str],
    cases: Sequence[tuple[float, float]] | None = None,
    window_px: int = 200,
    progress: Any = None,
    keep_results: bool = False,
    **scene_kw: Any,
) -> tuple[list[SuiteRow], list[ApproachResult]]:
    """Run the matrix textures x cases x methods; each sequence is rendered once per case
    and fed to every method.  Returns the rows (and the full results when ``keep_results``)."""
    cases = list(cases or suite_cases())
    methods = list(methods)
    rows: list[SuiteRow] = []
    results: list[ApproachResult] = []
    for tex in textures:
        for slant, rot in cases:
            scene = ApproachScene(texture=tex, slant_deg=slant, rotation_deg_per_step=rot, window_px=window_px, **scene_kw)
            rendered = scene.rendered()  # render once, feed every method
            for m in methods:
                res = run_approach(rendered, m)  # type: ignore[arg-type]
                rows.append(SuiteRow(res.texture, slant, rot, m, **res.summary))  # type: ignore[arg-type]
                if keep_results:
                    results.append(res)
                if progress is not None:
                    progress(rows[-1])
    return rows, results
