"""Pictures of episodes: the top view (the paper's fig. 17) and the camera-view video (fig. 16).

matplotlib and the video writer are imported here only, and this module is
imported only by the runner (:mod:`looming.sim.runs`): the loop itself writes
nothing.  ``results`` are :class:`~looming.sim.episode.EpisodeResult` values
and ``loop`` a :class:`~looming.sim.episode.ClosedLoop` (duck-typed, so that
the two modules do not import each other).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..core.io import atomic_path, ensure_dir
from ..core.results import LoomingError

__all__ = ["plot_topview", "annotate_frame", "VideoWriter", "save_frame_grid"]

_MODE_COLORS = {"none": "0.45", "oracle": "tab:blue", "measured": "tab:orange"}
_OUTCOME_STYLE = {"goal": "-", "collision": "-", "timeout": ":"}


def plot_topview(results: Sequence[Any], path: str | Path, title: str | None = None) -> Path:
    """Top view of one or more episodes of the same world: cylinders (at the start,
    and where moving ones ended), start, goal region, the vehicle's path and the
    places where the camera fixated obstacles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    if not results:
        raise LoomingError("nothing to plot: no episodes")
    world = results[0].world
    fig, ax = plt.subplots(figsize=(8.0, 3.6), dpi=110)
    t_end = max(float(r.trajectory[-1, 0]) for r in results if len(r.trajectory))
    def shape(c, xy, **kw):  # noqa: ANN001, ANN202
        if getattr(c, "shape", "cylinder") == "box":
            h = c.radius_m
            ca, sa = math.cos(c.yaw_rad), math.sin(c.yaw_rad)
            corner = (xy[0] - h * ca + h * sa, xy[1] - h * sa - h * ca)
            return Rectangle(corner, 2 * h, 2 * h, angle=math.degrees(c.yaw_rad), **kw)
        return Circle((xy[0], xy[1]), c.radius_m, **kw)

    for c in world.cylinders:
        low = c.height_m < 0.4
        ax.add_patch(shape(c, (c.x_m, c.y_m), facecolor="0.95" if low else "0.85", edgecolor="0.5" if low else "k", lw=1.0, ls=":" if low else "-", zorder=2))
        if c.velocity_m_s != (0.0, 0.0):
            e = c.center_at(t_end)
            ax.add_patch(shape(c, e, facecolor="none", edgecolor="k", ls="--", lw=0.8, zorder=2))
            ax.annotate("", xy=(e[0], e[1]), xytext=(c.x_m, c.y_m), arrowprops=dict(arrowstyle="->", color="0.3", lw=0.8))
    gx, gy = world.goal_xy_m
    ax.add_patch(Circle((gx, gy), world.goal_radius_m, facecolor="#d9f0d3", edgecolor="tab:green", zorder=1))
    ax.plot(*world.start_xy_m, "ks", ms=6, zorder=4)
    ax.text(gx, gy + world.goal_radius_m + 0.1, "goal", ha="center", fontsize=8, color="tab:green")
    for r in results:
        tr = r.trajectory
        col = _MODE_COLORS.get(r.perception, "k")
        ax.plot(tr[:, 1], tr[:, 2], _OUTCOME_STYLE[r.outcome], color=col, lw=1.6, zorder=3, label=f"{r.perception} ({r.method}): {r.outcome}" if r.method not in ("none", "oracle") else f"{r.perception}: {r.outcome}")
        if r.sightings:
            ts = np.array([s["t_s"] for s in r.sightings])
            idx = np.clip(np.searchsorted(tr[:, 0], ts), 0, len(tr) - 1)
            ax.plot(tr[idx, 1], tr[idx, 2], ".", color=col, ms=3, zorder=3)
        if r.collided:
            ax.plot(tr[-1, 1], tr[-1, 2], "x", color="tab:red", ms=9, mew=2, zorder=5)
    ax.set_aspect("equal")
    xs = [0.0, gx] + [c.x_m for c in world.cylinders]
    ys = [0.0, gy] + [c.y_m for c in world.cylinders] + [float(np.min(r.trajectory[:, 2])) for r in results] + [float(np.max(r.trajectory[:, 2])) for r in results]
    ax.set_xlim(min(xs) - 0.7, max(xs) + 0.9)
    ax.set_ylim(min(ys) - 0.7, max(ys) + 0.7)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=7)
    r0 = results[0]
    ax.set_title(title or f"seed {r0.seed}: {r0.n_obstacles} obstacles{' (moving)' if r0.moving else ''}; dots: fixations", fontsize=9)
    fig.tight_layout()
    target = Path(path)
    ensure_dir(target.parent if str(target.parent) else ".")
    with atomic_path(target) as tmp:
        fig.savefig(tmp, format=target.suffix.lstrip(".") or "png")
    plt.close(fig)
    return target


