"""Writers of ``looming estimate``: a CSV flushed per frame, the JSON document (atomic), the overlay video.

:class:`CsvFrameWriter` writes and flushes one row per frame, so an
interrupted run leaves a complete CSV of the frames done;
:func:`write_result_json` writes the whole document atomically (at the end or
on error); :class:`OverlayWriter` draws the window, the fixation point, the
looming and the time to contact on each frame of an MP4.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..core.io import atomic_write_json, writable_path
from ..core.results import LoomingError, LoomingEstimate
from .records import CSV_FIELDS, result_document
from .sources import quiet_opencv

__all__ = ["CsvFrameWriter", "write_result_json", "OverlayWriter", "display_bgr", "draw_overlay"]


class CsvFrameWriter:
    """One CSV row per frame, flushed at once (columns :data:`CSV_FIELDS`)."""

    def __init__(self, path: str | os.PathLike) -> None:
        p = writable_path(path, "CSV")
        try:
            self._fh = open(p, "w", newline="")
        except OSError as exc:
            raise LoomingError(f"cannot write CSV {p}: {exc.strerror}") from None
        self._w = csv.writer(self._fh)
        self._w.writerow(CSV_FIELDS)
        self._fh.flush()

    def write(self, rec: dict[str, Any]) -> None:
        fx = rec["fixation_xy"] or (None, None)
        row = {**rec, "fixation_x": fx[0], "fixation_y": fx[1]}
        self._w.writerow(["" if row[k] is None else row[k] for k in CSV_FIELDS])
        self._fh.flush()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


def write_result_json(path: str | os.PathLike, records: list[dict[str, Any]], meta: dict[str, Any] | None = None) -> Path:
    """Write ``{"frames": [...], "summary": {...}}`` atomically (a temporary file renamed onto ``path``)."""
    return atomic_write_json(path, result_document(records, meta))



def display_bgr(image: np.ndarray) -> np.ndarray:
    """An 8-bit BGR picture of a source frame (grey, RGB(A); uint8, uint16 or float 0..1)."""
    a = np.asarray(image)
    if a.dtype == np.uint16:
        a = (a >> 8).astype(np.uint8)
    elif a.dtype != np.uint8:
        a = np.clip(np.nan_to_num(a.astype(np.float32)) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    if a.ndim == 2:
        return cv2.cvtColor(a, cv2.COLOR_GRAY2BGR)
    if a.shape[2] == 4:
        return cv2.cvtColor(a, cv2.COLOR_RGBA2BGR)
    return cv2.cvtColor(a, cv2.COLOR_RGB2BGR)


def _fmt_ttc(ttc_s: float) -> str:
    return f"{ttc_s:.1f} s" if math.isfinite(ttc_s) else "--"


def draw_overlay(bgr: np.ndarray, estimate: LoomingEstimate, window_quad: np.ndarray | None) -> np.ndarray:
    """Draw the window (a 4 x 2 quadrilateral in the frame), the fixation point, looming and TTC."""
    out = bgr.copy()
    h, w = out.shape[:2]
    k = max(1.0, w / 640.0)
    green, red, white = (60, 220, 60), (60, 60, 230), (255, 255, 255)
    colour = green if estimate.valid else red
    if window_quad is not None:
        cv2.polylines(out, [np.round(window_quad).astype(np.int32).reshape(-1, 1, 2)], True, colour, max(1, int(k)), cv2.LINE_AA)
    fx = estimate.extras.get("fixation_xy")
    if fx is not None:
        c = (int(round(fx[0])), int(round(fx[1])))
        cv2.drawMarker(out, c, colour, cv2.MARKER_CROSS, int(18 * k), max(1, int(2 * k)), cv2.LINE_AA)
    if estimate.valid:
        lines = [f"looming {estimate.looming_per_s:+.4f} /s", f"time to contact {_fmt_ttc(estimate.ttc_s)}"]
    else:
        lines = [f"invalid: {estimate.reason[:60]}"]
    lines.insert(0, f"t = {estimate.t_s:.2f} s")
    scale, thick = 0.5 * k, max(1, int(k))
    widths = [cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)[0][0] for t in lines]
    x1, y1 = min(w, int(16 * k + max(widths))), min(h, int((12 + 20 * len(lines)) * k))
    out[:y1, :x1] = (0.35 * out[:y1, :x1]).astype(np.uint8)  # a dark panel under the text
    for i, text in enumerate(lines):
        org = (int(8 * k), int((22 + 20 * i) * k))
        cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, white if i == 0 else colour, thick, cv2.LINE_AA)
    return out


class OverlayWriter:
    """MP4 (``mp4v``) of the frames with :func:`draw_overlay` drawn on each."""

    def __init__(self, path: str | os.PathLike, fps: float, width: int, height: int) -> None:
        p = writable_path(path, "overlay video")
        quiet_opencv()
        self._vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (int(width), int(height)))
        if not self._vw.isOpened():
            raise LoomingError(f"cannot write overlay video {p} (use a .mp4 path)")
        self.path = p

    def write(self, bgr: np.ndarray) -> None:
        self._vw.write(bgr)

    def close(self) -> None:
        if self._vw is not None:
            self._vw.release()
            self._vw = None


