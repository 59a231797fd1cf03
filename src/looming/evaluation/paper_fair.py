"""The paper's method under the conditions its authors had (issue 14): its camera, an experimenter's
threshold, both readings of its count, on its own textures; and the targets.

The matrix: cameras (:mod:`looming.synthetic.cameras`: ``sharp``, today's;
``paper``, blur, noise and 8 bits) x the paper's textures x its cases (slants
0/30/45 under translation, the rotating tilted surface with the encoder's
rate; :func:`looming.evaluation.suite.suite_cases`) x the variants of
:data:`FAIR_VARIANTS`, every variant fed the same rendered frames.  Beside each
reading, the best fixed threshold in hindsight (an upper bound that reads the
truth; :mod:`looming.evaluation.hindsight`).

Each variant is scored twice: per frame with the method's causal 3-point
moving average (``average=3``, what ``looming experiment suite --method
paper:...:average=3`` prints), and, from the raw estimates of the same frames,
with every three points averaged into one as the paper presents its results
(:func:`looming.evaluation.metrics.block_average_frames`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ..core.methods import parse_method_spec
from ..core.results import json_safe
from ..synthetic.cameras import camera_effects
from ..synthetic.render import CameraEffects
from ..synthetic.textures import brodatz_names
from .approach import ApproachResult
from .hindsight import HINDSIGHT_LABEL, fixed_threshold_spec
from .metrics import block_average_frames, summarize_approach_frames
from .suite import run_suite

__all__ = [
    "PAPER_TEXTURES",
    "STEEL_NET_ALTERNATIVE",
    "FAIR_VARIANTS",
    "HINDSIGHT_SPECS",
    "TARGET_MEDIAN",
    "FairRow",
    "fair_textures",
    "run_fair",
    "fair_targets",
    "density_exponent",
]

#: The paper's textures among the Brodatz plates: cane (fig. 12, Texture VI), plastic pellets (figs. 13-14,
#: Texture VII), and D34 (netting, a hexagonal wire mesh) for its steel net (fig. 11, Texture V; see docs/method.md).
PAPER_TEXTURES = ("D101", "D66", "D34")
#: The other metal mesh among the plates (woven aluminium wire), reported beside D34.
STEEL_NET_ALTERNATIVE = "D1"

#: label -> method spec.  ``as printed`` is ``method="paper"`` with its defaults (the project's default of the method).
FAIR_VARIANTS: dict[str, str] = {
    "as printed": "paper",
    "as printed, 3-pt": "paper:average=3",
    "components, percentile": "paper:threshold_rule=percentile:average=3",
    "components, Otsu": "paper:threshold_rule=otsu:average=3",
    "transitions, percentile": "paper:count=transitions:threshold_rule=percentile:average=3",
    "transitions, Otsu": "paper:count=transitions:threshold_rule=otsu:average=3",
}
#: The readings whose best fixed threshold in hindsight is reported (upper bounds).
HINDSIGHT_SPECS = {"components, hindsight": "paper:average=3", "transitions, hindsight": "paper:count=transitions:average=3"}
#: The issue's target: median relative error (3-point averaged) at most this at slants 0/30/45.
TARGET_MEDIAN = 0.30


def _raw_spec(spec: str) -> str:
    """The spec without its ``average=3``: the raw estimates that are block-averaged."""
    return ":".join(p for p in spec.split(":") if p != "average=3")


@dataclass(frozen=True)
class FairRow:
    """One camera x texture x case x variant.

    ``median_rel_err`` etc. are per frame (the variant's own averaging);
    ``block3_median_rel_err`` is the median over blocks of three raw estimates
    averaged into one (the paper's presentation; None for the hindsight rows,
    whose threshold was chosen on the per-frame median); ``density_exponent``
    the fitted exponent of the variant's regional density against range, and
    ``density_power`` the one its law predicts (2: primitives per area; 1:
    transitions per length; at slant 0 only).
    """

    camera: str
    texture: str
    slant_deg: float
    rotation_deg_per_step: float
    variant: str
    method: str
    median_rel_err: float | None
    p90_rel_err: float | None
    slant_mae_deg: float | None
    valid_fraction: float
    block3_median_rel_err: float | None
    density_exponent: float | None
    density_power: float

    def to_dict(self) -> dict[str, Any]:
        return json_safe(asdict(self))


def fair_textures() -> list[str]:
    """The paper's textures and the alternative steel net, those present (the plates are shared data)."""
    present = set(brodatz_names())
    return [t for t in (*PAPER_TEXTURES, STEEL_NET_ALTERNATIVE) if t in present]


def density_exponent(result: ApproachResult) -> float | None:
    """Least-squares exponent of the result's regional density against range (None with fewer than 3 points)."""
    r = np.array([f["range_mm"] for f in result.frames], dtype=float)
    d = np.array(result.densities, dtype=float)
    ok = np.isfinite(d) & (d > 0)
    if ok.sum() < 3:
        return None
    return float(np.polyfit(np.log(r[ok]), np.log(d[ok]), 1)[0])


def run_fair(
    textures: Sequence[Any],
    cameras: Sequence[str] | dict[str, CameraEffects | None] = ("sharp", "paper"),
    variants: dict[str, str] | None = None,
    hindsight: dict[str, str] | None = None,
    progress: Callable[[Any], None] | None = None,
    cases: Sequence[tuple[float, float]] | None = None,
    **scene_kw: Any,
) -> tuple[list[FairRow], list[tuple[str, str, ApproachResult]]]:
    """Run the matrix; returns the rows and ``(camera, variant label, result)`` of every approach.

    ``textures`` are names or :class:`looming.synthetic.textures.Texture` values;
    ``cameras`` names of :mod:`looming.synthetic.cameras` or ``{name: effects}``;
    ``cases`` default to the suite's; ``scene_kw`` go to every
    :class:`looming.synthetic.scenes.ApproachScene` (``end_mm=`` for a short
    run, ``seed=`` for another noise draw, ...).
    """
    variants = dict(FAIR_VARIANTS if variants is None else variants)
    hindsight = dict(HINDSIGHT_SPECS if hindsight is None else hindsight)
    raw = {lab: _raw_spec(spec) for lab, spec in variants.items()}
    specs = list(dict.fromkeys([*variants.values(), *raw.values()]))
    label_of = {spec: lab for lab, spec in variants.items()}
    rows: list[FairRow] = []
    kept: list[tuple[str, str, ApproachResult]] = []
    cams = dict(cameras) if isinstance(cameras, dict) else {c: camera_effects(c) for c in cameras}
    for cam, fx in cams.items():
        kw = {**scene_kw, **({"effects": fx} if fx is not None else {})}
        _, results = run_suite(textures, specs, cases=cases, hindsight=list(hindsight.values()), keep_results=True, progress=progress, **kw)
        by_key = {(r.texture, r.slant_deg, r.rotation_deg_per_step, r.method): r for r in results}
        for r in results:
            if r.method.endswith(HINDSIGHT_LABEL):
                base = r.method[: -len(HINDSIGHT_LABEL)].rstrip()
                t = parse_method_spec(base)[1]["threshold"]
                label, block = next(lab for lab, spec in hindsight.items() if fixed_threshold_spec(spec, t) == base), None
            elif r.method in label_of:
                label = label_of[r.method]
                raw_res = by_key[(r.texture, r.slant_deg, r.rotation_deg_per_step, raw[label])]
                block = summarize_approach_frames(block_average_frames(raw_res.frames, 3))["median_rel_err"]
            else:
                continue  # a raw run kept for the block averages only
            s = r.summary
            rows.append(FairRow(
                cam, r.texture, r.slant_deg, r.rotation_deg_per_step, label, r.method, s["median_rel_err"], s["p90_rel_err"],
                s["slant_mae_deg"], s["valid_fraction"], block,
                density_exponent(r) if (r.slant_deg == 0 and not r.rotation_deg_per_step) else None, r.density_power,
            ))
            kept.append((cam, label, r))
    return rows, kept


def fair_targets(rows: Sequence[FairRow], textures: Sequence[str] = PAPER_TEXTURES, camera: str = "paper") -> list[dict[str, Any]]:
    """The issue's target per experimenter's rule: with ``camera`` and that rule, the median relative error
    (3-point moving average, and blocks of three) at most 30 % on each texture at slants 0/30/45.

    One entry per rule variant (never the hindsight or as-printed rows): ``variant``, ``met`` (every
    texture and slant, moving average), ``met_block3`` (the same with blocks of three), and ``cells``
    ``{texture: {slant: median}}``.
    """
    out = []
    rules = [lab for lab in FAIR_VARIANTS if lab not in ("as printed", "as printed, 3-pt")]
    for lab in rules:
        cells: dict[str, dict[str, Any]] = {}
        met = met_b = True
        for tex in textures:
            cells[tex] = {}
            for slant in (0.0, 30.0, 45.0):
                rs = [r for r in rows if r.camera == camera and r.variant == lab and r.texture == tex and r.slant_deg == slant
                      and r.rotation_deg_per_step == 0]
                if not rs:
                    met = met_b = False
                    cells[tex][f"{slant:g}"] = None
                    continue
                r = rs[0]
                m, b = r.median_rel_err, r.block3_median_rel_err
                cells[tex][f"{slant:g}"] = {"median": m, "block3": b}
                met &= m is not None and m <= TARGET_MEDIAN
                met_b &= b is not None and b <= TARGET_MEDIAN
        out.append({"variant": lab, "spec": FAIR_VARIANTS[lab], "camera": camera, "met": met, "met_block3": met_b, "cells": cells})
    return out

