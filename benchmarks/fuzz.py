"""Fuzzing: >= 100,000 hostile calls of every public entry point, and ~150 bad command lines; counts by outcome.

Usage::

    .venv/bin/python benchmarks/fuzz.py [--calls 100000] [--seed 0] [--no-cli] [--json results/fuzz.json]

The calls are the cases of ``tests/fuzz_cases.py`` (the same generator as the
test, more of them): each must end in ``ok`` (a finite valid estimate or an
invalid one with a reason) or ``looming_error`` (one line); ``other_error``,
``non_finite``, ``mutated`` and ``aliased`` are defects, listed with their seed.
The command lines each run ``looming ...`` in a fresh process and must exit 2
with one line on stderr and no traceback.  Exits 1 on any defect.
"""

from __future__ import annotations

import argparse
import collections
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from fuzz_cases import OUTCOMES, run_case  # noqa: E402

KITTI = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "kitti_leadcar"


def bad_command_lines(tmp: Path) -> list[list[str]]:
    """Command lines that must each fail with one line and exit 2."""
    notvideo = tmp / "not_a_video.mp4"
    notvideo.write_text("this is not a video")
    empty = tmp / "empty.mp4"
    empty.write_bytes(b"")
    frames = tmp / "frames"
    frames.mkdir(exist_ok=True)
    import cv2

    for i in range(3):
        cv2.imwrite(str(frames / f"{i:03d}.png"), (np.random.default_rng(i).random((96, 128)) * 255).astype(np.uint8))
    cal = tmp / "cal.yaml"
    cal.write_text("image_width: 128\nimage_height: 96\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [200, 0, 64, 0, 200, 48, 0, 0, 1]\n")
    video = tmp / "v.avi"
    vw = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (128, 96))
    for i in range(3):
        vw.write(cv2.cvtColor(cv2.imread(str(frames / f"{i:03d}.png"), cv2.IMREAD_GRAYSCALE), cv2.COLOR_GRAY2BGR))
    vw.release()
    ro = notvideo  # a file where a folder is wanted: nothing can be written below it (even as root)
    lines: list[list[str]] = []
    # experiment approach
    for opt, val in [("--texture", "nope"), ("--texture", "/no/such.png"), ("--step-mm", "0"), ("--step-mm", "-5"), ("--step-mm", "1e-9"),
                     ("--end-mm", "1200"), ("--end-mm", "nan"), ("--start-mm", "inf"), ("--slant", "95"), ("--slant", "nan"), ("--tilt", "nan"),
                     ("--rotation-deg-per-step", "90"), ("--method", "nope"), ("--method", "paper:average=2.5"), ("--method", "robust:min_wavelength_px=abc"),
                     ("--method", "horn:levels=abc"), ("--method", "keypoint_scale:n_features=-1"), ("--method", "robust:bogus=1"), ("--method", ","),
                     ("--method", ":"), ("--window-px", "900"), ("--window-px", "5"), ("--window-px", "abc"), ("--slant-rate", "gyro"),
                     ("--out", str(ro / "x")), ("--camera", "fisheye")]:
        lines.append(["experiment", "approach", opt, val])
    # experiment suite and demo
    for opt, val in [("--textures", ","), ("--textures", "nope"), ("--method", "nope"), ("--window-px", "0"), ("--end-mm", "2000"), ("--step-mm", "0"),
                     ("--out", str(ro / "x")), ("--method", "paper:threshold=-1")]:
        lines.append(["experiment", "suite", opt, val])
        lines.append(["demo", opt if opt != "--window-px" else "--end-mm", val, "--no-sim"])
    # bench
    for opt, val in [("--methods", "nosuch"), ("--conditions", "fog"), ("--slants", "a,b"), ("--slants", "100"), ("--end-mm", "2000"), ("--end-mm", "-1"),
                     ("--methods", "horn:bogus=1"), ("--methods", "ecc_affine:gauss_filt_size=4"), ("--textures", ","), ("--textures", "nope"),
                     ("--redraw-fraction", "2"), ("--threads", "0"), ("--out", str(ro / "x")), ("--real", "/no/such/folder"), ("--real", str(frames)),
                     ("--workers", "0"), ("--workers", "abc"), ("--real-window-px", "3"), ("--conditions", ","), ("--slants", "nan")]:
        lines.append(["bench", opt, val])
    # estimate
    for extra in [[str(tmp / "missing.mp4")], [str(notvideo)], [str(empty)], [str(frames), "--focal-px", "-3"], [str(frames), "--focal-px", "nan"],
                  [str(frames), "--hfov-deg", "200"], [str(frames), "--hfov-deg", "30", "--focal-px", "500"], [str(frames), "--fixation", "a,b"],
                  [str(frames), "--fixation", "1e9,5"], [str(frames), "--fixation", "nan,3"], [str(frames), "--method", "nope"],
                  [str(frames), "--method", "robust:history=abc"], [str(frames), "--window-px", "5000"], [str(frames), "--window-px", "3"],
                  [str(frames), "--fps", "0"], [str(frames), "--fps", "-2"], [str(frames), "--fps", "nan"], [str(frames), "--max-frames", "0"],
                  [str(frames), "--csv", str(ro / "a.csv")], [str(frames), "--json-out", str(ro / "a.json")], [str(frames), "--plot", str(ro / "a.png")],
                  [str(frames), "--overlay", str(ro / "a.mp4")], [str(frames / "000.png"), "--csv", str(frames / "000.png")],
                  [str(tmp / "*.nothing")], ["99"],
                  # the options of the looming map, alarms, calibration and outputs
                  [str(frames), "--grid", "0x3"], [str(frames), "--grid", "3by4"], [str(frames), "--grid", "100x2"], [str(frames), "--points", "-1"],
                  [str(frames), "--points", "4", "--grid", "2x2"], [str(frames), "--warn-ttc", "0"], [str(frames), "--warn-ttc", "nan"],
                  [str(frames), "--warn-frames", "0"], [str(frames), "--calibration", str(tmp / "nope.yaml")], [str(frames), "--calibration", str(notvideo)],
                  [str(frames), "--calibration", str(cal), "--focal-px", "300"], [str(frames), "--principal-point", "x,y"],
                  [str(frames), "--principal-point", "5000,20"], [str(frames), "--truth", str(tmp / "nope.json")], [str(frames), "--truth", str(notvideo)],
                  [str(frames), "--json", "--jsonl"], [str(frames), "--map-window-px", "3", "--points", "2"],
                  [str(video), "--csv", str(video)], [str(video), "--json-out", str(video)], [str(video), "--overlay", str(video)],
                  [str(video), "--plot", str(video)], [str(frames), "--csv", str(tmp / "same.out"), "--json-out", str(tmp / "same.out")],
                  [str(frames), "--method", "horn:levels=0"], [str(frames), "--method", "flow_divergence:bogus=2"], [str(frames), "--window-px", "abc"]]:
        lines.append(["estimate", *extra])
    # simulate
    for opt, val in [("--episodes", "0"), ("--episodes", "-3"), ("--obstacles", "x"), ("--obstacles", "9-3"), ("--obstacles", "1000"), ("--perception", "psychic"),
                     ("--method", "nope"), ("--method", "robust:history=abc"), ("--plot", str(tmp / "top.txt")), ("--video", str(tmp / "v.avi")), ("--seed", "abc"),
                     ("--world", "moon"), ("--camera-noise", "-1"), ("--camera-blur", "nan"), ("--workers", "0"), ("--time-limit", "-1"),
                     ("--method", "paper:average=2.5"), ("--plot", str(ro / "top.png")), ("--perception", "")]:
        lines.append(["simulate", opt, val])
    # evaluate
    for extra in [[str(tmp / "nope")], [str(frames)], [str(KITTI), "--methods", "nope"], [str(KITTI), "--mode", "sideways"], [str(KITTI), "--window-px", "5000"],
                  [str(KITTI), "--max-frames", "1"], [str(KITTI), "--out", str(ro / "x")], [str(KITTI), "--methods", "paper:average=abc"],
                  [str(KITTI), "--methods", ","], [str(KITTI), "--window-px", "abc"], [str(KITTI), "--mode", ""], [str(notvideo)]]:
        lines.append(["evaluate", *extra])
    # the top level
    lines += [["nosuchcommand"], ["experiment", "nosuch"], ["estimate"], ["evaluate"], ["--nosuchflag"], ["experiment", "approach", "extra"],
              ["demo", "--nosuch"], ["bench", "--json", "--nosuch"]]
    return lines


