"""Study: whether a boat can follow the commands, on the paper's missions and the gallery.

For every run of ``benchmarks/formation_readings.py`` (the paper's kinematic
conditions and nominal cases under both readings of the formation, and the
gallery), prints per vessel what ``musv.metrics`` counts of it: the avoidance
level's on/off switches (in all, and the most in one encounter), the
heading-command jumps above 30 degrees between
samples, the rudder reversals beyond +-5 degrees per 100 s (Nomoto model
only), and the watchdog's holds (a vessel short of its goal that over a
minute moved less than 2 m and came no closer). These are the figures issue
16 (avoidance a boat can follow) starts from.

Run: ``python benchmarks/conduct.py [--activation paper|set-based]
[--release-margin M] [--heading-rate-limit off|model]
[--safety-filter [--filter-separation-factor F]]
[--only TEXT] [--switches] [--passes]``. ``--activation``
sets the collision avoidance's activation of every run (by default each
scenario's own: the paper's files and the gallery use the paper's);
``--heading-rate-limit`` sets ``[simulation] heading_rate_limit`` of every
run (by default each scenario's own: off); ``--safety-filter`` switches on
``[guidance.safety_filter]`` in every run (its defaults: the collision
avoidance's vessel safe distance, 5 s horizon), ``--filter-separation-factor F``
its separation times F; ``--release-margin M`` sets the set-based
activation's release margin (m); ``--switches`` lists, under a run, the switches
of every avoidance level that switched more than twice (when, on or off,
and how far apart or clear); ``--only`` keeps the runs whose
label holds TEXT; ``--passes`` runs instead one vessel from (0, 0) to (200, 0) m past an
obstacle (radius 10 m, influence 2 m) at (100, y) for y = 8, 3 and 0 m, under
both activations and both methods, kinematic (1 s) and Dolphin-I (0.1 s):
the passes of ``tests/test_set_based_avoidance.py``; ``--pentagon`` runs a
20 m pentagon from (0, 0) to (400, 0) m whose leader sails straight at an
obstacle (radius 10 m, influence 2 m) at (200, 0) m, set-based, both
methods and readings, kinematic and Dolphin-I with and without the
heading-rate limit.
Not a speed benchmark: every figure is a property of the runs, the same on
every machine.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
from formation_readings import runs

from musv.log import SimLog
from musv.metrics import avoidance_levels, compute_metrics, hold_text
from musv.scenario import Scenario, parse_scenario
from musv.simulate import simulate


def with_activation(scenario: Scenario, activation: str | None,
                    release_margin: float | None = None) -> Scenario:
    """``scenario`` with its collision avoidance's ``activation`` set (unchanged for ``None``).

    ``release_margin`` [m], if given, sets the set-based activation's ``release_margin_m``.
    """
    params = scenario.guidance.params
    if activation is None or "collision_avoidance" not in params:
        return scenario
    avoid = replace(params["collision_avoidance"], activation=activation)
    if release_margin is not None:
        avoid = replace(avoid, release_margin_m=release_margin)
    return replace(scenario, guidance=replace(scenario.guidance,
                                              params={**params, "collision_avoidance": avoid}))


def with_heading_limit(scenario: Scenario, limit: str | None) -> Scenario:
    """``scenario`` with its ``[simulation] heading_rate_limit`` set (unchanged for ``None``)."""
    if limit is None:
        return scenario
    return replace(scenario, simulation=replace(scenario.simulation, heading_rate_limit=limit))


def with_safety_filter(scenario: Scenario, enabled: bool, separation_factor: float = 1.0) -> Scenario:
    """``scenario`` with its ``[guidance.safety_filter]`` switched on (unchanged when not ``enabled``).

    ``separation_factor`` scales the filter's separation (by default the
    collision avoidance's vessel safe distance).
    """
    if not enabled:
        return scenario
    guidance, f = scenario.guidance, scenario.guidance.safety_filter
    return replace(scenario, guidance=replace(guidance, safety_filter=replace(
        f, enabled=True, separation=f.separation * separation_factor)))


def passing(offset: float, method: str, model: str, dt: float, activation: str) -> Scenario:
    """One vessel past an obstacle at (100, ``offset``) m on its way from (0, 0) to (200, 0) m."""
    return parse_scenario({
        "scenario": {"name": f"pass-{offset:g}"},
        "mission": {"target_m": [200.0, 0.0]},
        "simulation": {"model": model, "dt_s": dt},
        "guidance": {"method": method, "target_reaching": {"regulation_radius_m": 40.0},
                     "collision_avoidance": {"activation": activation}},
        "vessel": [{"name": "USV1", "position_m": [0.0, 0.0]}],
        "obstacles": [{"centre_m": [100.0, offset], "radius_m": 10.0, "influence_radius_m": 2.0}],
    })


def passes() -> None:
    """The single-vessel passes: switches, heading jumps, track over the straight line, side passed."""
    print("model | method | obstacle y (m) | activation | arrived (s) | switches | heading jumps | "
          "track / straight | y at x = 100 m | clearance (m)")
    for model, dt in (("kinematic", 1.0), ("nomoto", 0.1)):
        for method in ("nsb", "ansb"):
            for offset in (8.0, 3.0, 0.0):
                for activation in ("paper", "set-based"):
                    log = simulate(passing(offset, method, model, dt, activation))
                    m = compute_metrics(log)
                    track = log.positions[:, 0]
                    length = float(np.sum(np.linalg.norm(np.diff(track, axis=0), axis=1)))
                    y = float(track[np.argmin(np.abs(track[:, 0] - 100.0)), 1])
                    arrived = f"{m.sailing_time_s:.0f}" if m.completed else "no"
                    print(f"{model} | {method.upper()} | {offset:g} | {activation} | {arrived} | "
                          f"{m.avoidance_switches[0]} | {m.heading_jumps[0]} | {length / 200.0:.3f} | "
                          f"{y:.1f} | {m.min_obstacle_clearance_m:.2f}", flush=True)


def pentagon() -> None:
    """The pentagon pass: arrival, each vessel's track over its straight line and y abeam, clearances."""
    from musv.formations import SHAPES

    body = SHAPES["polygon"](5, 20.0)
    body = body - body.mean(axis=0)
    print("model | limit | method | reading | arrived (s) | clearance, closest pair (m) | "
          "per vessel: track / straight @ y abeam (m) | switches")
    for model, dt, limits in (("kinematic", 1.0, ("off",)), ("nomoto", 0.1, ("off", "model"))):
        for limit in limits:
            for method in ("nsb", "ansb"):
                for reading in ("per-vessel", "barycentre"):
                    s = parse_scenario({
                        "scenario": {"name": "pentagon-pass"},
                        "mission": {"target_m": [400.0, 0.0]},
                        "simulation": {"model": model, "dt_s": dt, "heading_rate_limit": limit},
                        "formation": {"shape": "polygon", "size_m": 20.0},
                        "guidance": {"method": method, "task_set": reading,
                                     "collision_avoidance": {"activation": "set-based"}},
                        "vessel": [{"position_m": [float(x), float(y)]} for x, y in body],
                        "obstacles": [{"centre_m": [200.0, 0.0], "radius_m": 10.0,
                                       "influence_radius_m": 2.0}],
                    })
                    log = simulate(s)
                    m = compute_metrics(log)
                    cells = []
                    for i in range(s.n_vessels):
                        track = log.positions[:, i]
                        length = float(np.sum(np.linalg.norm(np.diff(track, axis=0), axis=1)))
                        straight = float(np.linalg.norm(log.goals[i] - track[0]))
                        y = float(track[np.argmin(np.abs(track[:, 0] - 200.0)), 1])
                        cells.append(f"{length / straight:.3f} @ {y:+.1f}")
                    arrived = f"{m.sailing_time_s:.0f}" if m.completed else "no"
                    print(f"{model} | {limit} | {method.upper()} | {reading} | {arrived} | "
                          f"{m.min_obstacle_clearance_m:.2f}, {m.min_inter_vessel_distance_m:.2f} | "
                          f"{'; '.join(cells)} | {' '.join(map(str, m.avoidance_switches))}", flush=True)


