"""The paper's section 4 suite: textures x {slant 0, 30, 45, a rotating tilted surface} x methods."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Iterable, Sequence

from ..core.results import json_safe
from ..synthetic.scenes import ApproachScene
from .approach import ApproachResult, run_approach

__all__ = ["SuiteRow", "suite_cases", "run_suite"]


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
        return json_safe(asdict(self))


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
