"""The loop that ``looming estimate`` runs: read, estimate and write one frame at a time."""

from __future__ import annotations

from typing import Any, Callable, Iterable

import cv2
import numpy as np

from ..core.results import LoomingEstimate
from .records import frame_record
from .sources import Frame
from .virtual import virtual_fixation_homography
from .writers import CsvFrameWriter, OverlayWriter, display_bgr, draw_overlay

__all__ = ["process_stream", "window_quad"]


def window_quad(estimator: Any, estimate: LoomingEstimate) -> np.ndarray | None:
    """The measuring window in the source frame: the square, or its preimage under the virtual rotation."""
    fx = estimate.extras.get("fixation_xy")
    if fx is None:
        return None
    cam, half = estimator.camera, estimator.window_px / 2.0
    if getattr(estimator, "virtual_fixation", False):
        cx, cy = cam.principal_point
        sq = np.array([[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half], [cx - half, cy + half]], dtype=np.float64)
        Hinv = np.linalg.inv(virtual_fixation_homography(cam, fx))
        return cv2.perspectiveTransform(sq.reshape(-1, 1, 2), Hinv).reshape(-1, 2)
    x, y = fx
    return np.array([[x - half, y - half], [x + half, y - half], [x + half, y + half], [x - half, y + half]])


def process_stream(
    frames: Iterable[Frame],
    estimator: Any,
    csv_writer: CsvFrameWriter | None = None,
    overlay: OverlayWriter | None = None,
    on_frame: Callable[[dict[str, Any]], None] | None = None,
    finish: Callable[[list[dict[str, Any]], BaseException | None], None] | None = None,
) -> list[dict[str, Any]]:
    """Read, estimate and write one frame at a time; returns the frame records.

    ``estimator`` is a :class:`looming.video.VideoLoomingEstimator` (or
    anything with ``update(image, t_s) -> LoomingEstimate``).  Each record is
    written to the CSV (and flushed) and each overlay frame to the MP4 as soon
    as it is made.  Whatever stops the loop (the end, an error, Ctrl-C),
    the writers are closed and ``finish(records, error)`` runs (it writes the
    JSON document) before the error propagates.
    """
    records: list[dict[str, Any]] = []
    error: BaseException | None = None
    try:
        for fr in frames:
            est = estimator.update(fr.image, fr.t_s)
            rec = frame_record(fr.index, est)
            records.append(rec)
            if csv_writer is not None:
                csv_writer.write(rec)
            if overlay is not None:
                overlay.write(draw_overlay(display_bgr(fr.image), est, window_quad(estimator, est)))
            if on_frame is not None:
                on_frame(rec)
    except BaseException as exc:  # noqa: BLE001 - re-raised after the writers are finished
        error = exc
        raise
    finally:
        if csv_writer is not None:
            csv_writer.close()
        if overlay is not None:
            overlay.close()
        if finish is not None:
            finish(records, error)
    return records


