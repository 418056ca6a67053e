"""Vector graphs in the style of the paper's Figs. 2-3, one vessel at one instant.

A figure has two panels for one priority order, drawn in velocity space with
the vessel at the origin (x to the right, y up, as the project's other
figures): on the left the paper's vector-graph fusion, on the right the plan
the engine computes (see :mod:`musv.studies.priority.vector_graph`). In each:

* each behaviour's own velocity ``v_k`` (eq. 8), dashed, from the origin;
* its contribution after projection into the null space above it, solid,
  head to tail from the previous partial sum, so the chain ends at the fused
  velocity (as Fig. 3 adds ``N_c v_f`` at the tip of ``v_c``);
* the null space of the highest acting behaviour (vector graph only): the
  line normal to its velocity;
* the fused velocity, black;
* dotted rays toward the desired formation point ``x_f`` and the goal.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # files only, as musv.output.plots

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from musv.studies.priority.vector_graph import InstantFusion  # noqa: E402

#: One colour per behaviour kind, stable across figures (others cycle below).
KIND_COLOURS = {"collision_avoidance": "tab:red", "target_reaching": "tab:blue",
                "formation": "tab:green"}
_SPARE = ("tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive")

PANEL_TITLES = {
    "vector_graph": "vector graph (II.B, Figs. 2-3):\nnull space of each higher velocity, no speed bound",
    "engine": "engine plan: eq. 4 with the tasks' Jacobians{bound}",
}


def kind_colour(kind: str, kinds: tuple[str, ...]) -> str:
    """The colour of behaviour ``kind`` among ``kinds``."""
    if kind in KIND_COLOURS:
        return KIND_COLOURS[kind]
    others = [k for k in kinds if k not in KIND_COLOURS]
    return _SPARE[others.index(kind) % len(_SPARE)]


def _arrow(ax: Axes, start: np.ndarray, vec: np.ndarray, colour: str, *, lw: float,
           ls: str = "-", label: str | None = None, z: int = 3) -> None:
    if np.hypot(*vec) <= 1e-12:
        return
    ax.annotate("", xy=tuple(start + vec), xytext=tuple(start),
                arrowprops={"arrowstyle": "-|>", "color": colour, "lw": lw, "ls": ls,
                            "shrinkA": 0, "shrinkB": 0, "mutation_scale": 12}, zorder=z)
    if label is not None:
        ax.plot([], [], ls=ls, color=colour, lw=lw, label=label)


def _panel(ax: Axes, f: InstantFusion, vessel: int, bounded: bool) -> None:
    kinds = f.kinds
    own = f.own[vessel]
    contrib = f.contribution[vessel]
    fused = f.fused[vessel]
    to_xf = f.formation_points[vessel] - f.positions[vessel]
    to_goal = f.goals[vessel] - f.positions[vessel]
    vectors = [own[k] for k in range(len(kinds))] + [fused]
    reach = max([float(np.hypot(*v)) for v in vectors] + [1e-3]) * 1.25
    ax.axhline(0.0, color="0.85", lw=0.6, zorder=0)
    ax.axvline(0.0, color="0.85", lw=0.6, zorder=0)
    top = next((k for k in range(len(kinds)) if f.active[vessel, k] and np.hypot(*own[k]) > 1e-12),
               None)
    if f.fusion == "vector_graph" and top is not None and top < len(kinds) - 1:
        u = own[top] / np.hypot(*own[top])
        normal = np.array([-u[1], u[0]]) * reach
        ax.plot([-normal[0], normal[0]], [-normal[1], normal[1]], "-", color="0.6", lw=0.8,
                zorder=1, label=f"null space of {kinds[top]}")
    for direction, name, marker in ((to_xf, "desired formation point", "s"), (to_goal, "goal", "*")):
        d = float(np.hypot(*direction))
        if d <= 1e-12:
            continue  # on the point: no direction to draw
        tip = direction / d * reach * 0.92
        ax.plot([0.0, tip[0]], [0.0, tip[1]], ":", color="0.25", lw=1.0, zorder=1)
        ax.plot(*tip, marker, color="0.25", ms=7, zorder=2, label=f"toward {name} ({d:.1f} m away)")
    running = np.zeros(2)
    for k, kind in enumerate(kinds):
        colour = kind_colour(kind, kinds)
        if not f.active[vessel, k]:
            ax.plot([], [], ls="none", label=f"{kind}: inactive")
            continue
        _arrow(ax, np.zeros(2), own[k], colour, lw=1.2, ls="--",
               label=f"v of {kind} ({np.hypot(*own[k]):.2f} m/s)", z=2)
        size = float(np.hypot(*contrib[k]))
        passes = "" if size > 1e-9 or np.hypot(*own[k]) <= 1e-9 else ": nothing passes"
        _arrow(ax, running, contrib[k], colour, lw=2.2, z=3)
        ax.plot([], [], "-", color=colour, lw=2.2,
                label=f"contribution of {kind} ({size:.2f} m/s{passes})")
        running = running + contrib[k]
    _arrow(ax, np.zeros(2), fused, "black", lw=2.6, z=4)
    ax.plot([], [], "-", color="black", lw=2.6, label=f"fused ({np.hypot(*fused):.2f} m/s)")
    ax.plot(0.0, 0.0, "o", color="black", ms=4, zorder=5)
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_aspect("equal")
    ax.set_xlabel("v_x [m/s]")
    ax.set_ylabel("v_y [m/s]")
    ax.grid(True, lw=0.3)
    a_f = f.angle_to_formation_point_deg[vessel]
    a_g = f.angle_to_goal_deg[vessel]
    title = PANEL_TITLES[f.fusion].format(bound=", speed bound" if bounded else "")
    ax.set_title(f"{title}\nangle to formation point {a_f:.1f} deg, to goal {a_g:.1f} deg",
                 fontsize=8.5)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=1, fontsize=7, frameon=False)


def plot_vector_graph(fusions: tuple[InstantFusion, ...], vessel: int, vessel_name: str,
                      *, bounded: bool) -> Figure:
    """Draw one order at one instant for one vessel: vector graph and engine plan side by side.

    Args:
        fusions: the order's fusions at one state (``"vector_graph"``, ``"engine"``).
        vessel: 0-based vessel.
        vessel_name: its label ("USV1").
        bounded: whether the engine applies the ANSB speed bound (named in the title).

    Returns:
        The figure (not shown, not saved).
    """
    fig, axes = plt.subplots(1, len(fusions), figsize=(5.8 * len(fusions), 8.0), layout="constrained",
                             squeeze=False)
    for ax, f in zip(axes[0], fusions, strict=True):
        _panel(ax, f, vessel, bounded)
    first = fusions[0]
    fig.suptitle(f"{vessel_name} at t = {first.time_s:.0f} s, priority "
                 f"{first.candidate.label}", fontsize=10)
    return fig


def save_figure(fig: Figure, path: str) -> None:
    """Write ``fig`` to ``path`` with the legends below the panels included, and release it."""
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)
