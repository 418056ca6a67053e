"""The figures of a run folder: tracks, speeds, formation error and distances, as PNG and SVG.

:mod:`musv.output.plots` draws the paper's figures (paths, USV 1's speed,
separation); this module adds what a user reading one run wants beside them
(every vessel's speed, the formation error, the obstacle clearance) and
:func:`write_run_figures`, which writes the whole set. Every ``plot_*``
function takes an optional ``ax`` and returns the matplotlib ``Figure``;
nothing is shown.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; never open a window from the library

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from musv.geometry import FloatArray  # noqa: E402
from musv.log import SimLog  # noqa: E402
from musv.metrics import formation_errors  # noqa: E402
from musv.output.plots import (  # noqa: E402
    COLOURS,
    SNAPSHOT_EVERY,
    plot_paths,
    plot_separation,
    plot_speed,
    vessel_label,
)
from musv.scenario import Scenario  # noqa: E402

#: Formats every figure is written in: PNG to look at and embed, SVG to print or edit.
FORMATS = ("png", "svg")
#: Resolution of the PNG files [dots per inch], as :func:`musv.output.plots.save`.
PNG_DPI = 130
#: About this many formation snapshots when neither the scenario nor the paper fixes them.
TARGET_SNAPSHOTS = 25


@dataclass(frozen=True)
class RunFigure:
    """One figure written to a run folder.

    Attributes:
        stem: file name without suffix, e.g. ``"paths"``.
        title: one line saying what it shows (used as the report's caption).
        files: suffix (``"png"``, ``"svg"``) -> path of the written file.
    """

    stem: str
    title: str
    files: dict[str, Path]

    @property
    def png(self) -> Path:
        """The PNG file (what the report embeds)."""
        return self.files["png"]


def _axes(ax: Axes | None, size: tuple[float, float]) -> tuple[Figure, Axes]:
    if ax is not None:
        return ax.figure, ax
    fig, ax = plt.subplots(figsize=size, layout="constrained")
    return fig, ax


def _time_limits(ax: Axes, log: SimLog) -> None:
    # A one-sample log has no extent in time; matplotlib warns on a zero-width range.
    ax.set_xlim(log.time[0], max(log.time[-1], log.time[0] + log.dt))


def snapshot_every(log: SimLog, scenario: Scenario | None = None) -> int:
    """Samples between the formation snapshots drawn on the tracks.

    The scenario's ``[reference] snapshot_every_s`` when it has one (the
    paper's nominal-model figures), else the paper's 20 (ANSB) or 200 (NSB)
    iterations when that draws a readable number of snapshots, else about
    :data:`TARGET_SNAPSHOTS` over the run: a 0.1 s step with the paper's
    iteration counts would draw thousands of overlapping polygons.
    """
    ref = scenario.reference if scenario is not None else {}
    every_s = ref.get("snapshot_every_s")
    if isinstance(every_s, int | float) and every_s > 0:
        return max(1, round(float(every_s) / log.dt))
    paper = SNAPSHOT_EVERY.get(log.method, 20)
    if 3 <= log.n_steps / paper <= 4 * TARGET_SNAPSHOTS:
        return paper
    return max(1, log.n_steps // TARGET_SNAPSHOTS)


def plot_speeds(log: SimLog, *, ax: Axes | None = None, title: str | None = None) -> Figure:
    """Every vessel's planned speed against time (and its actual speed under a vessel model).

    Solid: the planned (expected) speed; thin dashed: what the vessel did,
    drawn only for a vessel model (the kinematic model sails the plan
    exactly, so the two would coincide). The dashed red line is the largest
    ``v_max`` of the fleet.
    """
    fig, ax = _axes(ax, (8.0, 3.6))
    planned = log.speed
    for i in range(len(log.vessel_names)):
        c = COLOURS[i % len(COLOURS)]
        ax.plot(log.time, planned[:, i], "-", color=c, lw=1.0, label=vessel_label(log, i, "planned"))
        if log.model != "kinematic":
            ax.plot(log.time, log.actual_speed[:, i], "--", color=c, lw=0.7, alpha=0.8,
                    label=vessel_label(log, i, "actual"))
    v_max = float(np.max(log.v_max))
    ax.axhline(v_max, ls="--", color="red", lw=1.0, label="maximum speed")
    top = max(float(planned.max()), float(log.actual_speed.max()), v_max)
    ax.set_ylim(0.0, 1.15 * top if top > 0 else 1.0)
    _time_limits(ax, log)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [m/s]")
    ax.grid(True, lw=0.3)
    # Outside the axes: with a line per vessel (two under a vessel model) a
    # legend inside would hide the curves it names.
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0)
    ax.set_title(title or f"{log.scenario}: speeds ({log.method.upper()}, {log.model} model)",
                 fontsize=10)
    return fig


def plot_rudders(log: SimLog, *, title: str | None = None) -> Figure:
    """Every vessel's rudder command against time, one panel per vessel (a vessel model's run).

    One panel each, on one time axis and one rudder scale, so that no
    vessel's trace hides another's and a vessel swinging its rudder from
    side to side shows as what it is.

    Raises:
        ValueError: the log has no rudder commands (a kinematic run, a live session).
    """
    if "rudder" not in log.command_names:
        raise ValueError(f"the log of {log.scenario!r} has no rudder commands (model {log.model!r})")
    rudder = np.degrees(log.command[:, :, list(log.command_names).index("rudder")])
    n = rudder.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(8.0, 0.9 + 0.85 * n), sharex=True, sharey=True,
                             layout="constrained", squeeze=False)
    limit = max(float(np.abs(rudder).max()), 1.0)
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(log.time, rudder[:, i], "-", color=COLOURS[i % len(COLOURS)], lw=0.8)
        ax.axhline(0.0, color="0.6", lw=0.5)
        ax.set_ylim(-1.1 * limit, 1.1 * limit)
        ax.set_ylabel(f"{log.vessel_names[i]}\n[deg]", fontsize=8)
        ax.grid(True, lw=0.3)
    _time_limits(axes[-1, 0], log)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title or f"{log.scenario}: rudder commands ({log.method.upper()}; + to starboard)",
                 fontsize=10)
    return fig


def plot_formation_error(log: SimLog, *, ax: Axes | None = None,
                         title: str | None = None) -> Figure:
    """Each vessel's distance to its desired formation point against time, and the fleet mean.

    The desired point is the fleet centre plus the vessel's slot offset
    (eq. 17), as in :func:`musv.metrics.formation_errors`.
    """
    fig, ax = _axes(ax, (7.0, 3.6))
    err = formation_errors(log)
    for i in range(len(log.vessel_names)):
        ax.plot(log.time, err[:, i], "-", color=COLOURS[i % len(COLOURS)], lw=0.9,
                label=vessel_label(log, i))
    ax.plot(log.time, err.mean(axis=1), "-", color="black", lw=1.6, label="fleet mean")
    _time_limits(ax, log)
    ax.set_ylim(0.0, None)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("formation error [m]")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=7, ncol=2)
    ax.set_title(title or f"{log.scenario}: formation error ({log.method.upper()})", fontsize=10)
    return fig


def obstacle_clearance(log: SimLog) -> FloatArray:
    """(T, N) [m] each vessel's distance to the boundary of its nearest obstacle (negative inside).

    From the logged boundary distances, so it holds for circles and polygons,
    fixed or moving; ``inf`` everywhere when there are no obstacles.
    """
    if len(log.obstacle_specs) == 0:
        return np.full(log.positions.shape[:2], np.inf)
    return log.obstacle_distance.min(axis=2)


def plot_obstacle_clearance(log: SimLog, *, ax: Axes | None = None,
                            title: str | None = None) -> Figure:
    """Each vessel's clearance to the nearest obstacle boundary against time.

    The solid grey line at 0 is the boundary; when every obstacle has the same
    influence margin ``r_in`` (the safe distance minus the radius), a dashed
    line marks it: avoidance acts below it.
    """
    fig, ax = _axes(ax, (7.0, 3.6))
    clear = obstacle_clearance(log)
    for i in range(len(log.vessel_names)):
        ax.plot(log.time, clear[:, i], "-", color=COLOURS[i % len(COLOURS)], lw=1.0,
                label=vessel_label(log, i))
    ax.axhline(0.0, color="0.35", lw=1.0, label="obstacle boundary")
    margins = np.array([float(o["influence_radius"]) for o in log.obstacle_specs])
    if margins.size and np.allclose(margins, margins[0]) and margins[0] > 0:
        ax.axhline(float(margins[0]), ls="--", color="red", lw=1.0,
                   label=f"influence margin ({margins[0]:g} m)")
    _time_limits(ax, log)
    ax.set_ylim(min(0.0, float(clear.min())) - 1.0, None)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("clearance to obstacle [m]")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=7, ncol=2)
    ax.set_title(title or f"{log.scenario}: obstacle clearance ({log.method.upper()})", fontsize=10)
    return fig


def plot_distances(log: SimLog, *, safe_distance: float | None = None,
                   title: str | None = None) -> Figure:
    """Nearest-neighbour separation (with the safe distance) above obstacle clearance.

    A panel is left out when it has nothing to show: separation needs two
    vessels, clearance needs an obstacle (a run with neither gets a note).
    """
    panels = [p for p, wanted in (("separation", log.positions.shape[1] >= 2),
                                  ("clearance", len(log.obstacle_specs) > 0)) if wanted]
    fig, axes = plt.subplots(max(1, len(panels)), 1, figsize=(7.0, 3.2 * max(1, len(panels))),
                             layout="constrained", squeeze=False)
    for ax, panel in zip(axes[:, 0], panels, strict=False):
        if panel == "separation":
            plot_separation(log, safe_distance=safe_distance, ax=ax,
                            title="distance to the nearest other vessel")
            _time_limits(ax, log)
        else:
            plot_obstacle_clearance(log, ax=ax, title="clearance to the nearest obstacle")
    if not panels:
        axes[0, 0].text(0.5, 0.5, "one vessel and no obstacles: no distances to show",
                        ha="center", va="center", transform=axes[0, 0].transAxes)
        axes[0, 0].set_axis_off()
    fig.suptitle(title or f"{log.scenario}: distances ({log.method.upper()})", fontsize=10)
    return fig


def save_formats(fig: Figure, out_dir: Path, stem: str,
                 formats: tuple[str, ...] = FORMATS) -> dict[str, Path]:
    """Write ``fig`` as ``out_dir/stem.<format>`` for each format, release it, return the paths."""
    files = {}
    try:
        for fmt in formats:
            path = out_dir / f"{stem}.{fmt}"
            # metadata Date=None: the SVG has no timestamp, so reruns give identical files.
            fig.savefig(path, dpi=PNG_DPI, metadata={"Date": None} if fmt == "svg" else None)
            files[fmt] = path
    finally:
        plt.close(fig)
    return files


def vessel_safe_distance(scenario: Scenario) -> float | None:
    """[m] the scenario's safe distance between vessels, if it avoids collisions."""
    params = scenario.guidance.params.get("collision_avoidance")
    return None if params is None else float(params.vessel_safe_distance_m)


