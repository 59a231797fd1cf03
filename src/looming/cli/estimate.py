"""``looming estimate SOURCE``: looming and time to contact from a video, image folder or camera.

Thin: it parses the options, opens the source (:mod:`looming.video`), builds
a :class:`looming.video.VideoLoomingEstimator`, and streams the frames
through :func:`looming.video.process_stream` into the writers asked for.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Optional

import typer

from ..core.results import LoomingError
from .common import check_methods, progress_bar

__all__ = ["register", "parse_fixation", "camera_for"]

DEFAULT_HFOV_DEG = 60.0


def parse_fixation(text: str) -> str | tuple[float, float]:
    """``"auto"`` or ``"X,Y"`` (pixels) -> ``"auto"`` or ``(x, y)``."""
    t = text.strip().lower()
    if t == "auto":
        return "auto"
    parts = [p.strip() for p in t.split(",")]
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise LoomingError(f"--fixation must be 'auto' or X,Y in pixels, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise LoomingError(f"--fixation must be finite, got {text!r}")
    return (x, y)


def camera_for(width: int, height: int, focal_px: float | None, hfov_deg: float | None) -> tuple[Any, str | None]:
    """The camera of a ``width x height`` source, and a warning when its focal length is a guess."""
    from ..core.geometry import Camera

    if focal_px is not None and hfov_deg is not None:
        raise LoomingError("give --focal-px or --hfov-deg, not both")
    if focal_px is not None:
        if not math.isfinite(focal_px) or focal_px <= 0:
            raise LoomingError(f"--focal-px must be positive, got {focal_px:g}")
        return Camera(width, height, float(focal_px)), None
    if hfov_deg is not None:
        if not math.isfinite(hfov_deg) or not 0 < hfov_deg < 180:
            raise LoomingError(f"--hfov-deg must be in (0, 180), got {hfov_deg:g}")
        return Camera.from_hfov(width, height, hfov_deg), None
    cam = Camera.from_hfov(width, height, DEFAULT_HFOV_DEG)
    return cam, (
        f"warning: no --focal-px or --hfov-deg given; assuming a {DEFAULT_HFOV_DEG:g} degree horizontal "
        f"field of view (focal {cam.focal_px:.0f} px); the virtual fixation is only as good as this guess"
    )


def estimate(
    source: str = typer.Argument(..., help="video file, folder or glob of images (sorted by name), or camera index"),
    fixation: str = typer.Option("auto", "--fixation", help="X,Y pixels in the first frame, or auto (most textured window near the centre)"),
    focal_px: Optional[float] = typer.Option(None, "--focal-px", help="focal length in pixels"),
    hfov_deg: Optional[float] = typer.Option(None, "--hfov-deg", help="horizontal field of view in degrees (instead of --focal-px)"),
    fps: Optional[float] = typer.Option(None, "--fps", help="frame rate of an image folder (default 1), or override a video's"),
    method: Optional[str] = typer.Option(None, "--method", help="looming method, with options as name:key=value (default: robust)"),
    window_px: int = typer.Option(200, "--window-px", help="side of the measuring window in pixels"),
    virtual: bool = typer.Option(True, "--virtual-fixation/--no-virtual-fixation", help="rotate the view so the tracked point is on the optical axis"),
    csv_path: Optional[Path] = typer.Option(None, "--csv", help="write one row per frame (flushed as it goes)"),
    as_json: bool = typer.Option(False, "--json", help="print the result as JSON on stdout"),
    json_out: Optional[Path] = typer.Option(None, "--json-out", help="write the JSON result to this file (atomically)"),
    overlay: Optional[Path] = typer.Option(None, "--overlay", help="write an MP4 with window, fixation, looming and time to contact drawn"),
    plot: Optional[Path] = typer.Option(None, "--plot", help="write a PNG of looming and time to contact against time"),
    max_frames: Optional[int] = typer.Option(None, "--max-frames", help="stop after this many frames"),
    progress: Optional[bool] = typer.Option(None, "--progress/--no-progress", help="progress bar on stderr (default: on a terminal)"),
) -> None:
    """Looming (1/time to contact) of a surface point tracked through a video, image folder or camera."""
    import itertools

    from ..core.io import writable_path
    from ..core.methods import DEFAULT_METHOD
    from ..video import (
        CsvFrameWriter,
        OverlayWriter,
        VideoLoomingEstimator,
        open_source,
        process_stream,
        result_document,
        summarize_records,
        write_result_json,
    )
    from ..video.plots import write_plot

    if max_frames is not None and max_frames < 1:
        raise LoomingError(f"--max-frames must be >= 1, got {max_frames}")
    fix = parse_fixation(fixation)
    for path, what in ((json_out, "JSON"), (plot, "plot")):
        if path is not None:
            writable_path(path, what)  # fail now, not after the whole video
    method = check_methods([method or DEFAULT_METHOD])[0]
    src = open_source(source, fps=fps)
    try:
        cam, warning = camera_for(src.width, src.height, focal_px, hfov_deg)
        est = VideoLoomingEstimator(cam, window_px, method, fixation=fix, virtual_fixation=virtual)
        if warning:
            typer.echo(warning, err=True)
        csv_w = CsvFrameWriter(csv_path) if csv_path is not None else None
        try:
            ov = OverlayWriter(overlay, src.fps or 30.0, cam.width, cam.height) if overlay is not None else None
        except BaseException:
            if csv_w is not None:
                csv_w.close()
            raise
    except BaseException:
        src.close()
        raise
    meta = {
        "source": src.description, "method": est.method_name, "focal_px": cam.focal_px, "window_px": window_px,
        "virtual_fixation": virtual, "fixation": fix if fix == "auto" else list(fix),
    }
    total = len(src) if hasattr(src, "__len__") and len(src) else None
    if max_frames is not None and total is not None:
        total = min(total, max_frames)
    bar = progress_bar(progress, total, "looming")

    def on_frame(rec: dict[str, Any]) -> None:
        if bar is not None:
            L = rec["looming_per_s"]
            bar.update(bar.task_ids[0], advance=1, status=f"L = {L:+.4f} /s" if L is not None else rec["reason"][:40])

    n_done = [0]

    def finish(records: list[dict[str, Any]], error: BaseException | None) -> None:
        n_done[0] = len(records)
        if bar is not None:
            bar.stop()
        done = {**meta, "complete": error is None}
        if error is not None:
            done["error"] = "interrupted" if isinstance(error, KeyboardInterrupt) else str(error)
        if json_out is not None:
            write_result_json(json_out, records, done)
        if plot is not None and records:
            write_plot(plot, records, title=f"{Path(str(source)).name} ({est.method_name})")
        if as_json:
            typer.echo(json.dumps(result_document(records, done), indent=2))

    frames = src if max_frames is None else itertools.islice(src, max_frames)
    try:
        records = process_stream(frames, est, csv_w, ov, on_frame=on_frame, finish=finish)
    except KeyboardInterrupt:
        # one line and a non-zero exit (typer would turn the interrupt into a *returned* 130)
        saved = ", ".join(str(p) for p in (csv_path, json_out) if p is not None)
        raise LoomingError(f"interrupted after {n_done[0]} frames" + (f"; the frames done are in {saved}" if saved else "")) from None
    finally:
        src.close()
    if not as_json:
        s = summarize_records(records)
        med = s["median_looming_per_s"]
        med_txt = f"median looming {med:.4f} /s (time to contact {1 / med:.1f} s)" if med and med > 0 else "no positive median looming"
        typer.echo(f"{s['frames']} frames, {100 * s['valid_fraction']:.0f}% valid, {med_txt} [{est.method_name}]")


def register(app: typer.Typer) -> None:
    app.command("estimate")(estimate)