def switch_lines(log: SimLog, most: int = 2) -> list[str]:
    """Each avoidance level of a vessel that switched more than ``most`` times: when, and how far.

    Each switch's time, ``+`` on or ``-`` off, and the distance then: between
    the two vessels' centres for a vessel's level (``avoid_usv_J``), else the
    vessel's clearance to the nearest obstacle boundary. The first 12.
    """
    lines = []
    levels = np.flatnonzero(avoidance_levels(log))
    for i, name in enumerate(log.vessel_names):
        for a in levels:
            on = log.active[:, i, a]
            ks = np.flatnonzero(on[1:] != on[:-1]) + 1
            if len(ks) <= most:
                continue
            label = log.labels[a]
            if label.startswith("avoid_usv_"):
                j = int(label.removeprefix("avoid_usv_")) - 1
                gaps = np.hypot(*(log.positions[ks, i] - log.positions[ks, j]).T)
                what = "apart"
            else:
                gaps = log.obstacle_distance[ks, i].min(axis=1)
                what = "clear"
            cells = " ".join(f"{log.time[k]:.1f}{'+' if on[k] else '-'}@{g:.3f}"
                             for k, g in zip(ks[:12], gaps[:12], strict=True))
            lines.append(f"    {name} {label}: {len(ks)} switches (t [s], on/off @ m {what}): {cells}")
    return lines


