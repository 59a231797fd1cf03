"""The figure of ``looming estimate --plot`` (matplotlib is imported only when it is drawn)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..core.io import writable_path
from ..core.results import LoomingError

__all__ = ["write_plot"]


def write_plot(path: str | os.PathLike, records: list[dict[str, Any]], title: str = "") -> Path:
    """Looming and time to contact against time (valid frames), as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([r["t_s"] for r in records if r["valid"] and r["looming_per_s"] is not None], dtype=float)
    L = np.array([r["looming_per_s"] for r in records if r["valid"] and r["looming_per_s"] is not None], dtype=float)
    ttc = np.where(L > 0, 1.0 / np.where(L > 0, L, 1.0), np.nan)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    a1.plot(t, L, ".-", lw=1)
    a1.axhline(0, color="0.6", lw=0.8)
    a1.set_ylabel("looming L (1/s)")
    a2.plot(t, ttc, ".-", lw=1, color="C1")
    a2.set_ylabel("time to contact 1/L (s)")
    a2.set_xlabel("time (s)")
    if np.any(np.isfinite(ttc)):
        a2.set_ylim(0, float(np.nanpercentile(ttc, 95)) * 1.2)
    if title:
        a1.set_title(title)
    fig.tight_layout()
    p = writable_path(path, "plot")
    try:
        fig.savefig(p, dpi=100)
    except OSError as exc:
        raise LoomingError(f"cannot write plot {p}: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return p


