"""Writers of ``looming estimate``: a CSV flushed per frame, JSON lines, the JSON document (atomic), the overlay video.

Every per-frame writer is a :class:`RecordSink`: ``write(record)`` and
``close()``, so that other sinks (a message bus, a log file format) plug
into :func:`looming.video.process_stream` the same way.

:class:`CsvFrameWriter` writes and flushes one row per frame, so an
interrupted run leaves a complete CSV of the frames done;
:class:`JsonlWriter` writes one JSON object per line per frame to a stream
(stdout: a robot reads it live), flushed;
:func:`write_result_json` writes the whole document atomically (at the end or
on error); :class:`OverlayWriter` writes the frames :func:`draw_overlay`
draws: each point's window coloured by time to contact, the grid's heat
map, warnings, and the primary point's looming and time to contact.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import IO, Any, Protocol, Sequence

import cv2
import numpy as np

from ..core.io import atomic_write_json, writable_path
from ..core.results import LoomingError, LoomingEstimate, json_safe
from ..core.text import draw_text_panel, fit_text_lines, line_height_px, text_width_px
from .records import POINT_CSV_FIELDS, csv_fields, result_document
from .sources import quiet_opencv

__all__ = ["RecordSink", "CsvFrameWriter", "JsonlWriter", "write_result_json", "OverlayWriter", "display_bgr", "draw_overlay",
           "ttc_colour_bgr"]


class RecordSink(Protocol):
    """What :func:`looming.video.process_stream` writes each frame's record to."""

    def write(self, rec: dict[str, Any]) -> None: ...

    def close(self) -> None: ...


class CsvFrameWriter:
    """One CSV row per frame, flushed at once (columns :func:`looming.video.records.csv_fields`).

    ``n_points`` map points get the columns ``p1_x ... p<n>_warning`` after
    the primary point's (empty where a point has no value).
    """

    def __init__(self, path: str | os.PathLike, n_points: int = 0) -> None:
        p = writable_path(path, "CSV")
        try:
            self._fh = open(p, "w", newline="")
        except OSError as exc:
            raise LoomingError(f"cannot write CSV {p}: {exc.strerror}") from None
        self.fields = csv_fields(n_points)
        self._w = csv.writer(self._fh)
        self._w.writerow(self.fields)
        self._fh.flush()

    def write(self, rec: dict[str, Any]) -> None:
        fx = rec["fixation_xy"] or (None, None)
        row = {**rec, "fixation_x": fx[0], "fixation_y": fx[1]}
        for p in rec.get("points") or []:
            pxy = p["fixation_xy"] or (None, None)
            vals = {"x": pxy[0], "y": pxy[1], **{f: p.get(f) for f in POINT_CSV_FIELDS if f not in ("x", "y")}}
            row.update({f"p{p['id']}_{f}": v for f, v in vals.items()})
        self._w.writerow(["" if row.get(k) is None else row[k] for k in self.fields])
        self._fh.flush()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


class JsonlWriter:
    """One JSON object per frame, one per line, flushed at once (``null`` for non-finite numbers).

    The stream (stdout by default in the command line) is flushed, not
    closed, by :meth:`close`.
    """

    def __init__(self, stream: IO[str]) -> None:
        self._fh = stream

    def write(self, rec: dict[str, Any]) -> None:
        self._fh.write(json.dumps(json_safe(rec), allow_nan=False, separators=(",", ":")) + "\n")
        self._fh.flush()

    def close(self) -> None:
        try:
            self._fh.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more to say
            pass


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


def _fmt_ttc(ttc_s: float, unit: str = "s") -> str:
    """A time to contact for the overlay: ``--`` when there is none, ``>100 s`` when far off."""
    u = "s" if unit == "s" else "frames"
    if not math.isfinite(ttc_s):
        return "--"
    if ttc_s >= 100.0:
        return f">100 {u}"
    return f"{ttc_s:.1f} {u}" if unit == "s" else f"{ttc_s:.0f} {u}"


#: the colour scale of time to contact: (ttc_s, BGR) stops, log-interpolated; red is near
_TTC_STOPS = ((1.0, (40, 40, 230)), (3.0, (30, 140, 250)), (10.0, (40, 220, 230)), (30.0, (70, 200, 70)))
_INVALID = (150, 150, 150)
_RECEDING = (200, 160, 60)


