"""Closed-loop fleet simulation: guidance -> commands -> low-level control -> vessel model.

Two vessel models sit behind one loop (:mod:`musv.dynamics`):

``"kinematic"`` (section IV.A-C)
    a point that sails its planned velocity, ``p <- p + v dt``: the heading
    and speed of the plan are its command. Integrated with one Euler step,
    which is exact for a velocity held over the step.
``"nomoto"`` (section IV.D)
    the Dolphin-I model of eq. 6 under the PID heading and speed autopilot of
    eq. 18, integrated with RK4 at the control cycle (0.1 s in the paper).

Every step: the vessels' measured outputs form the :class:`FleetState`; the
guidance plans (every ``guidance_every`` steps, holding the plan between);
the command is formed and saturated; the model is integrated over ``dt``. The
run ends when every vessel has reached its goal or at ``max_time``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from musv.control import AutopilotConfig, AutopilotState, autopilot_step
from musv.dynamics import KinematicModel, NomotoModel, euler_step, rk4_step, stack_params
from musv.dynamics.base import VesselModel
from musv.fleet import FleetState
from musv.guidance import Guidance
from musv.log import SimLog
from musv.obstacles import boundary
from musv.scenario.schema import Scenario

#: ``progress(time_s, max_time_s)``, called every step when given.
ProgressFn = Callable[[float, float], None]

_RECORDED = ("time", "positions", "velocity", "unbounded_velocity", "heading", "task_velocity",
             "contribution", "active", "arrived", "actual_heading", "actual_speed", "yaw_rate",
             "command", "obstacle_distance", "obstacle_centres")


def vessel_model(scenario: Scenario) -> VesselModel:
    """The fleet's vessel model, with each vessel's own parameters."""
    if scenario.simulation.model == "nomoto":
        return NomotoModel(stack_params([v.nomoto for v in scenario.vessels]))
    if scenario.simulation.model == "kinematic":
        return KinematicModel()
    raise ValueError(f"unknown vessel model {scenario.simulation.model!r}")


def simulate(scenario: Scenario, *, progress: ProgressFn | None = None) -> SimLog:
    """Run ``scenario`` with its guidance method and vessel model; return the log.

    Pure apart from the optional ``progress`` callback. A ``KeyboardInterrupt``
    during the run ends it early: the log returned holds every completed step
    and has ``interrupted=True``.
    """
    sim = scenario.simulation
    guidance = Guidance.from_scenario(scenario)
    model = vessel_model(scenario)
    kinematic = isinstance(model, KinematicModel)
    integrate = euler_step if kinematic else rk4_step
    autopilot = None if kinematic else AutopilotConfig.for_vessel(
        model.params, heading_gains=sim.heading_pid, speed_gains=sim.speed_pid)
    ap_state = AutopilotState()
    dt = sim.dt
    n_max = int(np.floor(sim.max_time / dt + 1e-9))
    goals = scenario.goals()
    x, u = model.initial_state(scenario.initial_positions(), scenario.initial_headings(),
                               np.zeros(scenario.n_vessels))
    memory = None
    plan = None
    arrived = np.zeros(scenario.n_vessels, dtype=bool)
    rec: dict[str, list[np.ndarray]] = {k: [] for k in _RECORDED}
    interrupted = False
    try:
        for k in range(n_max + 1):
            t = k * dt
            meas = model.outputs(x, u)
            fleet = FleetState(meas.position, meas.heading, meas.speed, time=t)
            if memory is None:
                memory = guidance.initial_memory(fleet)
            if plan is None or k % sim.guidance_every == 0:
                plan, memory = guidance.step(fleet, memory)
            arrived = arrived | (np.linalg.norm(meas.position - goals, axis=1)
                                 <= sim.arrival_tolerance)
            if kinematic:
                command = np.column_stack([plan.heading, plan.speed])
            else:
                speed_ref = plan.speed
                if sim.speed_reference == "projected":
                    # Sail the part of the plan the hull points along: a boat
                    # cannot move sideways, and slowing while it turns toward
                    # a plan behind it keeps it from looping off at full speed.
                    speed_ref = np.maximum(0.0, plan.speed * np.cos(plan.heading - meas.heading))
                rudder, voltage, ap_state = autopilot_step(
                    autopilot, plan.heading, speed_ref, meas, ap_state, dt)
                command = np.column_stack([rudder, voltage])
            command = model.saturate(command, u, dt)
            obstacle_distance, _, _ = boundary(scenario.obstacles, meas.position, t)
            centres = np.array([o.centre_at(t) if o.shape == "circle" else o.vertices[0]
                                for o in scenario.obstacles]).reshape(-1, 2)
            for key, value in (
                ("time", np.asarray(t)), ("positions", meas.position),
                ("velocity", plan.velocity), ("unbounded_velocity", plan.unbounded_velocity),
                ("heading", plan.heading), ("task_velocity", plan.task_velocity),
                ("contribution", plan.contribution), ("active", plan.active),
                ("arrived", arrived), ("actual_heading", meas.heading),
                ("actual_speed", meas.speed), ("yaw_rate", meas.yaw_rate),
                ("command", command), ("obstacle_distance", obstacle_distance),
                ("obstacle_centres", centres),
            ):
                rec[key].append(value)
            if arrived.all() or k == n_max:
                break
            u = command
            x = integrate(model.derivative, t, x, u, dt)
            if progress is not None:
                progress(t + dt, sim.max_time)
    except KeyboardInterrupt:
        interrupted = True
    n = min(len(v) for v in rec.values())
    arrays = {key: np.stack(v[:n]) for key, v in rec.items()}
    return SimLog(
        scenario=scenario.name,
        method=scenario.guidance.method,
        model=sim.model,
        vessel_names=tuple(v.name for v in scenario.vessels),
        labels=guidance.labels,
        command_names=tuple(model.command_names),
        goals=goals,
        target=np.asarray(scenario.target, dtype=float),
        obstacle_specs=tuple(dataclasses.asdict(o) for o in scenario.obstacles),
        v_max=scenario.v_max(),
        slot_offsets=scenario.slot_offsets(),
        dt=dt,
        completed=bool(arrays["arrived"][-1].all()) if n else False,
        interrupted=interrupted,
        **arrays,
    )
