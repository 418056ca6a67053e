"""The kinematic fleet simulation of section IV.A: ``p <- p + v dt``.

The planned velocity is taken as the vessel's velocity (a point that follows
its plan exactly), which is what the paper's kinematic comparisons (Table 3,
Figs. 7-18) integrate with a 1 s step. The run ends when every vessel has
reached its goal (within the arrival tolerance) or at ``max_time``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from musv.fleet import FleetState
from musv.guidance import Guidance
from musv.log import SimLog
from musv.scenario.schema import Scenario

#: ``progress(time_s, max_time_s)``, called every step when given.
ProgressFn = Callable[[float, float], None]


def simulate(scenario: Scenario, *, progress: ProgressFn | None = None) -> SimLog:
    """Run ``scenario`` with its guidance method and return the log.

    Pure apart from the optional ``progress`` callback. A ``KeyboardInterrupt``
    during the run ends it early: the log returned holds every completed step
    and has ``interrupted=True``.
    """
    if scenario.simulation.model != "kinematic":
        raise ValueError(f"unknown vessel model {scenario.simulation.model!r}")
    guidance = Guidance.from_scenario(scenario)
    sim = scenario.simulation
    dt = sim.dt
    n_max = int(np.floor(sim.max_time / dt + 1e-9))
    goals = scenario.goals()
    fleet = FleetState(
        positions=scenario.initial_positions(), headings=scenario.initial_headings(),
        speeds=np.zeros(scenario.n_vessels),
    )
    memory = guidance.initial_memory(fleet)
    arrived = np.zeros(scenario.n_vessels, dtype=bool)
    rec: dict[str, list[np.ndarray]] = {k: [] for k in (
        "time", "positions", "velocity", "unbounded_velocity", "heading", "task_velocity",
        "contribution", "active", "arrived")}
    interrupted = False
    try:
        for k in range(n_max + 1):
            out, memory = guidance.step(fleet, memory)
            arrived = arrived | (np.linalg.norm(fleet.positions - goals, axis=1)
                                 <= sim.arrival_tolerance)
            for key, value in (
                ("time", np.asarray(fleet.time)), ("positions", fleet.positions),
                ("velocity", out.velocity), ("unbounded_velocity", out.unbounded_velocity),
                ("heading", out.heading), ("task_velocity", out.task_velocity),
                ("contribution", out.contribution), ("active", out.active),
                ("arrived", arrived),
            ):
                rec[key].append(value)
            if arrived.all() or k == n_max:
                break
            fleet = FleetState(
                positions=fleet.positions + out.velocity * dt,
                headings=out.heading, speeds=out.speed, time=(k + 1) * dt,
            )
            if progress is not None:
                progress(fleet.time, sim.max_time)
    except KeyboardInterrupt:
        interrupted = True
    n = min(len(v) for v in rec.values())
    arrays = {key: np.stack(v[:n]) for key, v in rec.items()}
    obstacles = np.array([(*o.centre, o.radius) for o in scenario.obstacles]).reshape(-1, 3)
    return SimLog(
        scenario=scenario.name,
        method=scenario.guidance.method,
        vessel_names=tuple(v.name for v in scenario.vessels),
        labels=guidance.labels,
        goals=goals,
        target=np.asarray(scenario.target, dtype=float),
        obstacles=obstacles,
        obstacle_safe=np.array([o.safe_distance for o in scenario.obstacles]),
        v_max=scenario.v_max(),
        slot_offsets=scenario.slot_offsets(),
        dt=dt,
        completed=bool(arrays["arrived"][-1].all()) if n else False,
        interrupted=interrupted,
        **arrays,
    )
