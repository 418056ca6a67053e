r"""Files written by ``musv priority``: the ranked table, the instantaneous table, the graphs.

Everything written is a function of the analysis alone (no dates, no run
times), with fixed number formats and ``\n`` line ends, so the same scenario
and options give the same bytes.

* ``ranking.md``, ``ranking.csv``: one row per candidate, best first.
* ``instantaneous.csv``: one row per sampled state, candidate, fusion and vessel.
* ``vector-graph-<order>.png``: the start of the run, one vessel, per order.
* ``recommendation.txt``: the recommendation line.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from musv.studies.priority.analysis import PriorityAnalysis, RankedRun
from musv.studies.priority.vector_graph import InstantFusion


def fmt(value: float, digits: int) -> str:
    """``value`` with ``digits`` decimals; empty for NaN (undefined)."""
    value = float(value)
    if math.isnan(value):
        return ""
    out = f"{value:.{digits}f}"
    return "0" + out[2:] if out.startswith("-0") and float(out) == 0.0 else out


RANKING_COLUMNS = (
    "rank", "candidate", "fusion", "order", "safe", "arrived", "within_speed_bound",
    "sailing_time_s", "time_to_form_up_s", "formation_iae_m_s", "min_inter_vessel_distance_m",
    "closest_pair", "min_obstacle_clearance_m", "speed_bound_violations", "max_expected_speed_mps",
    "score_s", "verdict",
)


def ranking_rows(ranked: Sequence[RankedRun]) -> list[list[str]]:
    """The ranked table as strings, in :data:`RANKING_COLUMNS`."""
    rows = []
    for r in ranked:
        run = r.run
        c = run.candidate
        rows.append([
            str(r.rank), c.label, c.fusion, ">".join(c.order), str(r.safe).lower(),
            str(run.arrived).lower(), str(r.within_bound).lower(), fmt(run.sailing_time_s, 1),
            fmt(run.time_to_form_up_s, 1), fmt(run.formation_iae_m_s, 1),
            fmt(run.min_inter_vessel_distance_m, 3),
            "-".join(f"USV{i}" for i in run.closest_pair), fmt(run.min_obstacle_clearance_m, 3),
            str(run.speed_bound_violations), fmt(run.max_expected_speed_mps, 3), fmt(r.score_s, 1),
            r.verdict,
        ])
    return rows


def _csv(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def ranking_csv(analysis: PriorityAnalysis) -> str:
    """Text of ``ranking.csv``."""
    return _csv(RANKING_COLUMNS, ranking_rows(analysis.ranked))


def instantaneous_header(kinds: Sequence[str]) -> list[str]:
    """Columns of ``instantaneous.csv``; per-behaviour columns in the scenario's order."""
    head = ["time_s", "sample", "vessel", "candidate", "fusion", "fused_vx_mps", "fused_vy_mps",
            "fused_speed_mps", "angle_to_formation_point_deg", "angle_to_goal_deg",
            "distance_to_formation_point_m", "distance_to_goal_m", "speed_bound_applied"]
    for kind in kinds:
        head += [f"{kind}_active", f"{kind}_vx_mps", f"{kind}_vy_mps",
                 f"{kind}_contribution_vx_mps", f"{kind}_contribution_vy_mps"]
    return head


def instantaneous_rows(instants: Sequence[InstantFusion], kinds: Sequence[str],
                       vessel_names: Sequence[str]) -> list[list[str]]:
    """One row per (state, candidate, fusion, vessel), as strings."""
    rows = []
    for f in instants:
        a_f = f.angle_to_formation_point_deg
        a_g = f.angle_to_goal_deg
        speed = f.speed_mps
        d_f = np.hypot(*(f.formation_points - f.positions).T)
        d_g = np.hypot(*(f.goals - f.positions).T)
        for i, name in enumerate(vessel_names):
            row = [fmt(f.time_s, 1), str(f.sample), name, f.candidate.label, f.fusion,
                   fmt(f.fused[i, 0], 5), fmt(f.fused[i, 1], 5), fmt(speed[i], 5), fmt(a_f[i], 3),
                   fmt(a_g[i], 3), fmt(d_f[i], 3), fmt(d_g[i], 3),
                   str(bool(f.bound_applied[i])).lower()]
            for kind in kinds:
                k = f.kinds.index(kind)
                row += [str(bool(f.active[i, k])).lower(), fmt(f.own[i, k, 0], 5),
                        fmt(f.own[i, k, 1], 5), fmt(f.contribution[i, k, 0], 5),
                        fmt(f.contribution[i, k, 1], 5)]
            rows.append(row)
    return rows


def instantaneous_csv(analysis: PriorityAnalysis) -> str:
    """Text of ``instantaneous.csv``."""
    names = [v.name for v in analysis.scenario.vessels]
    return _csv(instantaneous_header(analysis.behaviours),
                instantaneous_rows(analysis.instants, analysis.behaviours, names))


def _markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell or "-" for cell in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def ranking_table_md(ranked: Sequence[RankedRun]) -> str:
    """The ranked table in markdown (the columns a reader compares)."""
    header = ["rank", "candidate", "safe", "arrived", "sailing time (s)", "formed up (s)",
              "formation IAE (m s)", "closest vessels (m)", "obstacle clearance (m)",
              "v_max violations", "score (s)", "verdict"]
    rows = [[str(r.rank), r.run.candidate.label, "yes" if r.safe else "**no**",
             "yes" if r.run.arrived else "no", fmt(r.run.sailing_time_s, 0),
             fmt(r.run.time_to_form_up_s, 0), fmt(r.run.formation_iae_m_s, 0),
             fmt(r.run.min_inter_vessel_distance_m, 2), fmt(r.run.min_obstacle_clearance_m, 2),
             str(r.run.speed_bound_violations), fmt(r.score_s, 0), r.verdict] for r in ranked]
    return _markdown(header, rows)


