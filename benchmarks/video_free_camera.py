"""Looming from a free (non-fixating) camera: software fixation with and without virtual rotation.

Runs :func:`looming.evaluation.free_camera.run_free_camera` on every texture
and motion of :data:`looming.evaluation.free_camera.MOTIONS` (the point drifts
up to ~150 px from the centre, the camera yaws up to 10 degrees, 1000 -> 400 mm
in 20 mm steps): ``virtual`` (tracked + virtual fixation), ``plain`` (window
cut off the axis), ``centred`` (a perfect gimbal).  The figure is the median
relative error over the valid frames of all sequences, pooled.

Run::

    .venv/bin/python benchmarks/video_free_camera.py                 # robust and paper
    .venv/bin/python benchmarks/video_free_camera.py --methods paper,ecc_affine --textures blobs
    .venv/bin/python benchmarks/video_free_camera.py --methods 'paper:use_image_slant_rate=false:average=3'
    .venv/bin/python benchmarks/video_free_camera.py --json results/video_free_camera.json --hard
    .venv/bin/python benchmarks/video_free_camera.py --write-video results/free_camera.mp4 --textures brick
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from looming import available_methods
from looming.core.io import atomic_write_json
from looming.evaluation.figures import plot_free_camera_series
from looming.evaluation.free_camera import HARD_MOTION, MOTIONS, focal_sensitivity, free_camera_frames, run_free_camera
from looming.evaluation.metrics import median_or_none
from looming.evaluation.reports import format_percent
from looming.synthetic.scenes import FreeCameraScene


def write_video(path: str, texture: str) -> int:
    """Render the yaw10 free-camera sequence (full frames, colour-tinted) into an MP4 at 10 frames/s."""
    import cv2

    from looming.synthetic.render import to_uint8

    scene = FreeCameraScene(texture=texture, **dict(MOTIONS)["yaw10"])
    vw = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (scene.camera.width, scene.camera.height))
    if not vw.isOpened():
        raise SystemExit(f"cannot write {path}")
    for f in scene.frames():
        g = to_uint8(f.image)
        vw.write(cv2.merge([(g * 0.85).astype(np.uint8), g, g]))
    vw.release()
    print(f"{path}: {scene.n_frames} frames at 10 frames/s, focal 800 px; the surface point starts at "
          f"({scene.point_xy_at(0)[0]:.1f}, {scene.point_xy_at(0)[1]:.1f})")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    default_methods = [m for m in ("robust", "paper") if m in available_methods()]
    ap.add_argument("--methods", default=",".join(default_methods),
                    help="comma-separated; a method may take options: 'paper:use_image_slant_rate=false:average=3'")
    ap.add_argument("--textures", default="blobs,gravel,brick")
    ap.add_argument("--json", default=None, help="write the figures to this JSON file")
    ap.add_argument("--hard", action="store_true", help="add a sequence with roll, exposure flicker, blur and noise (not pooled)")
    ap.add_argument("--plot", default=None, metavar="PATH.png",
                    help="plot estimates against the truth for the first texture's yaw10 sequence (first method)")
    ap.add_argument("--focal-scales", default=None, metavar="S1,S2,...",
                    help="only: the yaw10 sequence of the first texture and method, the estimator given focal_px x S")
    ap.add_argument("--write-video", default=None, metavar="PATH.mp4",
                    help="only write the first texture's yaw10 sequence as an MP4 (to try `looming estimate` on) and stop")
    args = ap.parse_args(argv)
    if args.write_video:
        return write_video(args.write_video, args.textures.split(",")[0])
    if args.focal_scales:
        tex, method = args.textures.split(",")[0], args.methods.split(",")[0]
        for r in focal_sensitivity([float(v) for v in args.focal_scales.split(",")], tex, method):
            print(f"{method} {tex} yaw10: focal x {r['focal_scale']:g} -> median rel. error "
                  f"{format_percent(r['median_rel_err'], 2, 'n/a', '%')} ({r['valid_frames']} valid frames)")
        return 0
    methods = [m for m in args.methods.split(",") if m]
    textures = [t for t in args.textures.split(",") if t]
    out: dict = {"methods": {}, "textures": textures, "motions": [m[0] for m in MOTIONS]}
    print(f"{'method':<12} {'texture':<8} {'motion':<30} {'drift':>6} {'track':>6} {'virtual':>8} {'plain':>8} {'centred':>8}")
    pooled = {m: {"virtual": [], "plain": [], "centred": []} for m in methods}
    rows: dict[str, list] = {m: [] for m in methods}
    t0 = time.time()
    for tex in textures:
        for label, kw in MOTIONS + ([HARD_MOTION] if args.hard else []):
            frames = free_camera_frames(tex, kw)
            centred = free_camera_frames(tex, kw, fixate=True)
            for method in methods:
                r = run_free_camera(frames, centred, FreeCameraScene().camera, method)
                if args.plot and method == methods[0] and tex == textures[0] and label == MOTIONS[0][0]:
                    plot_free_camera_series(args.plot, r["series"], f"{method}, {tex}, free camera yawing 10 deg (point drifts {r['max_drift_px']:.0f} px)")
                med = r["median_rel_err"]
                if (label, kw) != HARD_MOTION:  # the pooled figure is over the target motions only
                    for k in pooled[method]:
                        pooled[method][k] += r["errors"][k]
                rows[method].append({"texture": tex, "motion": label, **{f"median_rel_err_{k}": v for k, v in med.items()},
                                     **{k: r[k] for k in ("valid_fraction", "max_drift_px", "max_track_err_px", "lost_frames")}})
                print(f"{method:<12} {tex:<8} {label:<30} {r['max_drift_px']:>5.0f}px {r['max_track_err_px']:>5.2f}px "
                      f"{format_percent(med['virtual'], 1, 'n/a', '%'):>8} {format_percent(med['plain'], 1, 'n/a', '%'):>8} "
                      f"{format_percent(med['centred'], 1, 'n/a', '%'):>8}", flush=True)
    for method in methods:
        summ = {k: median_or_none(v) for k, v in pooled[method].items()}
        print(f"{method:<12} {'ALL':<8} {'median rel. error, pooled':<30} {'':>6} {'':>6} "
              f"{format_percent(summ['virtual'], 1, 'n/a', '%'):>8} {format_percent(summ['plain'], 1, 'n/a', '%'):>8} "
              f"{format_percent(summ['centred'], 1, 'n/a', '%'):>8}")
        out["methods"][method] = {"median_rel_err": summ, "sequences": rows[method]}
    print(f"({time.time() - t0:.0f} s)")
    if args.json:
        atomic_write_json(args.json, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
