"""Looming from ordinary video: sources, tracking, virtual fixation, the video estimator, writers.

* :mod:`.sources`: video files, image folders or globs, cameras (:func:`open_source`);
* :mod:`.tracking`: following a surface point, re-acquiring it after a loss;
* :mod:`.virtual`: the ``K R K^-1`` rotation that fixates it in software, and
  a gyro's reading carried into the virtual view (:func:`virtual_angular_velocity`);
* :mod:`.calibration`: OpenCV and ROS calibration files, lens distortion;
* :mod:`.context`, :mod:`.points`: one frame shared by every point; one
  tracked, measured and re-fixated point; time-to-contact alarms;
* :mod:`.estimator`: :class:`VideoLoomingEstimator`, the three strung together
  around any looming method, for one point or a looming map;
* :mod:`.truth`: measured ground truth of real sequences (``truth.json``);
* :mod:`.records`, :mod:`.writers`, :mod:`.plots`, :mod:`.pipeline`: what
  ``looming estimate`` writes, and the loop that writes it frame by frame.

Nothing here imports the command line; matplotlib only when a plot is drawn.
"""

from .calibration import CameraCalibration, load_calibration
from .context import FrameContext
from .estimator import GyroFeed, GyroSeries, TtcWarning, VideoFrameResult, VideoLoomingEstimator
from .pipeline import process_stream, window_quad
from .points import FixatedPoint, PointSettings, Region, TtcAlarm, choose_points, default_patch_px, default_window_px, ttc_below
from .records import CSV_FIELDS, csv_fields, frame_record, result_document, summarize_records, warning_events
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
    fixation_candidates,
    normalise_brightness,
    reacquire_fixation,
    texture_energy,
    track_fixation,
)
from .truth import TruthSequence, load_truth
from .virtual import (
    VirtualFixation,
    camera_rotation_from_gyro,
    default_crop_px,
    virtual_angular_velocity,
    virtual_fixation_frame,
    virtual_fixation_homography,
    virtual_window_inside,
)
from .writers import (
    CsvFrameWriter,
    JsonlWriter,
    OverlayWriter,
    RecordSink,
    display_bgr,
    draw_overlay,
    ttc_colour_bgr,
    write_result_json,
)

__all__ = [
    "CameraCalibration",
    "load_calibration",
    "FrameContext",
    "VideoLoomingEstimator",
    "VideoFrameResult",
    "TtcWarning",
    "GyroSeries",
    "GyroFeed",
    "FixatedPoint",
    "PointSettings",
    "Region",
    "TtcAlarm",
    "ttc_below",
    "choose_points",
    "default_patch_px",
    "default_window_px",
    "process_stream",
    "window_quad",
    "CSV_FIELDS",
    "csv_fields",
    "frame_record",
    "result_document",
    "summarize_records",
    "warning_events",
    "TruthSequence",
    "load_truth",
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
    "fixation_candidates",
    "texture_energy",
    "normalise_brightness",
    "reacquire_fixation",
    "track_fixation",
    "VirtualFixation",
    "default_crop_px",
    "virtual_fixation_frame",
    "virtual_fixation_homography",
    "virtual_window_inside",
    "virtual_angular_velocity",
    "camera_rotation_from_gyro",
    "CsvFrameWriter",
    "JsonlWriter",
    "RecordSink",
    "ttc_colour_bgr",
    "OverlayWriter",
    "display_bgr",
    "draw_overlay",
    "write_result_json",
]