#: Every figure of a run folder, in the order the report shows them.
RUN_FIGURES = ("paths", "speed-usv1", "speeds", "formation-error", "distances")


def write_run_figures(log: SimLog, scenario: Scenario, out_dir: str | Path,
                      formats: tuple[str, ...] = FORMATS,
                      stems: tuple[str, ...] = RUN_FIGURES) -> list[RunFigure]:
    """Write the figures of a run folder; return them in the order the report shows them.

    Files (each as PNG and SVG): ``paths`` (tracks with formation snapshots),
    ``speed-usv1`` (vessel 1's planned speed, and its actual speed under a
    vessel model), ``speeds`` (every vessel), ``formation-error`` and
    ``distances`` (separation and obstacle clearance).

    Args:
        log: the run.
        scenario: the scenario it ran (its safe distance, its snapshot spacing).
        out_dir: the run folder (created if missing).
        formats: file formats of each figure.
        stems: which of :data:`RUN_FIGURES` to draw (in the order of :data:`RUN_FIGURES`).
    """
    unknown = sorted(set(stems) - set(RUN_FIGURES))
    if unknown:
        raise ValueError(f"unknown run figure(s) {unknown}; expected some of {RUN_FIGURES}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    every = snapshot_every(log, scenario)
    method = log.method.upper()
    first = log.vessel_names[0] if log.vessel_names else "vessel 1"
    speed_what = "expected and actual speed" if log.model != "kinematic" else "expected speed"
    # Drawn one at a time, and only those asked for: each figure is released once written.
    specs = {
        "paths": (f"Tracks with the formation every {every * log.dt:g} s, obstacles and target",
                  lambda: plot_paths(log, formation_every=every, currents=scenario.environment, title=(
                      f"{log.scenario}: tracks ({method}; formation every {every * log.dt:g} s)"))),
        "speed-usv1": (f"{first}: {speed_what} against its maximum speed", lambda: plot_speed(log)),
        "speeds": ("Every vessel's speed", lambda: plot_speeds(log)),
        "formation-error": ("Distance of each vessel to its formation point",
                            lambda: plot_formation_error(log)),
        "distances": ("Separation between vessels and clearance to obstacles",
                      lambda: plot_distances(log, safe_distance=vessel_safe_distance(scenario))),
    }
    return [RunFigure(stem, specs[stem][0], save_formats(specs[stem][1](), out, stem, formats))
            for stem in RUN_FIGURES if stem in stems]
