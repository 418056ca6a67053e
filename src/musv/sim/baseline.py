"""The closed loop of a comparison filter (``[guidance.safety_filter] method = "pyrvo" | "cbf-qp"``).

The comparison methods (:mod:`musv.safety.baselines`) are Python packages,
so they cannot run inside the compiled loop of :mod:`musv.sim.loop`. This
loop is the kinematic model's as that one steps it, in Python: every
``guidance_every`` steps the guidance plans the fleet (the engine without
its own filter, :meth:`musv.guidance.Guidance.step`), the comparison filter
changes each fused plan, and each vessel sails the filtered velocity for the
plan's step (speed and heading, the heading held below the guidance's
``heading_hold_speed`` as eq. 7 holds it). The log is ``simulate()``'s, so
metrics, figures and reports read it as any run's.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from musv.exceptions import MusvError
from musv.fleet import FleetState
from musv.guidance import Guidance
from musv.log import SimLog
from musv.obstacles import boundary
from musv.safety.baselines import BaselineParameters, CbfQpFilter, PyrvoFilter
from musv.scenario.schema import Scenario
from musv.traffic import traffic_records


class BaselineError(MusvError, ValueError):
    """A scenario the comparison filters cannot run (another model, drift, polygons)."""


def baseline_problems(scenario: Scenario) -> list[str]:
    """Why ``scenario`` cannot run with its comparison filter (empty: it can)."""
    problems = []
    f = scenario.guidance.safety_filter
    if scenario.simulation.model != "kinematic":
        problems.append("the comparison filters run the kinematic model only, not "
                        f'"{scenario.simulation.model}"')
    if scenario.environment.active:
        problems.append("the comparison filters run without current or wind drift ([environment])")
    if any(o.shape != "circle" for o in scenario.obstacles):
        problems.append("the comparison filters take circular obstacles only")
    if f.kind == "pyrvo" and any(o.track for o in scenario.obstacles):
        problems.append('method = "pyrvo" takes moving circles of constant velocity only (no timed tracks)')
    return problems


def parameters(scenario: Scenario) -> BaselineParameters:
    """The comparison filter's settings from ``[guidance.safety_filter]`` and the plan's step."""
    f, sim = scenario.guidance.safety_filter, scenario.simulation
    dt = sim.dt * sim.guidance_every
    gain = f.barrier_gain if f.barrier_gain is not None else 0.5 / dt
    return BaselineParameters(separation=f.separation, dt=dt, tau=f.horizon, tau_obstacle=f.obstacle_horizon,
                              max_neighbours=f.max_neighbours, obstacle_margin=f.obstacle_margin,
                              barrier_gain=gain)


def simulate_baseline(scenario: Scenario, *,
                      progress: Callable[[float, float], None] | None = None) -> SimLog:
    """Run ``scenario`` with its comparison filter on the kinematic model; the log.

    Raises:
        BaselineError: the scenario is not one the comparison filters run
            (:func:`baseline_problems` says why).
        musv.safety.baselines.BaselineUnavailable: the method's package is not installed.
    """
    problems = baseline_problems(scenario)
    if problems:
        raise BaselineError(f"{scenario.name}: " + "; ".join(problems))
    sim, spec = scenario.simulation, scenario.guidance
    params = parameters(scenario)
    guidance = Guidance.from_scenario(scenario)  # the engine's filter is off for these methods
    n, obstacles = scenario.n_vessels, tuple(scenario.obstacles)
    moving_k = [k for k, o in enumerate(obstacles) if o.moving]
    fixed = np.array([(o.centre[0], o.centre[1], o.radius) for o in obstacles if not o.moving]).reshape(-1, 3)
    v_max = scenario.v_max()
    filt = (PyrvoFilter(params, v_max, fixed, len(moving_k)) if spec.safety_filter.kind == "pyrvo"
            else CbfQpFilter(params, v_max, fixed))
    goals = scenario.goals()
    positions = scenario.initial_positions().astype(float)
    headings = scenario.initial_headings().astype(float)
    speeds = np.zeros(n)
    memory = guidance.initial_memory(FleetState(positions, headings, speeds, time=0.0))
    arrived = np.zeros(n, dtype=bool)
    max_steps = int(math.ceil(sim.max_time / sim.dt - 1e-9))
    hold = spec.heading_hold_speed
    rows: dict[str, list] = {key: [] for key in (
        "time", "positions", "velocity", "unbounded_velocity", "heading", "task_velocity", "contribution",
        "active", "arrived", "actual_speed", "leg", "obstacle_distance", "obstacle_centres", "filter_status")}
    interrupted = False
    velocity = np.zeros((n, 2))
    sailed = np.zeros((n, 2))  # speed along the heading: what each vessel sails over the step
    out = None
    status = np.zeros(n, dtype=np.int8)
    last_leg = scenario.n_legs - 1
    try:
        for k in range(max_steps + 1):
            t = k * sim.dt
            leg = memory.leg
            if leg == last_leg:
                arrived |= np.linalg.norm(positions - goals, axis=1) <= sim.arrival_tolerance
            done = bool(arrived.all()) or k == max_steps
            if k % sim.guidance_every == 0 or out is None:
                fleet = FleetState(positions, headings, speeds, time=t)
                out, memory = guidance.step(fleet, memory, levels=True)
                ships = np.array([(*obstacles[q].centre_at(t), obstacles[q].safe_distance,
                                   *obstacles[q].velocity_at(t)) for q in moving_k]).reshape(-1, 5)
                velocity, status = filt(positions, sailed, out.velocity, ships)
                speeds = np.linalg.norm(velocity, axis=1)
                headings = np.where(speeds > hold, np.arctan2(velocity[:, 1], velocity[:, 0]), headings)
                sailed = speeds[:, None] * np.column_stack([np.cos(headings), np.sin(headings)])
            distance, _, _ = boundary(obstacles, positions, t)
            centres = np.array([o.centre_at(t) for o in obstacles]).reshape(-1, 2)
            rows["time"].append(t)
            rows["positions"].append(positions.copy())
            rows["velocity"].append(velocity.copy())
            rows["unbounded_velocity"].append(out.unbounded_velocity)
            rows["heading"].append(headings.copy())
            rows["task_velocity"].append(out.task_velocity)
            rows["contribution"].append(out.contribution)
            rows["active"].append(out.active)
            rows["arrived"].append(arrived.copy())
            rows["actual_speed"].append(speeds.copy())
            rows["leg"].append(leg)
            rows["obstacle_distance"].append(distance)
            rows["obstacle_centres"].append(centres)
            rows["filter_status"].append(status.copy())
            if done:
                break
            positions = positions + sim.dt * sailed
            if progress is not None and k % 200 == 0:
                progress(t, sim.max_time)
    except KeyboardInterrupt:
        interrupted = True
    count = len(rows["time"])
    arrays = {key: np.array(value) for key, value in rows.items()}
    n_levels = len(guidance.labels)
    if count == 0:
        arrays = {key: np.zeros((0, *shape)) for key, shape in (
            ("time", ()), ("positions", (n, 2)), ("velocity", (n, 2)), ("unbounded_velocity", (n, 2)),
            ("heading", (n,)), ("task_velocity", (n, n_levels, 2)), ("contribution", (n, n_levels, 2)),
            ("active", (n, n_levels)), ("arrived", (n,)), ("actual_speed", (n,)), ("leg", ()),
            ("obstacle_distance", (n, len(obstacles))), ("obstacle_centres", (len(obstacles), 2)),
            ("filter_status", (n,)))}
    arrays["active"] = arrays["active"].astype(bool)
    arrays["arrived"] = arrays["arrived"].astype(bool)
    arrays["leg"] = arrays["leg"].astype(np.int64)
    arrays["filter_status"] = arrays["filter_status"].astype(np.int8)
    # The kinematic vessel sails its command: heading and speed, as planned (filtered).
    arrays["actual_heading"] = arrays["heading"].copy()
    arrays["command"] = np.stack([arrays["heading"], arrays["actual_speed"]], axis=-1)
    leg_offsets = np.stack([scenario.leg_scenario(q).slot_offsets() for q in range(scenario.n_legs)])
    return SimLog(
        scenario=scenario.name, method=spec.method, model=sim.model,
        vessel_names=tuple(v.name for v in scenario.vessels), labels=guidance.labels,
        command_names=("heading", "speed"), goals=goals, waypoints=scenario.waypoints(),
        leg_offsets=leg_offsets, target=np.asarray(scenario.target, dtype=float),
        obstacle_specs=tuple(dataclasses.asdict(o) for o in obstacles), v_max=v_max,
        slot_offsets=scenario.slot_offsets(), dt=sim.dt,
        completed=bool(arrays["arrived"][-1].all()) if count else False, interrupted=interrupted,
        yaw_rate=np.zeros((count, n)), formation_offsets=leg_offsets[arrays["leg"]],
        path_points=None if scenario.path is None else scenario.path.table().points.copy(),
        heading_reference=arrays["heading"].copy(), traffic=traffic_records(scenario),
        meta={"safety_filter": {"method": spec.safety_filter.kind, **dataclasses.asdict(params)}},
        **arrays)
