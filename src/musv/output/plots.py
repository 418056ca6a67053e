"""Figures in the style of the paper: planned paths with formation snapshots, and speeds.

Tracks are drawn in one of two views (:data:`VIEWS`), equal scale:

* ``"chart"``, as a navigator's chart: ``x`` (north, or forward along the
  initial course) up and ``y`` (east, or to starboard) to the right, so that
  a heading turns clockwise on the page as on the water. ``musv run``'s
  figures and animation use it.
* ``"paper"``, as the paper's figures: ``x`` to the right and ``y`` up, so
  that the numbers read as in the paper. Starboard is then up the page: the
  picture is a chart seen from below (mirrored), and the axes say so. The
  reproduction's figures (``musv reproduce``) use it.

Every function takes an optional ``ax`` and returns the matplotlib
``Figure``; nothing is shown.
"""

from __future__ import annotations

import math
import textwrap

import matplotlib

matplotlib.use("Agg")  # files only; never open a window from the library

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402
from matplotlib.patches import Polygon as MplPolygon  # noqa: E402

from musv.disturbances import Disturbance  # noqa: E402
from musv.log import SimLog  # noqa: E402
from musv.obstacles import spec_moves  # noqa: E402

COLOURS = ("tab:blue", "tab:orange", "goldenrod", "tab:green", "tab:purple",
           "tab:red", "tab:brown", "tab:pink", "tab:gray", "tab:olive", "tab:cyan")
#: Fleets up to this size get a legend entry per vessel; a larger one's vessel
#: lines share one entry (a legend naming 150 vessels would fill the figure).
NAMED_UP_TO = 12
#: Formation snapshots in the paper's path figures: every 200 (NSB) or 20 (ANSB) iterations.
SNAPSHOT_EVERY = {"nsb": 200, "ansb": 20}
#: A fixed circle whose radius and margin are less than this share of the path
#: figure's longer side gets an inset zoomed on it (:func:`plot_paths`).
INSET_BELOW = 0.015
#: How tracks are drawn (the module docstring): a chart, or the paper's axes.
VIEWS = ("chart", "paper")
#: Each view's axis labels, (horizontal, vertical): they name the frame.
VIEW_LABELS = {"chart": ("east, y (to starboard) [m]", "north, x (forward) [m]"),
               "paper": ("x (forward, north) [m]", "y, to starboard [m]\n(chart mirrored)")}


def on_page(points: np.ndarray, view: str = "chart") -> np.ndarray:
    """``points`` (..., 2) ``(x, y)`` [m] as (horizontal, vertical) page coordinates of ``view``."""
    if view not in VIEWS:
        raise ValueError(f"view must be one of {VIEWS}, got {view!r}")
    points = np.asarray(points, dtype=float)
    return points[..., ::-1] if view == "chart" else points


def label_axes(ax: Axes, view: str = "chart") -> None:
    """The axis labels of ``view``, which name the frame."""
    horizontal, vertical = VIEW_LABELS[view]
    ax.set_xlabel(horizontal)
    ax.set_ylabel(vertical)


def vessel_label(log: SimLog, i: int, what: str = "") -> str | None:
    """Legend label of vessel ``i``'s line (``what``: e.g. ``"planned"``).

    ``None`` when a large fleet's lines share the first one's entry.
    """
    if len(log.vessel_names) <= NAMED_UP_TO:
        name = log.vessel_names[i]
    elif i == 0:
        name = f"{log.vessel_names[0]}-{log.vessel_names[-1]}"
    else:
        return None
    return f"{name} {what}".strip()


def chart_box(width: float, height: float) -> tuple[float, float]:
    """The size [in] of the box for a chart ``width`` x ``height`` [m] at equal scale.

    About 40 square inches in the chart's own proportions, no side longer
    than 10 in, so that a long narrow track is not drawn in a wide figure that
    is mostly blank; no side shorter than 1.8 in either (room for the axis's
    label), so that a chart over 5.6 times as long as it is wide is widened
    (:func:`plot_paths` widens its limits to match).
    """
    aspect = max(width, 1e-9) / max(height, 1e-9)
    box_w, box_h = math.sqrt(40.0 * aspect), math.sqrt(40.0 / aspect)
    if box_w > 10.0:
        box_w, box_h = 10.0, 10.0 / aspect
    if box_h > 10.0:
        box_w, box_h = 10.0 * aspect, 10.0
    return max(box_w, 1.8), max(box_h, 1.8)