def start_of_run(analysis: PriorityAnalysis) -> tuple[InstantFusion, ...]:
    """The fusions at the first sampled state (t = 0), in candidate order."""
    first = analysis.instants[0].sample
    return tuple(f for f in analysis.instants if f.sample == first)


def start_table_md(analysis: PriorityAnalysis) -> str:
    """Angles at the start of the run, for the drawn vessel and averaged over the fleet."""
    v = analysis.vessel
    header = ["candidate", "fusion", "angle to formation point (deg)", "angle to goal (deg)",
              "speed (m/s)", "fleet mean angle to formation point (deg)"]
    rows = []
    for f in start_of_run(analysis):
        a_f = f.angle_to_formation_point_deg
        mean = float(np.mean(a_f[np.isfinite(a_f)])) if np.isfinite(a_f).any() else math.nan
        rows.append([f.candidate.label, f.fusion.replace("_", " "), fmt(a_f[v], 1),
                     fmt(f.angle_to_goal_deg[v], 1), fmt(f.speed_mps[v], 3), fmt(mean, 1)])
    return _markdown(header, rows)


def graph_name(slug: str) -> str:
    """File name of an order's vector graph."""
    return f"vector-graph-{slug}.png"


def ranking_md(analysis: PriorityAnalysis) -> str:
    """Text of ``ranking.md``."""
    s = analysis.scenario
    st = analysis.settings
    g = s.guidance
    n_orders = sum(not c.baseline for c in analysis.candidates)
    pin = (f"`{analysis.pin}` pinned on top ({n_orders} orders)" if analysis.pin
           else f"nothing pinned ({n_orders} orders)")
    vessel = s.vessels[analysis.vessel].name
    t0 = start_of_run(analysis)[0].time_s
    out = [
        f"# Behaviour priority analysis: {s.name}\n",
        f"Scenario `{s.source or s.name}`: {s.n_vessels} vessels, {len(s.obstacles)} obstacle(s), "
        f"method {g.method.upper()}, projection `{g.projection}`, speed bound "
        f"{'on' if g.bounded else 'off'}. Behaviours {', '.join(f'`{k}`' for k in analysis.behaviours)}; "
        f"{pin}, plus the weighted-sum baseline (`projection = \"weighted\"`, no null-space "
        f"projection; the speed bound, when on, still scales it top-down in the scenario's order).\n",
        f"**{analysis.recommendation.line}**\n",
        "## Whole runs, ranked\n",
        ranking_table_md(analysis.ranked),
        f"\nRanking (lexicographic): safe (no vessel inside an obstacle, no two vessels closer "
        f"than {st.min_separation_m:g} m), then arrived (time limit {st.max_time_s:.0f} s), then "
        f"within the speed bound (no planned speed above v_max), then the lowest score = sailing "
        f"time + {st.formation_weight:g} x formation IAE / {st.formation_radius_m:g} m (the "
        f"formation radius). Formed up: the largest formation error stays below "
        f"{st.form_up_tolerance_m:g} m to the end of the run. Ties keep the enumeration order.\n",
        f"## At the start of the run ({vessel}, t = {t0:.0f} s)\n",
        "Each order fused from the same state of the reference run (the scenario's own order): "
        "*vector graph* is the paper's construction (II.B, Figs. 2-3: each lower velocity projected "
        "onto the null space of the velocities above it, no speed bound); *engine* is the plan the "
        "guidance computes (eq. 4 with the tasks' Jacobians, where formation has full rank, and the "
        "speed bound).\n",
        start_table_md(analysis),
        f"\nStates sampled along the reference run ({analysis.reference_time_s:.0f} s): "
        "`instantaneous.csv`. Vector graphs: "
        + ", ".join(f"`{graph_name(c.slug)}`" for c in analysis.candidates if not c.baseline) + ".\n",
    ]
    return "\n".join(out)


def write_outputs(analysis: PriorityAnalysis, out: str | Path) -> dict[str, Path]:
    """Write every output file into ``out`` (created if needed).

    Returns:
        ``{name: path}`` of the files written.
    """
    from musv.studies.priority.figures import plot_vector_graph, save_figure

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {
        "ranking.md": ranking_md(analysis),
        "ranking.csv": ranking_csv(analysis),
        "instantaneous.csv": instantaneous_csv(analysis),
        "recommendation.txt": analysis.recommendation.line + "\n",
    }
    written = {}
    for name, text in files.items():
        path = out / name
        path.write_bytes(text.encode("utf-8"))
        written[name] = path
    start = start_of_run(analysis)
    v = analysis.vessel
    name = analysis.scenario.vessels[v].name
    for c in analysis.candidates:
        if c.baseline:
            continue
        fusions = tuple(f for f in start if f.candidate == c)
        path = out / graph_name(c.slug)
        save_figure(plot_vector_graph(fusions, v, name, bounded=analysis.scenario.guidance.bounded),
                    str(path))
        written[path.name] = path
    return written
