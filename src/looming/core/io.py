"""Atomic output: a failed run never leaves a half-written file."""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

from .results import LoomingError, json_safe

__all__ = ["atomic_path", "atomic_write_text", "atomic_write_json", "ensure_dir", "writable_dir", "writable_path"]


def writable_path(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path, its folder created; a LoomingError naming ``what`` when it cannot be written."""
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LoomingError(f"cannot write {what} {p}: {exc.strerror or exc}") from None
    if p.is_dir() or not os.access(p.parent, os.W_OK):
        raise LoomingError(f"cannot write {what} {p}: not a writable file path")
    return p


def writable_dir(path: str | os.PathLike, what: str = "output folder") -> Path:
    """``path`` created if need be and checked writable, before any work: a LoomingError otherwise."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise LoomingError(f"{what} {p} is a file, not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LoomingError(f"cannot create {what} {p}: {exc.strerror or exc}") from None
    if not os.access(p, os.W_OK):
        raise LoomingError(f"cannot write into {what} {p}")
    return p


def ensure_dir(path: str | os.PathLike) -> Path:
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"cannot create output folder {p}: {exc.strerror}") from None
    return p


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed onto ``path``."""
    target = Path(path)
    ensure_dir(target.parent if str(target.parent) else ".")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=target.suffix, dir=target.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file an ordinary file's mode
    try:
        yield Path(tmp)
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def atomic_write_json(path: str | os.PathLike, obj: Any) -> Path:
    return atomic_write_text(path, json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n")
