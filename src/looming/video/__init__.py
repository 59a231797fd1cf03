"""Looming from ordinary video: sources, tracking, virtual fixation, the video estimator, writers.

* :mod:`.sources`: video files, image folders or globs, cameras (:func:`open_source`);
* :mod:`.tracking`: following a surface point, re-acquiring it after a loss;
* :mod:`.virtual`: the ``K R K^-1`` rotation that fixates it in software;
* :mod:`.estimator`: :class:`VideoLoomingEstimator`, the three strung together
  around any looming method;
* :mod:`.records`, :mod:`.writers`, :mod:`.plots`, :mod:`.pipeline`: what
  ``looming estimate`` writes, and the loop that writes it frame by frame.

Nothing here imports the command line; matplotlib only when a plot is drawn.
"""

from .estimator import VideoLoomingEstimator
from .pipeline import process_stream, window_quad
from .records import CSV_FIELDS, frame_record, result_document, summarize_records
from .sources import (
    IMAGE_SUFFIXES,
    CameraSource,
    Frame,
    ImageSequenceSource,
    VideoFileSource,
    open_source,
)
from .tracking import (
    FixationTracker,
    TrackerConfig,
    TrackStep,
    choose_fixation,
    normalise_brightness,
    reacquire_fixation,
    track_fixation,
)
from .virtual import (
    virtual_fixation_frame,
    virtual_fixation_homography,
    virtual_window_inside,
)
from .writers import (
    CsvFrameWriter,
    OverlayWriter,
    display_bgr,
    draw_overlay,
    write_result_json,
)

__all__ = [
    "VideoLoomingEstimator",
    "process_stream",
    "window_quad",
    "CSV_FIELDS",
    "frame_record",
    "result_document",
    "summarize_records",
    "IMAGE_SUFFIXES",
    "CameraSource",
    "Frame",
    "ImageSequenceSource",
    "VideoFileSource",
    "open_source",
    "FixationTracker",
    "TrackerConfig",
    "TrackStep",
    "choose_fixation",
    "normalise_brightness",
    "reacquire_fixation",
    "track_fixation",
    "virtual_fixation_frame",
    "virtual_fixation_homography",
    "virtual_window_inside",
    "CsvFrameWriter",
    "OverlayWriter",
    "display_bgr",
    "draw_overlay",
    "write_result_json",
]
