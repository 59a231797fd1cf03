"""Units of work for tests/test_parallel.py, in a module of their own so that the worker
processes that import them do not import pytest."""

from __future__ import annotations

from pathlib import Path

from looming import LoomingError


def square(x: int) -> int:
    return x * x


def flaky(arg: tuple[str, int]) -> int:
    """Fails the first time it sees each value (a marker file says it has), then squares it."""
    folder, x = arg
    marker = Path(folder) / f"seen{x}"
    if x % 2 == 1 and not marker.exists():
        marker.write_text("1")
        raise RuntimeError(f"transient failure on {x}")
    return x * x


def always_fails(x: int) -> int:
    raise RuntimeError(f"broken unit {x}")


def bad_input(x: int) -> int:
    raise LoomingError(f"unit {x} has bad input")
