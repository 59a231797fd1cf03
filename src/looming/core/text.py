"""Text on frames that always fits: lines wrapped at spaces, shortened with ``...``, never cut off.

The overlay of ``looming estimate`` and the simulator's camera video both
draw text on frames as small as 320 x 240.  :func:`fit_text_lines` lays
lines out within a width (OpenCV's Hershey font, measured with
``cv2.getTextSize``); :func:`draw_text_panel` draws them on a darkened panel.
"""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np

__all__ = ["FONT", "ELLIPSIS", "text_width_px", "fit_text_lines", "draw_text_panel", "line_height_px"]

FONT = cv2.FONT_HERSHEY_SIMPLEX
ELLIPSIS = "..."


def text_width_px(text: str, font_scale: float, thickness: int = 1) -> int:
    """Width in pixels of ``text`` drawn by ``cv2.putText`` with :data:`FONT`."""
    return int(cv2.getTextSize(text, FONT, font_scale, thickness)[0][0])


def line_height_px(font_scale: float, thickness: int = 1) -> int:
    """Distance between the baselines of two lines (the font's height plus its descent and a gap)."""
    (_, h), base = cv2.getTextSize("Ag", FONT, font_scale, thickness)
    return int(h + base + max(2, round(4 * font_scale)))


def _continued(text: str, max_width_px: int, font_scale: float, thickness: int) -> str:
    """The longest start of ``text`` that fits with ``...`` after it, marked so (``...`` alone when nothing else fits)."""
    lo, hi = 0, len(text)
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if text_width_px(text[:mid].rstrip() + ELLIPSIS, font_scale, thickness) <= max_width_px:
            lo = mid
        else:
            hi = mid - 1
    return text[:lo].rstrip() + ELLIPSIS


def _shorten(word: str, max_width_px: int, font_scale: float, thickness: int) -> str:
    """``word`` itself when it fits, else cut and marked with ``...``."""
    if text_width_px(word, font_scale, thickness) <= max_width_px:
        return word
    return _continued(word, max_width_px, font_scale, thickness)


def fit_text_lines(
    lines: Sequence[str], max_width_px: int, font_scale: float, thickness: int = 1, max_lines: int | None = None
) -> list[str]:
    """Lay ``lines`` out within ``max_width_px``: wrapped at spaces, shortened with ``...``.

    Each input line becomes one or more output lines, none wider than
    ``max_width_px`` when drawn with :data:`FONT` at ``font_scale``; a word
    wider than that on its own is cut and ends in ``...``.  With
    ``max_lines``, the output stops there and its last line ends in ``...``
    when text was left out.

    Parameters
    ----------
    lines : sequence of str
    max_width_px : int
        Room for the text in pixels (> 0).
    font_scale, thickness
        As for ``cv2.putText``.
    max_lines : int, optional
        Most lines returned (>= 1).

    Returns
    -------
    list of str
    """
    width = max(1, int(max_width_px))
    out: list[str] = []
    for line in lines:
        words = str(line).split()
        if not words:
            out.append("")
            continue
        cur = ""
        for w in words:
            trial = w if not cur else f"{cur} {w}"
            if text_width_px(trial, font_scale, thickness) <= width:
                cur = trial
                continue
            if cur:
                out.append(cur)
            cur = _shorten(w, width, font_scale, thickness)
        out.append(cur)
    if max_lines is not None and len(out) > max_lines:
        out = out[: max(1, int(max_lines))]
        if not out[-1].endswith(ELLIPSIS):
            out[-1] = _continued(out[-1], width, font_scale, thickness)
    return out


def draw_text_panel(
    img: np.ndarray,
    lines: Sequence[str],
    colours: Sequence[tuple[int, int, int]],
    origin_xy: tuple[int, int] = (0, 0),
    font_scale: float = 0.5,
    thickness: int = 1,
    max_width_px: int | None = None,
    max_lines: int | None = None,
    darken: float = 0.35,
) -> tuple[int, int, int, int]:
    """Draw ``lines`` (fitted by :func:`fit_text_lines`) on a darkened panel at ``origin_xy``, in place.

    ``colours[i]`` colours the lines that come from ``lines[i]`` (the last
    colour serves any further line).  The panel never leaves the image: the
    text is fitted to ``max_width_px`` (the room to the right edge by
    default) and to the lines that fit above the bottom edge.

    Returns
    -------
    (x0, y0, x1, y1) : the panel's rectangle in pixels.
    """
    h, w = img.shape[:2]
    x0, y0 = max(0, int(origin_xy[0])), max(0, int(origin_xy[1]))
    pad = max(4, int(round(6 * font_scale)))
    room = w - x0 - 2 * pad if max_width_px is None else min(int(max_width_px), w - x0 - 2 * pad)
    lh = line_height_px(font_scale, thickness)
    fit_rows = max(1, (h - y0 - 2 * pad) // lh)
    cap = fit_rows if max_lines is None else min(fit_rows, int(max_lines))
    laid: list[tuple[str, tuple[int, int, int]]] = []
    for i, line in enumerate(lines):
        colour = colours[min(i, len(colours) - 1)] if colours else (255, 255, 255)
        laid += [(t, colour) for t in fit_text_lines([line], room, font_scale, thickness)]
    if len(laid) > cap:
        laid = laid[:cap]
        t, c = laid[-1]
        if not t.endswith(ELLIPSIS):
            laid[-1] = (_continued(t, room, font_scale, thickness), c)
    if not laid:
        return (x0, y0, x0, y0)
    text_w = max(text_width_px(t, font_scale, thickness) for t, _ in laid)
    x1, y1 = min(w, x0 + text_w + 2 * pad), min(h, y0 + len(laid) * lh + 2 * pad)
    if darken < 1.0:
        img[y0:y1, x0:x1] = (darken * img[y0:y1, x0:x1]).astype(img.dtype)
    (_, th), _ = cv2.getTextSize("Ag", FONT, font_scale, thickness)
    for i, (t, colour) in enumerate(laid):
        cv2.putText(img, t, (x0 + pad, y0 + pad + th + i * lh), FONT, font_scale, colour, thickness, cv2.LINE_AA)
    return (x0, y0, x1, y1)
