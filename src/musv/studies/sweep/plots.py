"""Figures of a sweep: outcome against each swept parameter.

One PNG per swept column (and per method, when several are swept): success
rate with its Wilson 95 % interval, then box plots with every run drawn as a
point of the sailing time (runs that arrived) and the formation RMS error.
Gridded values are one group each; random values are grouped into
equal-count bins (:func:`musv.studies.sweep.table.group_by`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only; never open a window

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from musv.studies.sweep.spec import SweepSpec  # noqa: E402
from musv.studies.sweep.table import Group, Swept, group_by, method_groups, stats, swept  # noqa: E402


def _distribution(ax: Axes, groups: Sequence[Group], values: list[list[float]], ylabel: str,
                  empty: str) -> None:
    """Box plots of ``values`` per group, each run a jittered point over its box."""
    rng = np.random.default_rng(0)  # fixed jitter: the same table gives the same figure
    for k, v in enumerate(values):
        if not v:
            ax.text(k, 0.5, empty, transform=ax.get_xaxis_transform(), ha="center", va="center",
                    fontsize=8, color="0.4")
            continue
        ax.boxplot([v], positions=[k], widths=0.5, showfliers=False, manage_ticks=False,
                   medianprops={"color": "tab:red"})
        ax.plot(k + rng.uniform(-0.15, 0.15, len(v)), v, ".", color="tab:blue", alpha=0.5, ms=4)
    ax.set_ylabel(ylabel)
    ax.grid(True, axis="y", lw=0.3)
    ax.set_xlim(-0.6, len(groups) - 0.4)


def plot_against(groups: Sequence[Group], column: Swept, title: str) -> Figure:
    """Success rate, sailing time and formation RMS error against one swept column."""
    fig, (a_rate, a_time, a_form) = plt.subplots(
        3, 1, figsize=(max(6.0, 0.9 * len(groups) + 3.0), 8.0), sharex=True, layout="constrained")
    x = np.arange(len(groups))
    s = [stats(g.rows) for g in groups]
    rate = np.array([st.rate for st in s])
    lo = np.array([st.ci[0] for st in s])
    hi = np.array([st.ci[1] for st in s])
    yerr = np.maximum(0.0, [rate - lo, hi - rate])  # >= 0 despite rounding at 0 and 100 %
    a_rate.errorbar(x, rate, yerr=yerr, fmt="o-", color="tab:green", capsize=4,
                    label="success rate, Wilson 95 % interval")
    for k, st in enumerate(s):
        a_rate.annotate(f"{st.successes}/{st.runs}", (k, hi[k] if math.isfinite(hi[k]) else 0.0),
                        textcoords="offset points", xytext=(0, 4), ha="center", fontsize=7)
    a_rate.set_ylim(-0.05, 1.15)
    a_rate.set_ylabel("success rate")
    a_rate.grid(True, axis="y", lw=0.3)
    a_rate.legend(loc="lower left", fontsize=7)
    ok = [[r for r in g.rows if not r["error"]] for g in groups]
    _distribution(a_time, groups, [[r["sailing_time_s"] for r in rows if r["completed"]]
                                   for rows in ok], "sailing time [s]", "none arrived")
    _distribution(a_form, groups, [[r["formation_rms_error_m"] for r in rows
                                    if math.isfinite(r["formation_rms_error_m"])] for rows in ok],
                  "formation RMS error [m]", "no run")
    a_form.set_xticks(x, [g.label for g in groups], rotation=30 if column.continuous else 0,
                      fontsize=8)
    a_form.set_xlabel(column.label + (" (equal-count bins)" if column.continuous else ""))
    a_rate.set_title(title, fontsize=10)
    return fig


def write_plots(spec: SweepSpec, rows: Sequence[Mapping[str, Any]], folder: Path) -> list[Path]:
    """One figure per swept column (and method), ``<column>[-<method>].png`` in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    others = [c.name for c in swept(spec)]
    for column in swept(spec):
        for method, subset in method_groups(spec, rows, column):
            groups = group_by(subset, column)
            if not groups:
                continue
            pooled = [n for n in others if n != column.name and n != "method"]
            title = (f"{spec.name}: {column.name}" + ("" if method is None else f", {method.upper()}")
                     + f", {len(subset)} runs"
                     + (f"\npooled over {', '.join(pooled)}" if pooled else ""))
            fig = plot_against(groups, column, title)
            path = folder / f"{column.name}{'' if method is None else '-' + method}.png"
            fig.savefig(path, dpi=110)
            plt.close(fig)
            written.append(path)
    return written
