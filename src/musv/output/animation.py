"""An animation of a run: the fleet sailing, its tracks growing, the formation outline.

Written with matplotlib's ``FuncAnimation``: always as a GIF through
``PillowWriter`` (Pillow comes with matplotlib, so this needs nothing more),
and also as an MP4 when ``ffmpeg`` is on ``PATH``. A run logs thousands of
samples (the nominal model steps at 0.1 s); the animation shows at most
``max_frames`` of them, evenly spaced in time, so the GIF stays small enough to
embed in the report and is made in a few seconds.
"""

from __future__ import annotations

import shutil
import subprocess
import warnings
from dataclasses import dataclass
from pathlib import Path

import matplotlib
from PIL import Image

matplotlib.use("Agg")  # files only; never open a window from the library

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter  # noqa: E402
from matplotlib.artist import Artist  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.backend_bases import RendererBase  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from musv.exceptions import MusvWarning  # noqa: E402
from musv.log import SimLog  # noqa: E402
from musv.obstacles import spec_moves  # noqa: E402
from musv.output.plots import (  # noqa: E402
    COLOURS,
    draw_obstacle,
    formation_order,
    label_axes,
    on_page,
    vessel_label,
)

#: Default number of frames at most: with 12 frames a second, a ten-second clip.
MAX_FRAMES = 120
#: Frames per second of the GIF and the MP4.
FPS = 12
#: Figure size [in] and resolution [dpi] of a frame: 576 x 432 px, readable and small (both
#: exact in pixels, as the MP4 encoder needs even sizes and the background must match).
FRAME_SIZE = (6.0, 4.5)
FRAME_DPI = 96


@dataclass(frozen=True)
class AnimationFiles:
    """What :func:`write_animation` wrote.

    Attributes:
        gif: the GIF (always written).
        mp4: the MP4, or ``None`` when ``ffmpeg`` was not found or failed.
        frames: number of frames in each.
    """

    gif: Path
    mp4: Path | None
    frames: int