def page_size(width: float, height: float, legend: float = 2.6) -> tuple[float, float]:
    """A figure size [in] for a chart ``width`` x ``height`` [m] (:func:`chart_box`), with its legend beside.

    ``legend`` [in] is the room beside the chart for the legend and the axis labels.
    """
    box_w, box_h = chart_box(width, height)
    return box_w + legend, box_h + 1.1


def _axes(ax: Axes | None, size: tuple[float, float]) -> tuple[Figure, Axes]:
    if ax is not None:
        return ax.figure, ax
    fig, ax = plt.subplots(figsize=size, layout="constrained")
    return fig, ax


def formation_order(slot_offsets: np.ndarray) -> np.ndarray:
    """Vessel indices ordered around the formation centre, to draw its outline."""
    return np.argsort(np.arctan2(slot_offsets[:, 1], slot_offsets[:, 0]))


def plot_paths(log: SimLog, *, formation_every: int = 20, ax: Axes | None = None,
               title: str | None = None, view: str = "chart",
               currents: Disturbance | None = None) -> Figure:
    """Planned paths, the formation every ``formation_every`` samples, obstacles and target.

    As Figs. 7, 9, 11, 13, 15 and 17 of the paper: each vessel's path in
    colour, the formation as a dotted black polygon at regular intervals, the
    obstacle (filled) with its safe distance (dashed), and the target; drawn
    in ``view`` (:data:`VIEWS`). ``currents`` (the scenario's
    ``environment``): its current regions shaded, each with an arrow of its
    set and drift, and a uniform current named in the legend.
    """
    p = on_page(log.positions, view)
    path = None if log.path_points is None else on_page(log.path_points, view)
    # Frame the fleet's paths, the target and the fixed obstacles; a moving
    # obstacle's track may run far beyond and is left to be clipped.
    box = np.array([[-1.0, -1.0], [1.0, 1.0]])
    fixed = [on_page(np.asarray(o["vertices"], dtype=float), view) if o["shape"] == "polygon" else
             on_page(np.asarray(o["centre"], dtype=float), view) + o["radius"] * box
             for o in log.obstacle_specs if not spec_moves(o)]
    extent = np.vstack([p.reshape(-1, 2), on_page(log.waypoints, view), *fixed,
                        *(() if path is None else (path,))])
    lo, hi = extent.min(axis=0), extent.max(axis=0)
    # Each side padded for its own length (6 %), at least 2 % of the longer side
    # and 5 m: one pad for both, 8 % of the longer, left a long narrow track's
    # chart up to 40 % blank across it.
    span = hi - lo
    pad = np.maximum(np.maximum(0.06 * span, 0.02 * float(np.max(span))), 5.0)
    lo, hi = lo - pad, hi + pad
    # Limits in the proportions of the chart's box, widened about their middle
    # where the box had to be (chart_box), so that the box is all chart.
    box_w, box_h = chart_box(*(hi - lo))
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    half = np.maximum(half, half[::-1] * np.array([box_w / box_h, box_h / box_w]))
    lo, hi = mid - half, mid + half
    owned = ax is None
    fig, ax = _axes(ax, page_size(*(hi - lo)))
    loops = [np.append(o, o[0]) for o in (formation_order(off) for off in log.leg_offsets)]
    # A moving obstacle is drawn where it came closest to the fleet, with the
    # formation at that sample, so that the chart shows the encounter.
    movers = [k for k, o in enumerate(log.obstacle_specs) if spec_moves(o)]
    closest = {k: int(np.argmin(log.obstacle_distance[:, :, k].min(axis=1))) for k in movers}
    snapshots = sorted({*range(0, log.n_steps, max(1, formation_every)), log.n_steps - 1, *closest.values()})
    every_s = f"every {formation_every * log.dt:g} s" if log.dt > 0 else f"every {formation_every} samples"
    for n, k in enumerate(snapshots):
        loop = loops[int(log.leg[k])]  # the outline of the leg's own formation
        ax.plot(p[k, loop, 0], p[k, loop, 1], ":", color="black", lw=0.7, zorder=1,
                label=f"formation, {every_s}" if n == 0 else None)
    for i in range(len(log.vessel_names)):
        c = COLOURS[i % len(COLOURS)]
        ax.plot(p[:, i, 0], p[:, i, 1], "-", color=c, lw=1.2, label=vessel_label(log, i), zorder=2)
        ax.plot(p[0, i, 0], p[0, i, 1], "o", color=c, ms=4, zorder=3)
    # One legend entry for the starts, drawn in each vessel's colour.
    ax.plot([], [], "o", color="0.3", ms=4, label="start")
    first_fixed = next((k for k, o in enumerate(log.obstacle_specs) if not spec_moves(o)), None)
    ships = {int(ship["obstacle"]): str(ship["name"]) for ship in log.traffic}  # [[traffic]]
    first_mover = next((k for k in movers if k not in ships), None)
    for k, o in enumerate(log.obstacle_specs):
        at = closest.get(k, -1)
        draw_obstacle(ax, o, log.obstacle_centres[:, k], view,
                      label=k in (first_fixed, first_mover) or k in ships,
                      at=at, when=float(log.time[at]) if k in closest else None, name=ships.get(k))
    if currents is not None:
        draw_currents(ax, currents, lo, hi, view)
    for k, wp in enumerate(on_page(log.waypoints[:-1], view)):
        ax.plot(*wp, "D", color="red", ms=5, zorder=4, label="waypoints" if k == 0 else None)
    if path is not None:
        ax.plot(path[:, 0], path[:, 1], "--", color="0.45", lw=0.9, zorder=1, label="centre's path")
    ax.plot(*on_page(log.target, view), "*", color="red", ms=12, label="target", zorder=4)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    label_axes(ax, view)
    ax.grid(True, lw=0.3)
    if owned:
        _inset_at_obstacle(ax, log, p, lo, hi, view, (box_w, box_h))
    # Beside the chart, where it hides no track and no start.
    legend = ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, borderaxespad=0.0)
    every = f"formation every {formation_every} iterations"
    text = title or f"{log.scenario}: planned paths ({log.method.upper()}; {every})"
    if owned:
        width, height = fig.get_size_inches()
        # Room beside the chart for the legend's longest label (about 0.07 in a
        # character at 8 pt, 0.6 in for its handle and the padding) and the y
        # axis's label and ticks (0.8 in), so that the legend never crowds the
        # chart; below a legend taller than the chart (about 0.17 in a row); and
        # for a title wrapped to the page's width.
        labels = [t.get_text() for t in legend.get_texts()]
        width += 0.07 * max(map(len, labels), default=0) + 0.6 + 0.8 - 2.6
        lines = textwrap.wrap(text, width=max(20, int(width / 0.08)))
        fig.set_size_inches(width, max(height, 0.17 * len(labels) + 0.6) + 0.17 * (len(lines) - 1))
        # Over the whole figure, chart and legend: over a narrow chart alone it would be cut.
        fig.suptitle("\n".join(lines), fontsize=10)
    else:
        ax.set_title(text, fontsize=10)
    return fig