def main() -> None:
    """One line per run, then its holds."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--activation", choices=("paper", "set-based"))
    parser.add_argument("--heading-rate-limit", choices=("off", "model"))
    parser.add_argument("--safety-filter", action="store_true")
    parser.add_argument("--release-margin", type=float, default=None,
                        help="with --activation set-based: its release_margin_m [m] (default: the file's)")
    parser.add_argument("--filter-separation-factor", type=float, default=1.0,
                        help="with --safety-filter: its separation times this (1: the vessel safe distance)")
    parser.add_argument("--only", default="")
    parser.add_argument("--switches", action="store_true",
                        help="also list the switches of every level that switched more than twice")
    parser.add_argument("--passes", action="store_true")
    parser.add_argument("--pentagon", action="store_true")
    args = parser.parse_args()
    if args.passes:
        passes()
        return
    if args.pentagon:
        pentagon()
        return
    print("run | reading | arrived (s) | closest vessels, obstacle (m) | avoidance switches | "
          "most switches in one encounter | heading jumps > 30 deg | rudder reversals / 100 s | held (s)")
    for label, scenario in runs():
        if args.only not in label:
            continue
        scenario = with_heading_limit(with_activation(scenario, args.activation, args.release_margin),
                                      args.heading_rate_limit)
        scenario = with_safety_filter(scenario, args.safety_filter, args.filter_separation_factor)
        log = simulate(scenario)
        m = compute_metrics(log)
        rudder = " ".join(f"{r:.1f}" for r in m.rudder_reversals_per_100s) or "-"
        arrived = f"{m.sailing_time_s:.0f}" if m.completed else "no"
        closest = f"{m.min_inter_vessel_distance_m:.2f}, {m.min_obstacle_clearance_m:.2f}"
        cells = (arrived, closest, " ".join(map(str, m.avoidance_switches)),
                 " ".join(map(str, m.max_switches_per_encounter)),
                 " ".join(map(str, m.heading_jumps)), rudder, " ".join(f"{h:.0f}" for h in m.time_held_s))
        print(" | ".join([label, scenario.guidance.task_set, *cells]), flush=True)
        for hold in m.holds:
            print(f"    {hold_text(hold)}")
        for line in switch_lines(log) if args.switches else ():
            print(line)


if __name__ == "__main__":
    main()
