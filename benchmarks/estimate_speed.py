"""Real-time speed of `looming estimate` at 1280 x 720: decoding alone (the floor), one point, a 16-point map; the method's own cost.

Usage::

    .venv/bin/python benchmarks/estimate_speed.py [--video clip.mp4] [--frames 150] [--repeats 3] [--json out.json]

Without ``--video`` it renders a 1280 x 720 clip first (a free camera
approaching a gravel wall while yawing: ``looming.evaluation.speed.render_clip``,
MP4 ``mp4v``, 30 frames per second) into a temporary folder.  Then, in one
run and on the same file:

* decoding alone (``open_source``, colour to RGB included): the floor;
* ``process_stream`` with ``VideoLoomingEstimator`` as ``looming estimate``
  builds it: one point (``--fixation auto``: its probe of up to 5
  candidates included), 16 map points beside it (``--points 16``), a 4 x 4 grid;
  decoding included, no output files;
* the method's own cost: per point and frame inside the pipeline (the time
  in the points' ``LoomingEstimator.update``), and per frame through
  ``benchmarks/bench_speed.py``'s path (``time_method``) on a rendered
  approach at 200 px and 96 px, one thread;
* the command itself, ``looming estimate VIDEO --focal-px 1000``, start-up included.

Frames per second are the best of ``--repeats`` runs (the least disturbed by
other processes), by the wall clock and by the process's CPU time (all its
threads; what other processes take from the wall clock it does not count);
the machine's load average is printed before and after.  OpenCV keeps its
default threads in the pipeline (what a user gets).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import cv2

from looming.cli import main as cli_main
from looming.core.geometry import Camera
from looming.evaluation.speed import render_clip, time_decode, time_method, time_pipeline
from looming.synthetic.scenes import ApproachScene

CAMERA = Camera(1280, 720, 1000.0)
CONFIGS = [("1 point", {}), ("1 + 16 points (--points 16)", {"points": 16}), ("1 + 4 x 4 grid (--grid 4x4)", {"grid": (4, 4)})]
TARGETS = {"1 point": 30.0, "1 + 16 points (--points 16)": 10.0}


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--video", help="a 1280 x 720 video (default: render one)")
    ap.add_argument("--frames", type=int, default=150, help="frames of the rendered clip")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", dest="json_path", help="write the figures to this file")
    args = ap.parse_args(argv)
    print(f"load average before: {_load()} ({os.cpu_count()} cores)", flush=True)
    tmp = tempfile.TemporaryDirectory()
    path = args.video
    if path is None:
        t0 = time.perf_counter()
        path = render_clip(str(Path(tmp.name) / "clip_1280x720.mp4"), CAMERA, args.frames)
        print(f"rendered {args.frames} frames of 1280 x 720 in {time.perf_counter() - t0:.0f} s: {path}", flush=True)
    cap = cv2.VideoCapture(path)
    size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    cap.release()
    cam = CAMERA if size == (1280, 720) else Camera(size[0], size[1], CAMERA.focal_px * size[0] / 1280)
    out: dict = {"video": path, "size": list(size), "load_before": os.getloadavg()}
    dec = time_decode(path, args.repeats)
    out["decode"] = dec
    rows = [("decoding alone (the floor)", dec["best_fps"], None, None, dec)]
    print(f"decode: {dec['best_fps']:.1f} frames/s ({dec['cpu_fps']:.1f} by CPU time)", flush=True)
    for name, kw in CONFIGS:
        r = time_pipeline(path, cam, args.repeats, **kw)
        out[name] = r
        rows.append((name, r["best_fps"], r["ms_per_frame"], r["method_ms_per_point_frame"], r))
        print(f"{name}: {r['best_fps']:.1f} frames/s ({r['cpu_fps']:.1f} by CPU time)", flush=True)
    methods = {}
    for w in (200, 96):
        scene = ApproachScene("gravel", slant_deg=30.0, window_px=w, end_mm=1000.0 - 20.0 * 15)
        cv2.setNumThreads(1)
        methods[w] = time_method(list(scene.frames()), scene.camera, w, "robust", 7)
        cv2.setNumThreads(-1)
    out["method"] = {str(k): v for k, v in methods.items()}
    t0 = time.perf_counter()
    code = cli_main(["estimate", path, "--focal-px", str(cam.focal_px), "--no-progress"])
    wall = time.perf_counter() - t0
    out["cli"] = {"exit": code, "wall_s": wall, "fps_with_startup": dec["frames"] / wall}
    out["load_after"] = os.getloadavg()
    print()
    print(f"{size[0]} x {size[1]}, {dec['frames']} frames; frames per second: the best of {args.repeats} runs")
    print()
    print("| run | frames/s (wall clock) | frames/s (CPU time) | ms/frame (wall) | target | robust method, ms per point and frame in the pipeline | window (map window) | valid |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | --- | ---: |")
    for name, fps, ms, mms, r in rows:
        tgt = f">= {TARGETS[name]:g}" if name in TARGETS else ""
        if mms is None:
            print(f"| {name} | {fps:.1f} | {r['cpu_fps']:.1f} | {1e3 / fps:.1f} | | | | |")
        else:
            win = f"{r['window_px']}" + (f" ({r['map_window_px']})" if r["points"] else "")
            print(f"| {name} | {fps:.1f} | {r['cpu_fps']:.1f} | {ms:.1f} | {tgt} | {mms:.2f} | {win} | {100 * r['valid_fraction']:.0f}% |")
    print()
    print("| the robust method alone (time_method, one thread) | median ms/frame | mean ms/frame | target |")
    print("| --- | ---: | ---: | ---: |")
    for w, tgt in ((200, 0.5), (96, 0.25)):
        print(f"| {w} px window | {methods[w]['median_ms']:.3f} | {methods[w]['mean_ms']:.3f} | <= {tgt:g} |")
    print()
    print(f"`looming estimate` command, start-up included: {out['cli']['fps_with_startup']:.1f} frames/s "
          f"({wall:.1f} s for {dec['frames']} frames, exit {code})")
    print(f"load average after: {_load()}")
    if args.json_path:
        Path(args.json_path).write_text(json.dumps(out, indent=2, default=float))
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