def annotate_frame(rgb: np.ndarray, loop: Any) -> np.ndarray:
    """The camera image (BGR, for OpenCV) with the measuring window, the head's mode,
    the looming measured at the window and the threat ranking drawn on it.

    Every text fits the frame (wrapped, or shortened with ``...``;
    :mod:`looming.core.text`), at 320 x 240 too."""
    import cv2

    from ..core.text import draw_text_panel, fit_text_lines, text_width_px

    img = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    h, w = img.shape[:2]
    head = loop.perception.last
    win = loop.config.perception.window_px
    cx, cy = head.window_xy
    if not (math.isfinite(cx) and math.isfinite(cy)):
        cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    color = (0, 0, 255) if head.mode == "fixate" else (255, 160, 0)
    x0, y0 = int(round(cx - win / 2)), int(round(cy - win / 2))
    cv2.rectangle(img, (x0, y0), (x0 + win, y0 + win), color, 1)
    scale = 0.38 * max(1.0, w / 640.0)
    label = head.mode
    if math.isfinite(head.looming_per_s):
        label += f"  L={head.looming_per_s:+.2f}/s"
    label = fit_text_lines([label], w - 8, scale, max_lines=1)[0]
    lx = min(max(4, x0), w - 4 - text_width_px(label, scale))  # kept inside the frame on the right
    cv2.putText(img, label, (lx, max(10, y0 - 4)), cv2.FONT_HERSHEY_SIMPLEX, scale, color, 1, cv2.LINE_AA)
    d = loop.decision
    top = f"t={loop.t_s:4.1f}s  pan={math.degrees(loop.sim.pan_rad):+4.0f}deg"
    if d is not None:
        top += f"  max L={d.top_looming_per_s:.2f}/s" + ("  AVOID" if d.avoiding else "")
    draw_text_panel(img, [top], [(255, 255, 255)], (0, 0), font_scale=scale, max_lines=2, darken=0.5)
    return img


class VideoWriter:
    """An mp4 (``mp4v``) of the annotated camera view; :attr:`hook` is a ``frame_hook``."""

    def __init__(self, path: str | Path, width_px: int, height_px: int, fps: float = 20.0) -> None:
        import cv2

        self.path = Path(path)
        ensure_dir(self.path.parent if str(self.path.parent) else ".")
        self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (int(width_px), int(height_px)))
        if not self._writer.isOpened():
            raise LoomingError(f"cannot write a video to {self.path} (OpenCV has no mp4v encoder for it)")
        self.frames = 0

    def hook(self, loop: Any, rgb: np.ndarray) -> None:
        self._writer.write(annotate_frame(rgb, loop))
        self.frames += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None

    def __enter__(self) -> "VideoWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def save_frame_grid(frames_bgr: Sequence[np.ndarray], path: str | Path, columns: int = 2) -> Path:
    """Tile annotated camera frames (BGR) into one PNG (the paper's fig. 16), reduced to
    5 bits per channel."""
    import cv2

    if not frames_bgr:
        raise LoomingError("no frames to tile")
    h, w = frames_bgr[0].shape[:2]
    rows = -(-len(frames_bgr) // columns)
    grid = np.full((rows * h, columns * w, 3), 255, np.uint8)
    for i, f in enumerate(frames_bgr):
        r, c = divmod(i, columns)
        grid[r * h : (r + 1) * h, c * w : (c + 1) * w] = f
    target = Path(path)
    ensure_dir(target.parent if str(target.parent) else ".")
    with atomic_path(target) as tmp:
        # 5 bits per channel and full compression keep the figure near 100 kB
        if not cv2.imwrite(str(tmp) + ".png", (grid // 8) * 8, [cv2.IMWRITE_PNG_COMPRESSION, 9]):
            raise LoomingError(f"cannot write {target}")
        Path(str(tmp) + ".png").replace(tmp)
    return target