def _inset_at_obstacle(ax: Axes, log: SimLog, p: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                       view: str, box: tuple[float, float]) -> None:
    """An inset zoomed on the fixed circle the fleet came closest to, when it is too small to read.

    A circle whose reach (radius and margin) is under :data:`INSET_BELOW` of
    the chart's longer side (the paper's 20 m obstacle on condition 3's 2 km
    chart) is a dot; the inset shows the tracks round it at a scale where
    the avoidance can be seen. It goes in the corner of the chart that hides
    the fewest track points, and only where the chart's box leaves it at
    least 1.2 in a side.
    """
    span = float(np.max(hi - lo))
    small = [k for k, o in enumerate(log.obstacle_specs)
             if o["shape"] == "circle" and not spec_moves(o)
             and o["radius"] + o["influence_radius"] < INSET_BELOW * span]
    side = 0.34 * min(box)  # [in], square
    if not small or side < 1.2:
        return
    k = min(small, key=lambda j: float(log.obstacle_distance[:, :, j].min()))
    o = log.obstacle_specs[k]
    centre = on_page(np.asarray(o["centre"], dtype=float), view)
    half = 3.0 * (o["radius"] + o["influence_radius"])  # the window's half side [m]
    w, h = side / box[0], side / box[1]  # in axes fractions
    points = p.reshape(-1, 2)

    def hidden(corner: tuple[float, float]) -> int:
        low = lo + np.array(corner) * (hi - lo)
        high = low + np.array([w, h]) * (hi - lo)
        # The inset must not hide what it magnifies: its window is ruled out, whatever else is hidden.
        if np.all((centre + half > low) & (centre - half < high)):
            return 10**9
        return int(np.all((points >= low) & (points <= high), axis=1).sum())

    corner = min(((0.02, 0.02), (0.98 - w, 0.02), (0.02, 0.98 - h), (0.98 - w, 0.98 - h)), key=hidden)
    inset = ax.inset_axes((corner[0], corner[1], w, h))
    for i in range(len(log.vessel_names)):
        inset.plot(p[:, i, 0], p[:, i, 1], "-", color=COLOURS[i % len(COLOURS)], lw=1.0)
    draw_obstacle(inset, o, log.obstacle_centres[:, k], view)
    inset.set_xlim(centre[0] - half, centre[0] + half)
    inset.set_ylim(centre[1] - half, centre[1] + half)
    inset.set_aspect("equal", adjustable="box")
    inset.tick_params(labelsize=6)
    inset.grid(True, lw=0.3)
    inset.set_title(f"at obstacle {k + 1}", fontsize=7, pad=2)
    ax.indicate_inset_zoom(inset, edgecolor="0.3")


