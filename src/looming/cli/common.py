"""What the commands share: comma lists, method specs, progress bars on stderr."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Sequence

from ..core.results import LoomingError

__all__ = ["check_outputs", "split_list", "float_list", "check_methods", "stderr_console", "progress_bar"]


def split_list(value: str | None, what: str = "list") -> list[str]:
    """``"a, b,c"`` -> ``["a", "b", "c"]``; ``[]`` for None; LoomingError for a list with no item."""
    if value is None:
        return []
    items = [v.strip() for v in value.split(",") if v.strip()]
    if not items:
        raise LoomingError(f"{what} {value!r} names nothing")
    return items


def float_list(value: str | None, what: str) -> list[float] | None:
    """Comma-separated finite numbers, or None."""
    if value is None:
        return None
    out = []
    for s in split_list(value, what):
        try:
            v = float(s)
        except ValueError:
            raise LoomingError(f"{what} must be comma-separated numbers, got {value!r}") from None
        if v != v or v in (float("inf"), float("-inf")):
            raise LoomingError(f"{what} must be finite numbers, got {value!r}")
        out.append(v)
    return out


def check_methods(methods: list[str]) -> list[str]:
    """Check each method spec (``name`` or ``name:key=value:...``); LoomingError naming a bad one."""
    from ..core.methods import method_class, parse_method_spec

    for m in methods:
        method_class(parse_method_spec(m)[0])
    return methods


def stderr_console() -> Any:
    from rich.console import Console

    return Console(stderr=True)


def progress_bar(enabled: bool | None, total: int | None, label: str, transient: bool = False) -> Any:
    """A started rich progress bar on stderr with one task (only on a terminal unless asked for), or None.

    The task has a ``status`` field for a short text after the bar.
    """
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    prog = Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
        TextColumn("{task.fields[status]}"), console=stderr_console(), transient=transient,
    )
    prog.start()
    prog.add_task(label, total=total, status="")
    return prog


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return a.samefile(b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def check_outputs(inputs: Sequence[tuple[str, Any]], outputs: Sequence[tuple[str, Any]]) -> None:
    """LoomingError when an output path is one of the inputs (it would be overwritten while it
    is read) or two outputs are one file; ``(what, path)`` pairs, a ``None`` path is skipped."""
    ins = [(w, Path(p)) for w, p in inputs if p is not None and str(p) != "" and Path(p).is_file()]
    outs = [(w, Path(p)) for w, p in outputs if p is not None]
    for i, (wo, po) in enumerate(outs):
        for wi, pi in ins:
            if _same_file(po, pi):
                raise LoomingError(f"{wo} {po} is the {wi}; it would be overwritten while it is read: give another path")
        for wo2, po2 in outs[:i]:
            if _same_file(po, po2):
                raise LoomingError(f"{wo} and {wo2} are one file ({po}): give each its own path")