def run_cli(lines: list[list[str]]) -> tuple[collections.Counter, list[str]]:
    counts: collections.Counter = collections.Counter()
    bad = []
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    for argv in lines:
        try:
            r = subprocess.run([sys.executable, "-m", "looming", *argv], capture_output=True, text=True, timeout=120, env=env)
        except subprocess.TimeoutExpired:
            counts["ran on (not refused)"] += 1
            bad.append(f"ran on: looming {' '.join(argv)}")
            continue
        err = r.stderr.strip().splitlines()
        if "Traceback" in r.stderr:
            outcome = "traceback"
        elif r.returncode == 0:
            outcome = "exit 0"
        elif r.returncode != 2:
            outcome = f"exit {r.returncode}"
        elif len(err) != 1:
            outcome = "not one line"
        else:
            outcome = "exit 2, one line"
        counts[outcome] += 1
        if outcome != "exit 2, one line":
            bad.append(f"{outcome}: looming {' '.join(argv)} -> {r.stderr.strip()[-300:]}")
    return counts, bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-cli", action="store_true")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    t0 = time.time()
    counts: collections.Counter = collections.Counter()
    by_kind: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    defects = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for i in range(args.calls):
            seed = args.seed + i
            kind, outcome = run_case(np.random.default_rng(seed))
            counts[outcome] += 1
            by_kind[kind][outcome] += 1
            if outcome not in ("ok", "looming_error"):
                defects.append(f"seed {seed}: {kind} -> {outcome}")
            if (i + 1) % 10000 == 0:
                print(f"  {i + 1} calls, {time.time() - t0:.0f} s: {dict(counts)}", file=sys.stderr, flush=True)
    print(f"{args.calls} generated calls ({time.time() - t0:.0f} s):")
    for o in OUTCOMES:
        print(f"  {o:14s} {counts[o]}")
    for k, c in sorted(by_kind.items()):
        print(f"  {k:15s} " + ", ".join(f"{o} {c[o]}" for o in OUTCOMES if c[o]))
    for d in defects[:20]:
        print("  DEFECT", d)
    out = {"calls": args.calls, "counts": dict(counts), "by_entry_point": {k: dict(v) for k, v in by_kind.items()}, "defects": defects}
    if not args.no_cli:
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            lines = bad_command_lines(Path(tmp))
            cli_counts, bad = run_cli(lines)
        print(f"{len(lines)} bad command lines:")
        for k, v in cli_counts.items():
            print(f"  {k:18s} {v}")
        for b in bad:
            print("  BAD", b)
        out["cli"] = {"lines": len(lines), "counts": dict(cli_counts), "bad": bad}
        defects += bad
    if args.json:
        from looming.core.io import atomic_write_json

        atomic_write_json(args.json, out)
    return 1 if defects else 0


if __name__ == "__main__":
    raise SystemExit(main())