def draw_currents(ax: Axes, currents: Disturbance, lo: np.ndarray, hi: np.ndarray,
                  view: str = "chart") -> None:
    """Current regions shaded, each with an arrow of its current, and a uniform current in the legend.

    Args:
        ax: the axes to draw on.
        currents: the scenario's environment.
        lo: (2,) the page's lower limits; a region's arrow is put inside them.
        hi: (2,) the page's upper limits.
        view: one of :data:`VIEWS`.
    """
    from shapely import Polygon as ShapelyPolygon
    from shapely import box as shapely_box

    length = 0.08 * float(np.max(hi - lo))  # the arrows' length on the page [m]
    page = shapely_box(lo[0], lo[1], hi[0], hi[1])
    for n, region in enumerate(currents.regions):
        outline = on_page(np.asarray(region.vertices, dtype=float), view)
        ax.add_patch(MplPolygon(outline, closed=True, color="tab:cyan", alpha=0.15, lw=0, zorder=0,
                                label="current region" if n == 0 else None))
        seen = ShapelyPolygon(outline).intersection(page)
        velocity = on_page(np.asarray(region.velocity, dtype=float), view)
        speed = float(np.hypot(*velocity))
        if seen.is_empty or speed == 0.0:
            continue
        point = seen.representative_point()
        tail = np.array([point.x, point.y]) - 0.5 * length * velocity / speed
        ax.annotate("", xy=tuple(tail + length * velocity / speed), xytext=tuple(tail),
                    arrowprops={"arrowstyle": "->", "color": "tab:blue", "lw": 1.2}, zorder=1)
        ax.annotate(f"{speed:.2g} m/s", xy=tuple(tail + 0.5 * length * velocity / speed), xytext=(0, 3),
                    textcoords="offset points", fontsize=7, color="tab:blue", ha="center", va="bottom",
                    zorder=1, bbox={"fc": "white", "ec": "none", "alpha": 0.7, "pad": 0.5})
    # A uniform current has no place to be drawn: the legend names it, the bearing
    # measured from x toward y (a compass bearing when x is north).
    vx, vy = currents.current
    if (vx, vy) != (0.0, 0.0):
        bearing = math.degrees(math.atan2(vy, vx)) % 360.0
        ax.plot([], [], " ", label=f"current {math.hypot(vx, vy):.2g} m/s toward {bearing:03.0f} deg"
                + (" elsewhere" if currents.regions else ""))


