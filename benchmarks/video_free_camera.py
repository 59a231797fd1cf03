"""Looming from a free (non-fixating) camera: software fixation with and without virtual rotation.

A camera without a fixating head approaches a textured plane from 1000 to
400 mm in 20 mm steps (1 s per frame; Camera(512, 512, 800), 200 px window)
while the surface point it started on drifts up to ~150 px from the image
centre and the camera yaws up to 10 degrees.  For each sequence three runs:

* ``virtual``: :class:`looming.video.VideoLoomingEstimator` tracks the
  point and warps each frame by ``K R K^-1`` so that it sits on the optical
  axis (the method of issue 6);
* ``plain``: the same tracker, the window cut at the tracked point in the
  original frame (no virtual rotation);
* ``centred``: the perfect gimbal, a camera turned each frame so the point is
  exactly at the principal point (rendered so; no tracking, no warp).

Ground truth: the instantaneous looming ``-(dR/dt)/R`` (eq. 1) at the frame
time of the range along the ray through the point's true projection
(:class:`looming.video.FreeCameraScene`).  The figure is the median relative
error over the valid frames of all sequences, pooled.

Run::

    .venv/bin/python benchmarks/video_free_camera.py                 # robust (if installed) and paper
    .venv/bin/python benchmarks/video_free_camera.py --methods paper,ecc_affine --textures blobs
    .venv/bin/python benchmarks/video_free_camera.py --methods 'paper:use_image_slant_rate=False'
    .venv/bin/python benchmarks/video_free_camera.py --json results/video_free_camera.json --hard
    .venv/bin/python benchmarks/video_free_camera.py --write-video results/free_camera.mp4 --textures brick
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from looming import LoomingEstimator, available_methods
from looming.synthetic.render import CameraEffects
from looming.synthetic.scenes import FreeCameraScene
from looming.video import VideoLoomingEstimator

# (label, scene keywords): drift up to ~150 px, yaw up to 10 degrees
MOTIONS = [
    ("yaw10", dict(yaw_deg=10.0)),
    ("heading7", dict(heading_deg=7.0)),
    ("heading3.5 left+yaw5 slant30", dict(heading_deg=3.5, drift_dir_deg=180.0, yaw_deg=5.0, slant_deg=30.0, tilt_deg=90.0)),
    ("heading6 down, yaw-5 slant45", dict(heading_deg=6.0, drift_dir_deg=90.0, yaw_deg=-5.0, slant_deg=45.0, tilt_deg=0.0)),
]
# beyond the target: the same yaw with a 30 degree roll, exposure flicker of +-20 %, blur and noise
HARD = ("yaw10 roll30 flicker noise", dict(yaw_deg=10.0, roll_deg=30.0, gain_flicker=0.2,
                                           effects=CameraEffects(blur_sigma_px=0.7, noise_sigma=2.0 / 255.0)))
ROI_PX = 440  # render only this square around the point (the tracker and the window stay inside)


def parse_method(spec: str) -> tuple[str, dict]:
    """``name`` or ``name:key=value,key=value`` (values as Python literals)."""
    import ast

    name, _, rest = spec.partition(":")
    opts = {}
    for item in filter(None, rest.split(";")):
        k, _, v = item.partition("=")
        opts[k.strip()] = ast.literal_eval(v.strip())
    return name, opts


def run_sequence(frames: list, centred: list, camera, spec: str) -> dict:
    method, opts = parse_method(spec)
    x0 = frames[0].point_xy
    runs = {
        "virtual": VideoLoomingEstimator(camera, 200, method, fixation=x0, virtual_fixation=True, **opts),
        "plain": VideoLoomingEstimator(camera, 200, method, fixation=x0, virtual_fixation=False, **opts),
    }
    errs: dict[str, list[float]] = {k: [] for k in ("virtual", "plain", "centred")}
    n_valid = {k: 0 for k in errs}
    series: dict[str, list[float]] = {k: [] for k in errs}  # estimates per frame (NaN when invalid)
    track_err = []
    for f in frames:
        for name, est in runs.items():
            e = est.update(f.image, f.t_s)
            series[name].append(e.looming_per_s if e.valid else math.nan)
            if name == "virtual":
                xy = est.fixation_xy
                track_err.append(math.hypot(xy[0] - f.point_xy[0], xy[1] - f.point_xy[1]) if xy else math.nan)
            if e.valid:
                n_valid[name] += 1
                errs[name].append(abs(e.looming_per_s - f.looming_true_per_s) / f.looming_true_per_s)
    c = LoomingEstimator(camera, 200, method, **opts)
    for f in centred:
        e = c.update(f.image, f.t_s)
        series["centred"].append(e.looming_per_s if e.valid else math.nan)
        if e.valid:
            n_valid["centred"] += 1
            errs["centred"].append(abs(e.looming_per_s - f.looming_true_per_s) / f.looming_true_per_s)
    drift = max(math.hypot(f.point_xy[0] - camera.cx, f.point_xy[1] - camera.cy) for f in frames)
    return {
        "errors": errs,
        "series": {"t_s": [f.t_s for f in frames], "truth": [f.looming_true_per_s for f in frames], **series},
        "valid_fraction": {k: v / (len(frames) - 1) for k, v in n_valid.items()},
        "max_drift_px": drift,
        "max_track_err_px": float(np.nanmax(track_err)),
        "lost_frames": int(np.sum(np.isnan(track_err))),
    }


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


def plot_series(path: str, series: dict, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(series["t_s"], series["truth"], "k-", lw=1.5, label="ground truth")
    for name, style in (("virtual", "o-"), ("plain", "s--"), ("centred", "^:")):
        label = {"virtual": "tracked + virtual fixation", "plain": "tracked, window off the axis", "centred": "perfect gimbal"}[name]
        ax.plot(series["t_s"], series[name], style, ms=3.5, lw=1, label=label)
    ax.set_xlabel("time (s; 20 mm per frame)")
    ax.set_ylabel("looming L (1/s)")
    ax.set_title(title, fontsize=10)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def focal_sensitivity(scales: list[float], texture: str, spec: str) -> int:
    """Median relative error with virtual fixation when the estimator's focal length is wrong by a factor."""
    from looming.core.geometry import Camera

    method, opts = parse_method(spec)
    scene = FreeCameraScene(texture=texture, roi_px=ROI_PX, **dict(MOTIONS)["yaw10"])
    frames = list(scene.frames())
    cam = scene.camera
    for s in scales:
        est = VideoLoomingEstimator(Camera(cam.width, cam.height, cam.focal_px * s), 200, method, fixation=frames[0].point_xy, **opts)
        errs = []
        for f in frames:
            e = est.update(f.image, f.t_s)
            if e.valid:
                errs.append(abs(e.looming_per_s - f.looming_true_per_s) / f.looming_true_per_s)
        print(f"{spec} {texture} yaw10: focal x {s:g} -> median rel. error {100 * float(np.median(errs)):.2f}% ({len(errs)} valid frames)")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    default_methods = [m for m in ("robust", "paper") if m in available_methods()]
    ap.add_argument("--methods", default=",".join(default_methods),
                    help="comma-separated; a method may take options: 'paper:use_image_slant_rate=False;average=3'")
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
        return focal_sensitivity([float(v) for v in args.focal_scales.split(",")], args.textures.split(",")[0], args.methods.split(",")[0])
    methods = [m for m in args.methods.split(",") if m]
    textures = [t for t in args.textures.split(",") if t]
    out: dict = {"methods": {}, "textures": textures, "motions": [m[0] for m in MOTIONS]}
    print(f"{'method':<12} {'texture':<8} {'motion':<30} {'drift':>6} {'track':>6} {'virtual':>8} {'plain':>8} {'centred':>8}")
    pooled = {m: {"virtual": [], "plain": [], "centred": []} for m in methods}
    rows: dict[str, list] = {m: [] for m in methods}
    t0 = time.time()
    for tex in textures:
        for label, kw in MOTIONS + ([HARD] if args.hard else []):
            scene = FreeCameraScene(texture=tex, roi_px=ROI_PX, **kw)
            frames = list(scene.frames())
            centred = list(FreeCameraScene(texture=tex, roi_px=ROI_PX, fixate=True, **kw).frames())
            for method in methods:
                r = run_sequence(frames, centred, scene.camera, method)
                if args.plot and method == methods[0] and tex == textures[0] and label == MOTIONS[0][0]:
                    plot_series(args.plot, r["series"], f"{method}, {tex}, free camera yawing 10 deg (point drifts {r['max_drift_px']:.0f} px)")
                med = {k: float(np.median(v)) if v else math.nan for k, v in r["errors"].items()}
                if (label, kw) != HARD:  # the pooled figure is over the target motions only
                    for k in pooled[method]:
                        pooled[method][k] += r["errors"][k]
                rows[method].append({"texture": tex, "motion": label, **{f"median_rel_err_{k}": v for k, v in med.items()},
                                     **{k: r[k] for k in ("valid_fraction", "max_drift_px", "max_track_err_px", "lost_frames")}})
                print(f"{method:<12} {tex:<8} {label:<30} {r['max_drift_px']:>5.0f}px {r['max_track_err_px']:>5.2f}px "
                      f"{100 * med['virtual']:>7.1f}% {100 * med['plain']:>7.1f}% {100 * med['centred']:>7.1f}%", flush=True)
    for method in methods:
        summ = {k: float(np.median(v)) if v else None for k, v in pooled[method].items()}
        print(f"{method:<12} {'ALL':<8} {'median rel. error, pooled':<30} {'':>6} {'':>6} "
              f"{100 * summ['virtual']:>7.1f}% {100 * summ['plain']:>7.1f}% {100 * summ['centred']:>7.1f}%")
        out["methods"][method] = {"median_rel_err": summ, "sequences": rows[method]}
    print(f"({time.time() - t0:.0f} s)")
    if args.json:
        from looming.core.io import atomic_write_json

        atomic_write_json(args.json, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