def frame_indices(n_steps: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Indices of the logged samples shown: evenly spaced, from the first to the last.

    Args:
        n_steps: number of logged samples (>= 1).
        max_frames: at most this many frames (>= 1); a single frame shows the
            final state.
    """
    if n_steps <= 0:
        raise ValueError("a log with no samples cannot be animated")
    if max_frames < 1:
        raise ValueError(f"max_frames must be at least 1, got {max_frames}")
    count = min(n_steps, max_frames)
    if count == 1:
        return np.array([n_steps - 1])
    return np.unique(np.round(np.linspace(0, n_steps - 1, count)).astype(int))


def _extent(log: SimLog) -> tuple[tuple[float, float], tuple[float, float]]:
    """Axis limits (x, y of the world) holding the tracks, goals, waypoints, target and obstacles."""
    pts = [log.positions.reshape(-1, 2), log.goals, log.waypoints, log.target[None, :]]
    if log.path_points is not None:
        pts.append(log.path_points)
    for k, o in enumerate(log.obstacle_specs):
        if o["shape"] == "polygon":
            margin = float(o["influence_radius"])
            v = np.asarray(o["vertices"], dtype=float)
            pts += [v - margin, v + margin]
        else:
            reach = float(o["radius"]) + float(o["influence_radius"])
            pts += [log.obstacle_centres[:, k] - reach, log.obstacle_centres[:, k] + reach]
    allp = np.concatenate(pts)
    # nan-: an AIS ship's centre is known only while it was heard (NaN before and after).
    lo, hi = np.nanmin(allp, axis=0), np.nanmax(allp, axis=0)
    pad = 0.06 * max(float(np.max(hi - lo)), 1.0)
    return (float(lo[0] - pad), float(hi[0] + pad)), (float(lo[1] - pad), float(hi[1] + pad))


class _Background(Artist):
    """A pre-rendered RGBA image covering the whole figure, drawn pixel for pixel.

    ``Figure.figimage`` would do, but it resamples the image on every draw,
    which costs more than the rest of a frame; the pixels here already have
    the figure's size, so they are handed to the renderer as they are.
    """

    def __init__(self, rgba: np.ndarray) -> None:
        super().__init__()
        # Renderers take image rows bottom first; the canvas buffer is top first.
        self._rgba = np.ascontiguousarray(rgba[::-1])

    def draw(self, renderer: RendererBase) -> None:
        if not self.get_visible():
            return
        gc = renderer.new_gc()
        renderer.draw_image(gc, 0, 0, self._rgba)
        gc.restore()


def _freeze_background(fig: Figure, ax: Axes, dynamic: list[Artist]) -> None:
    """Render everything but ``dynamic`` once, as an image behind the axes, and hide it.

    Saving an animation redraws the whole figure for every frame (twice:
    ``FuncAnimation`` draws, then the writer draws again to grab the pixels).
    Axes, ticks, legend, title and fixed obstacles are the same in every frame
    but cost most of a draw (text layout), so they are drawn here once and
    shown as a background; a frame then draws only the moving artists. The
    layout is computed once and then fixed, so the moving artists land exactly
    where the background has its axes.
    """
    for artist in dynamic:
        artist.set_visible(False)
    fig.canvas.draw()
    fig.set_layout_engine(None)
    background = np.asarray(fig.canvas.buffer_rgba()).copy()
    for artist in ax.get_children():
        artist.set_visible(False)
    for artist in dynamic:
        artist.set_visible(True)
    # zorder -1: under the axes, which keep only the moving artists.
    fig.add_artist(_Background(background)).set_zorder(-1)


class _GifWriter(PillowWriter):
    """``PillowWriter`` that reduces each frame to a palette with Pillow's fast octree.

    The default (median cut at save time) takes most of the time of a GIF;
    a plot has few colours, so the octree's palette looks the same.
    """

    def grab_frame(self, **savefig_kwargs: object) -> None:
        super().grab_frame(**savefig_kwargs)
        self._frames[-1] = self._frames[-1].convert("RGB").quantize(
            colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)


def build_animation(log: SimLog, *, max_frames: int = MAX_FRAMES,
                    fps: int = FPS) -> tuple[Figure, FuncAnimation, int]:
    """The figure and ``FuncAnimation`` of ``log`` (not yet saved), and its frame count.

    Drawn as a chart, as :func:`musv.output.plots.plot_paths` (north, ``x``,
    up; east, ``y``, right; equal scale). Each frame draws every vessel's track so far, its position, the
    outline (dotted) of the formation of the mission leg being sailed, moving
    obstacles where they are, and the time.
    """
    frames = frame_indices(log.n_steps, max_frames)
    fig, ax = plt.subplots(figsize=FRAME_SIZE, dpi=FRAME_DPI, layout="constrained")
    fig.set_facecolor("white")  # opaque: frames go to RGB, where a transparent background turns black
    (x0, x1), (y0, y1) = _extent(log)
    ax.set_xlim(y0, y1)  # east across the page, north up it
    ax.set_ylim(x0, x1)
    # "box": the limits above are kept and the axes box takes the aspect.
    ax.set_aspect("equal", adjustable="box")
    label_axes(ax, "chart")
    ax.grid(True, lw=0.3)
    # Fixed obstacles are drawn once, as in the tracks figure; a moving circle
    # gets its own patches, moved every frame.
    movers: list[tuple[int, Circle, Circle]] = []
    for k, o in enumerate(log.obstacle_specs):
        if not spec_moves(o):
            draw_obstacle(ax, o, log.obstacle_centres[:, k])
            continue
        r, d = float(o["radius"]), float(o["radius"]) + float(o["influence_radius"])
        c = tuple(on_page(log.obstacle_centres[0, k]))
        body = ax.add_patch(Circle(c, r, color="0.35", alpha=0.6, zorder=0))
        ring = ax.add_patch(Circle(c, d, fill=False, ls="--", color="0.35", lw=0.8, zorder=0))
        movers.append((k, body, ring))
    moving_patches = [a for _, body, ring in movers for a in (body, ring)]
    goals, waypoints = on_page(log.goals), on_page(log.waypoints)
    ax.plot(goals[:, 0], goals[:, 1], "x", color="0.4", ms=5, label="goals", zorder=1)
    if len(waypoints) > 1:  # the last "waypoint" is the target itself
        ax.plot(waypoints[:-1, 0], waypoints[:-1, 1], "D", color="red", ms=5, label="waypoints", zorder=4)
    if log.path_points is not None:
        path = on_page(log.path_points)
        ax.plot(path[:, 0], path[:, 1], "--", color="0.45", lw=0.9, zorder=1, label="centre's path")
    ax.plot(*on_page(log.target), "*", color="red", ms=12, label="target", zorder=4)
    p = on_page(log.positions)
    centres = on_page(log.obstacle_centres)
    # One outline per mission leg: each leg may sail its own formation.
    loops = [np.append(order, order[0]) for order in map(formation_order, log.leg_offsets)]
    outline, = ax.plot([], [], ":", color="black", lw=0.9, zorder=2, label="formation")
    tracks, marks = [], []
    for i in range(len(log.vessel_names)):
        c = COLOURS[i % len(COLOURS)]
        tracks.append(ax.plot([], [], "-", color=c, lw=1.1, zorder=2)[0])
        marks.append(ax.plot([], [], "o", color=c, ms=5, zorder=3, label=vessel_label(log, i))[0])
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=9,
                    bbox={"boxstyle": "round", "fc": "white", "ec": "0.7", "alpha": 0.9})
    ax.legend(loc="lower right", fontsize=7, ncol=2)
    ax.set_title(f"{log.scenario} ({log.method.upper()}, {log.model} model)", fontsize=10)
    _freeze_background(fig, ax, dynamic=[*tracks, *marks, outline, clock, *moving_patches])
    # Tracks are drawn from a thinned copy: thousands of points per frame would
    # make the GIF slow to write without changing a pixel at this size.
    stride = max(1, log.n_steps // 2000)

    def draw(k: int) -> list[Artist]:
        upto = p[: k + 1 : stride]
        for i, (track, mark) in enumerate(zip(tracks, marks, strict=True)):
            track.set_data(np.append(upto[:, i, 0], p[k, i, 0]), np.append(upto[:, i, 1], p[k, i, 1]))
            mark.set_data([p[k, i, 0]], [p[k, i, 1]])
        loop = loops[int(log.leg[k])]
        if len(loop) > 2:  # an outline needs at least two vessels
            outline.set_data(p[k, loop, 0], p[k, loop, 1])
        for m, body, ring in movers:
            body.set_center(tuple(centres[k, m]))
            ring.set_center(tuple(centres[k, m]))
        arrived = int(log.arrived[k].sum())
        clock.set_text(f"t = {log.time[k]:.0f} s   arrived {arrived}/{len(log.vessel_names)}")
        return [*tracks, *marks, outline, clock, *moving_patches]

    anim = FuncAnimation(fig, draw, frames=[int(k) for k in frames], interval=1000 / fps,
                         blit=False, repeat=False)
    return fig, anim, len(frames)


def ffmpeg_available() -> bool:
    """Whether an MP4 can be written: ``ffmpeg`` on ``PATH`` and known to matplotlib."""
    return shutil.which("ffmpeg") is not None and FFMpegWriter.isAvailable()


def write_animation(log: SimLog, out_dir: str | Path, *, stem: str = "animation",
                    max_frames: int = MAX_FRAMES, fps: int = FPS,
                    mp4: bool = True) -> AnimationFiles:
    """Write ``<stem>.gif`` (and ``<stem>.mp4`` when ffmpeg is present) into ``out_dir``.

    Args:
        log: the run.
        out_dir: folder to write into (created if missing).
        stem: file name without suffix.
        max_frames: at most this many frames.
        fps: frames per second.
        mp4: also write an MP4 when ffmpeg is available. Without ffmpeg, or
            if ffmpeg fails (e.g. a build without an H.264 encoder), there is
            no MP4 and a :class:`~musv.exceptions.MusvWarning` says why: the
            GIF is the output that matters, never lost for the MP4.

    Returns:
        The files written and the frame count.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig, anim, count = build_animation(log, max_frames=max_frames, fps=fps)
    gif = out / f"{stem}.gif"
    movie = None
    try:
        anim.save(gif, writer=_GifWriter(fps=fps))
        if mp4 and ffmpeg_available():
            movie = out / f"{stem}.mp4"
            try:
                # yuv420p: the pixel format every player (and browser) decodes.
                anim.save(movie, writer=FFMpegWriter(fps=fps, codec="h264",
                                                     extra_args=["-pix_fmt", "yuv420p"]))
            except (subprocess.CalledProcessError, OSError, RuntimeError) as exc:
                movie.unlink(missing_ok=True)
                movie = None
                warnings.warn(f"{stem}.mp4 not written: ffmpeg failed ({exc})", MusvWarning,
                              stacklevel=2)
    finally:
        plt.close(fig)
    return AnimationFiles(gif=gif, mp4=movie, frames=count)