def ttc_colour_bgr(ttc_s: float, valid: bool = True, scale_s: float = 1.0) -> tuple[int, int, int]:
    """The overlay's colour of a time to contact: red under 1 s, orange at 3, yellow at 10, green from 30
    (times ``scale_s``: the warning threshold over 3 when one is set); blue receding, grey invalid."""
    if not valid:
        return _INVALID
    if not math.isfinite(ttc_s) or ttc_s <= 0:
        return _RECEDING
    t = ttc_s / scale_s
    if t <= _TTC_STOPS[0][0]:
        return _TTC_STOPS[0][1]
    for (t0, c0), (t1, c1) in zip(_TTC_STOPS, _TTC_STOPS[1:]):
        if t <= t1:
            a = math.log(t / t0) / math.log(t1 / t0)
            return tuple(int(round(c0[i] + a * (c1[i] - c0[i]))) for i in range(3))  # type: ignore[return-value]
    return _TTC_STOPS[-1][1]


def _poly(quad: Any) -> np.ndarray:
    return np.round(np.asarray(quad, dtype=np.float64)).astype(np.int32).reshape(-1, 1, 2)


def _draw_point(out: np.ndarray, est: LoomingEstimate, quad: Any, colour: tuple[int, int, int], k: float, label: str | None) -> None:
    thick = max(1, int(round(k)))
    warn = bool(est.extras.get("warning"))
    if quad is not None:
        cv2.polylines(out, [_poly(quad)], True, (0, 0, 255) if warn else colour, 3 * thick if warn else thick, cv2.LINE_AA)
    fx = est.extras.get("fixation_xy")
    if fx is not None:
        c = (int(round(fx[0])), int(round(fx[1])))
        cv2.drawMarker(out, c, colour, cv2.MARKER_CROSS, int(12 * k), thick, cv2.LINE_AA)
        if label:
            scale = 0.4 * k
            text = fit_text_lines([label], out.shape[1] - 8, scale, max_lines=1)[0]
            x = min(max(4, c[0] + int(6 * k)), out.shape[1] - 4 - text_width_px(text, scale))
            y = min(max(int(14 * k), c[1] - int(6 * k)), out.shape[0] - 4)
            cv2.putText(out, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), thick + 2, cv2.LINE_AA)
            cv2.putText(out, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 255) if warn else colour, thick, cv2.LINE_AA)


def _heat_map(out: np.ndarray, points: Sequence[LoomingEstimate], grid: tuple[int, int], scale_s: float, alpha: float = 0.35) -> None:
    """Each grid cell tinted with the colour of its point's time to contact (grey where invalid)."""
    h, w = out.shape[:2]
    rows, cols = grid
    tint = out.copy()
    for p in points:
        cell = p.extras.get("cell")
        if cell is None:
            continue
        r, c = cell
        x0, x1 = int(round(c * w / cols)), int(round((c + 1) * w / cols))
        y0, y1 = int(round(r * h / rows)), int(round((r + 1) * h / rows))
        tint[y0:y1, x0:x1] = ttc_colour_bgr(p.ttc_s, p.valid, scale_s)
    cv2.addWeighted(tint, alpha, out, 1.0 - alpha, 0.0, dst=out)
    for c in range(1, cols):
        x = int(round(c * w / cols))
        cv2.line(out, (x, 0), (x, h - 1), (90, 90, 90), 1)
    for r in range(1, rows):
        y = int(round(r * h / rows))
        cv2.line(out, (0, y), (w - 1, y), (90, 90, 90), 1)


