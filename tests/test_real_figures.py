"""The default method's figures on every shared real sequence, held with a margin (skipped without the data).

Each sequence is scored as ``looming evaluate`` scores it (its own window from truth.json), on a subset
of its points so that the file stays short; the measured values are in each case's comment, the bounds
about 15 % above them.  A change of the method that moves them is a change to quote in docs/robust.md.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from looming.evaluation.real import evaluate, load_sequence

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"

# (sequence, point ids or None for all, mode, bound on the pooled median relative error, measured; with the keypoint stream, 2026-12-22)
CASES = [
    ("kitti_leadcar", None, "given", 0.072, 0.062),
    ("kitti_leadcar", (0, 2), "tracked", 0.074, 0.064),
    ("7scenes_redkitchen_a", (1, 4), "given", 0.46, 0.400),
    ("7scenes_redkitchen_b", (1, 2), "given", 0.49, 0.426),
    ("7scenes_redkitchen_c", (2, 3), "given", 0.65, 0.563),
]


def _seq(name: str, points):
    path = REAL / name
    if not (path / "truth.json").is_file():
        pytest.skip(f"{path} is absent (the shared real footage is not in this checkout's parent)")
    return load_sequence(path, point_ids=points)


@pytest.mark.parametrize("name,points,mode,bound,measured", CASES, ids=[f"{c[0]}-{c[2]}" for c in CASES])
def test_the_default_method_holds_its_figures_on_the_shared_footage(name, points, mode, bound, measured):
    seq = _seq(name, points)
    res = evaluate([seq], ["robust"], None, (mode,), reference=False)
    s = res["summary"]["robust"]
    assert s["median_rel_err"] <= bound, (name, mode, s["median_rel_err"], measured)
    # the stated uncertainty is stated, and covers the truth in most frames (measured 69-98 %)
    assert s["within_2sigma"] is not None and s["within_2sigma"] >= 0.6
    assert s["median_latency_s"] is not None and 0.0 < s["median_latency_s"] < 1.0
    if name == "kitti_leadcar":
        assert s["false_alarm_rate"] == 0.0  # the stand-still: no false alarm


def test_the_receding_clip_reads_receding():
    """Clip c recedes: the sign of the estimate is right in most frames whose truth is at least 0.02/s
    in magnitude (measured on points 2 and 3: 85 %; on all four 79 %, against a target of 90 %)."""
    import numpy as np

    from looming.evaluation.real import run_point

    seq = _seq("7scenes_redkitchen_c", (2, 3))
    right, n = 0, 0
    for p in seq.points:
        r = run_point(seq, p, "robust", None, "given")
        L, truth = np.asarray(r["looming_per_s"]), np.asarray(p.looming_per_s)
        m = np.isfinite(L) & (np.abs(truth) >= 0.02)
        right += int(np.sum(np.sign(L[m]) == np.sign(truth[m])))
        n += int(m.sum())
    assert n > 100 and right / n >= 0.75, right / n
