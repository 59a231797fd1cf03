"""Hostile calls of every public entry point and method (tests/fuzz_cases.py): each one returns a result
(a valid, finite estimate or an invalid one with a reason) or raises LoomingError in one line; nothing
else, no input changed, no caller's array kept: 150 calls that feed frames and 1,000 of the cheap entry points
(cameras, planes, every method's options as keywords and as ``name:key=value``) in make test, about 4 s;
benchmarks/fuzz.py runs 100,000."""

from __future__ import annotations

import warnings

import numpy as np
from fuzz_cases import describe_defect, run_case, run_cheap_case
from hypothesis import given, settings
from hypothesis import strategies as st


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_hostile_calls_end_in_a_result_or_one_looming_error(seed):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        kind, outcome = run_case(np.random.default_rng(seed))
    assert outcome in ("ok", "looming_error"), describe_defect(seed)


@settings(max_examples=1000, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_hostile_cameras_planes_and_method_options_end_in_a_value_or_one_looming_error(seed):
    kind, outcome = run_cheap_case(np.random.default_rng(seed))
    assert outcome in ("ok", "looming_error"), f"seed {seed} ({kind}): {outcome}"