def draw_obstacle(ax: Axes, obstacle: dict, centres: np.ndarray, view: str = "chart", *,
                  label: bool = False, at: int = -1, when: float | None = None,
                  name: str | None = None) -> None:
    """An obstacle (filled) and its influence margin (dashed); a moving one's track too.

    Args:
        ax: the axes to draw on.
        obstacle: the fields of :class:`musv.obstacles.Obstacle`.
        centres: (T, 2) [m] its centre at each logged sample.
        view: one of :data:`VIEWS`.
        label: give the legend its entries (the obstacle, its margin, a
            moving one's track and where it is drawn); for one obstacle of
            each kind, so that the legend names each once.
        at: the sample at which a moving circle is drawn (the last by default).
        when: that sample's time [s], named in the legend.
        name: a ship's name (``[[traffic]]``): the legend names it, its
            track and its safe domain (the circle's margin) after it.
    """
    margin = obstacle["influence_radius"]
    moves = obstacle["shape"] != "polygon" and spec_moves(obstacle)
    body = ((name or "moving obstacle") + ("" if when is None else f" at t = {when:.0f} s (closest)")
            if moves else "obstacle")
    margin_text = f"{name}'s safe domain" if name else "its influence margin"
    body_label, margin_label = (body, margin_text) if label else (None, None)
    if obstacle["shape"] == "polygon":
        from shapely import Polygon as ShapelyPolygon

        outline = np.asarray(obstacle["vertices"], dtype=float)
        ax.add_patch(MplPolygon(on_page(outline, view), closed=True, color="0.35", alpha=0.6, zorder=0,
                                label=body_label))
        if margin > 0:
            ring = on_page(np.asarray(ShapelyPolygon(outline).buffer(margin).exterior.coords), view)
            ax.plot(ring[:, 0], ring[:, 1], "--", color="0.35", lw=0.8, zorder=0, label=margin_label)
        return
    r = obstacle["radius"]
    centres = on_page(centres, view)
    if moves:
        # Dash-dot: the formation snapshots are the dotted lines.
        ax.plot(centres[:, 0], centres[:, 1], "-.", color="0.35", lw=0.9, zorder=0,
                label=(f"{name}'s track" if name else "moving obstacle's track") if label else None)
        known = centres[np.isfinite(centres).all(axis=1)]  # an AIS ship: only while it was heard
        if len(known):
            ax.add_patch(Circle(tuple(known[0]), r, fill=False, color="0.35", lw=0.8, zorder=0))
    cx, cy = centres[at]
    ax.add_patch(Circle((cx, cy), r, color="0.35", alpha=0.6, zorder=0, label=body_label))
    if margin > 0:
        # A line, not a patch, for the legend's sake: it shows a dashed line, as drawn.
        theta = np.linspace(0.0, 2.0 * np.pi, 181)
        ax.plot(cx + (r + margin) * np.cos(theta), cy + (r + margin) * np.sin(theta), "--",
                color="0.35", lw=0.8, zorder=0, label=margin_label)


def plot_speed(log: SimLog, *, vessel: int = 0, ax: Axes | None = None,
               title: str | None = None) -> Figure:
    """Planned (expected) speed of one vessel against time, with its ``v_max`` line.

    As Figs. 8, 10, 12, 14, 16 and 18 of the paper (USV 1 by default); with
    vessel dynamics the actual speed is drawn too (Figs. 21, 23, 25, 27).
    """
    fig, ax = _axes(ax, (7.0, 3.6))
    top = float(log.speed[:, vessel].max())
    if log.model != "kinematic":  # Figs. 21, 23, 25, 27: expected against actual
        # Wide and pale beneath, so that the expected speed drawn over it stays in sight.
        ax.plot(log.time, log.actual_speed[:, vessel], "-", color="tab:green", lw=2.4, alpha=0.55,
                label="actual speed", zorder=2)
        top = max(top, float(log.actual_speed[:, vessel].max()))
    ax.plot(log.time, log.speed[:, vessel], "-", color="tab:blue", lw=1.0, label="expected speed", zorder=3)
    ax.axhline(log.v_max[vessel], ls="--", color="red", lw=1.0, label="maximum speed")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [m/s]")
    ax.set_xlim(log.time[0], max(log.time[-1], log.time[0] + log.dt))
    ax.set_ylim(0.0, 1.15 * max(top, float(log.v_max[vessel])))
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=8)
    name = log.vessel_names[vessel]
    ax.set_title(title or f"{log.scenario}: expected speed of {name} ({log.method.upper()})",
                 fontsize=10)
    return fig


def plot_separation(log: SimLog, *, safe_distance: float | None = None, ax: Axes | None = None,
                    title: str | None = None) -> Figure:
    """Each vessel's distance to its nearest other vessel against time, with the safe distance."""
    fig, ax = _axes(ax, (7.0, 3.6))
    p = log.positions
    d = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=-1)
    n = p.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    nearest = d.min(axis=2)
    for i in range(n):
        # Two vessels nearest each other share one curve: each later one is drawn
        # thinner over the one before, so that both stay in sight.
        width = 1.0 + 0.45 * (n - 1 - i) if n <= NAMED_UP_TO else 1.0
        ax.plot(log.time, nearest[:, i], "-", color=COLOURS[i % len(COLOURS)], lw=width,
                label=vessel_label(log, i))
    if safe_distance is not None:
        ax.axhline(safe_distance, ls="--", color="red", lw=1.0, label="safe distance")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance to nearest USV [m]")
    ax.set_ylim(0.0, None)
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=8, ncol=2)
    ax.set_title(title or f"{log.scenario}: separation ({log.method.upper()})", fontsize=10)
    return fig


def save(fig: Figure, path: str) -> None:
    """Write ``fig`` to ``path`` (format from the suffix) and release it."""
    fig.savefig(path, dpi=130)
    plt.close(fig)