def _colour_bar(out: np.ndarray, k: float, scale_s: float, unit: str) -> None:
    """A small key of the colour scale at the bottom right."""
    h, w = out.shape[:2]
    fs = 0.35 * k
    ticks = [t * scale_s for t, _ in _TTC_STOPS]
    labels = [f"{t:.2g}" for t in ticks]
    lab_w = max(text_width_px(t, fs) for t in labels)
    bar_w = max(4 * lab_w + 8, int(120 * k))
    bar_w = min(bar_w, w - 16)
    bh = max(6, int(8 * k))
    lh = line_height_px(fs)
    x0, y1 = w - bar_w - 8, h - 8 - lh
    y0 = y1 - bh
    if x0 < 4 or y0 < 4:
        return
    lo, hi = math.log(ticks[0] / 2), math.log(ticks[-1] * 1.5)
    for i in range(bar_w):
        t = math.exp(lo + (hi - lo) * i / max(bar_w - 1, 1))
        out[y0:y1, x0 + i] = ttc_colour_bgr(t, True, scale_s)
    for t, text in zip(ticks, labels):
        x = x0 + int((math.log(t) - lo) / (hi - lo) * (bar_w - 1))
        tx = min(max(x - text_width_px(text, fs) // 2, 2), w - 2 - text_width_px(text, fs))
        cv2.putText(out, text, (tx, y1 + lh - 2), cv2.FONT_HERSHEY_SIMPLEX, fs, (255, 255, 255), 1, cv2.LINE_AA)
    name = f"time to contact ({'s' if unit == 's' else 'frames'})"
    name = fit_text_lines([name], bar_w, fs, max_lines=1)[0]
    cv2.putText(out, name, (x0, y0 - 4), cv2.FONT_HERSHEY_SIMPLEX, fs, (255, 255, 255), 1, cv2.LINE_AA)


def draw_overlay(
    bgr: np.ndarray,
    estimate: LoomingEstimate,
    window_quad: np.ndarray | None,
    points: Sequence[LoomingEstimate] = (),
    grid: tuple[int, int] | None = None,
    warn_ttc_s: float | None = None,
    time_unit: str = "s",
) -> np.ndarray:
    """Draw the windows, the fixation points, looming and time to contact on a frame.

    Each window (a quadrilateral, or a polygon with lens distortion, in the
    frame's pixels) is coloured by its point's time to contact
    (:func:`ttc_colour_bgr`); with a ``grid`` each cell is tinted so (a heat
    map of the looming map); a point in warning has a thick red window and
    the warnings are listed.  The primary point's looming and time to
    contact (or the reason it has none) are written in a panel whose text is
    wrapped and shortened to fit the frame, never cut off.
    """
    out = bgr.copy()
    h, w = out.shape[:2]
    k = max(1.0, w / 640.0)
    scale_s = (warn_ttc_s / 3.0) if warn_ttc_s else 1.0
    if grid is not None and points:
        _heat_map(out, points, grid, scale_s)
    for p in points:
        colour = ttc_colour_bgr(p.ttc_s, p.valid, scale_s)
        label = _fmt_ttc(p.ttc_s, time_unit) if p.valid and math.isfinite(p.ttc_s) else None
        _draw_point(out, p, p.extras.get("window_quad"), colour, k, label)
    green, red, white = (60, 220, 60), (60, 60, 230), (255, 255, 255)
    colour = (ttc_colour_bgr(estimate.ttc_s, True, scale_s) if points else green) if estimate.valid else red
    _draw_point(out, estimate, window_quad, colour, k, None)
    unit = "s" if time_unit == "s" else "frame"
    head = f"t = {estimate.t_s:.2f} s" if unit == "s" else f"frame {estimate.t_s:.0f}"
    if estimate.valid:
        per = "/s" if unit == "s" else "/frame"
        lines = [head, f"looming {estimate.looming_per_s:+.4f} {per}", f"time to contact {_fmt_ttc(estimate.ttc_s, time_unit)}"]
    else:
        lines = [head, f"invalid: {estimate.reason}"]
    colours = [white] + [colour] * (len(lines) - 1)
    seg = int(estimate.extras.get("segment", 0))
    if seg:
        lines.append(f"fixation segment {seg}")
        colours.append(white)
    warned = [p for p in (estimate, *points) if p.extras.get("warning")]
    if warned:
        soonest = min(warned, key=lambda p: p.ttc_s)
        lines.append(f"WARNING: time to contact {_fmt_ttc(soonest.ttc_s, time_unit)} ({len(warned)} point{'s' if len(warned) > 1 else ''})")
        colours.append((0, 0, 255))
    panel_w = min(w - int(8 * k), max(int(300 * k), w // 2))
    draw_text_panel(out, lines, colours, (0, 0), font_scale=0.5 * k, thickness=max(1, int(k)), max_width_px=panel_w, max_lines=6)
    if points:
        _colour_bar(out, k, scale_s, time_unit)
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


