"""The closed loop in plain NumPy, step by step in Python: the reference of :mod:`musv.sim.loop`.

The loop musv ran before it was compiled: each step builds a
:class:`musv.fleet.FleetState`, calls :meth:`musv.guidance.Guidance.step`,
forms the command, runs the NumPy autopilot (:func:`musv.control.autopilot_step`)
and integrates the NumPy models (:mod:`musv.dynamics`) with
:func:`musv.dynamics.rk4_step`. It shares the guidance with the compiled loop
and none of the loop's own arithmetic (the models, the autopilot, the drift,
the obstacles' motion, the command, arrivals and legs), which
tests/test_sim_loop.py compares.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable

import numpy as np

from musv.commands import heading_speed_command
from musv.control import AutopilotConfig, AutopilotState, autopilot_step
from musv.dynamics import KinematicModel, NomotoModel, euler_step, rk4_step, stack_params
from musv.dynamics.base import VesselModel
from musv.exceptions import MusvWarning
from musv.fleet import FleetState
from musv.geometry import wrap_angle
from musv.guidance import Guidance
from musv.log import SimLog
from musv.obstacles import boundary
from musv.scenario.schema import Scenario

#: ``progress(time_s, max_time_s)``, called every step when given.
ProgressFn = Callable[[float, float], None]

#: Largest fleet x stack levels (L = 2 + M + N) per step whose every level the log keeps
#: (task velocities, contributions, activity): about 0.7 MB a step at the limit. A
#: larger fleet's log has no level columns (see :func:`simulate`).
LEVELS_LOGGED_UP_TO = 20_000

_RECORDED = ("time", "positions", "velocity", "unbounded_velocity", "heading", "task_velocity",
             "contribution", "active", "arrived", "actual_heading", "actual_speed", "yaw_rate",
             "command", "heading_reference", "obstacle_distance", "obstacle_centres", "leg")


def turn_toward(previous: np.ndarray, wanted: np.ndarray, max_turn: np.ndarray) -> np.ndarray:
    """``wanted`` where within ``max_turn`` of ``previous``, else ``previous`` turned by ``max_turn``.

    The signed turn the short way round is ``wrap_angle(wanted - previous)`` (NumPy's,
    which tests/test_sim_loop.py holds equal to the loop's compiled one: the paper's
    kinematic runs turn round-off into millimetres within minutes).
    """
    turn = wrap_angle(wanted - previous)
    turned = wrap_angle(previous + np.copysign(max_turn, turn))
    return np.where(np.abs(turn) <= max_turn, wanted, turned)


def vessel_model(scenario: Scenario) -> VesselModel:
    """The fleet's vessel model, with each vessel's own parameters."""
    if scenario.simulation.model == "nomoto":
        return NomotoModel(stack_params([v.nomoto for v in scenario.vessels]))
    if scenario.simulation.model == "kinematic":
        return KinematicModel()
    raise ValueError(f"unknown vessel model {scenario.simulation.model!r}")


def drift_estimate(estimate: np.ndarray, over_ground: np.ndarray, through_water: np.ndarray,
                   dt: float, tau: float) -> np.ndarray:
    """Update each vessel's estimate of the drift (current plus wind) from its own track.

    The drift is what the position did beyond the vessel's own motion through
    the water, as dead reckoning from its log and compass gives it:
    ``(displacement over ground - displacement through water) / dt``, smoothed
    by a first-order filter of time constant ``tau`` [s] (``tau <= dt``: none).

    Args:
        estimate: (N, 2) [m/s] the estimate so far.
        over_ground: (N, 2) [m] displacement over the last step.
        through_water: (N, 2) [m] the vessel's own displacement through the water.
        dt: step [s].
        tau: filter time constant [s].
    """
    sample = (over_ground - through_water) / dt
    gain = min(1.0, dt / tau) if tau > 0 else 1.0
    return estimate + gain * (sample - estimate)


def reference_simulate(scenario: Scenario, *, progress: ProgressFn | None = None) -> SimLog:
    """Run ``scenario`` with its guidance method and vessel model; return the log.

    Pure apart from the optional ``progress`` callback. A ``KeyboardInterrupt``
    during the run ends it early: the log returned holds every completed step
    and has ``interrupted=True``.

    The log keeps every stack level of every vessel (``task_velocity``,
    ``contribution``, ``active``) while the fleet has at most
    :data:`LEVELS_LOGGED_UP_TO` vessels x levels; a larger fleet's log has no
    level columns and empty ``labels`` (with a ``MusvWarning``): those arrays
    grow with the square of the fleet, 34 MB a step for 1000 vessels.
    """
    sim = scenario.simulation
    guidance = Guidance.from_scenario(scenario)
    levels = scenario.n_vessels * len(guidance.labels) <= LEVELS_LOGGED_UP_TO
    if not levels:
        warnings.warn(f"{scenario.name}: {scenario.n_vessels} vessels x {len(guidance.labels)} stack "
                      f"levels is more than the log keeps per step ({LEVELS_LOGGED_UP_TO}); the log "
                      "has no per-level columns (task velocities, contributions, active levels)",
                      MusvWarning, stacklevel=2)
    model = vessel_model(scenario)
    kinematic = isinstance(model, KinematicModel)
    integrate = euler_step if kinematic else rk4_step
    env = scenario.environment
    if env.active:
        def derivative(t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
            # The current and wind drift move the hull over ground (musv.disturbances).
            dx = model.derivative(t, x, u)
            dx[:, :2] += env.drift(x[:, :2])
            return dx
    else:
        derivative = model.derivative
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
    warned = False  # about avoidance instances left out
    drift = np.zeros((scenario.n_vessels, 2))  # the vessels' own estimate of the current
    compensate = sim.drift_compensation and env.active
    arrived = np.zeros(scenario.n_vessels, dtype=bool)
    reference = model.outputs(x, u).heading
    max_turn = scenario.heading_rates() * dt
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
                plan, memory = guidance.step(fleet, memory, levels=levels)
                if plan.left_out is not None and plan.left_out.any() and not warned:
                    warned = True
                    warnings.warn(
                        f"{scenario.name}: at t = {t:.1f} s vessel(s) "
                        f"{', '.join(str(i + 1) for i in np.flatnonzero(plan.left_out))} had more "
                        "obstacles or vessels inside their safe distances than the guidance keeps at "
                        "once (16 each); the rest were left out", MusvWarning, stacklevel=2)
            on_final_leg = plan.leg == scenario.n_legs - 1
            arrived = arrived | (on_final_leg & (np.linalg.norm(meas.position - goals, axis=1)
                                                 <= sim.arrival_tolerance))
            heading_ref, speed_ref = plan.heading, plan.speed
            if compensate:
                # Steer the water-relative velocity so that the velocity over
                # ground is the plan's: w = v - c_hat.
                heading_ref, speed_ref = heading_speed_command(
                    plan.velocity - drift, plan.heading, scenario.guidance.heading_hold_speed)
            if not kinematic and sim.speed_reference == "projected":
                # Sail the part of the plan the hull points along: a boat
                # cannot move sideways, and slowing while it turns toward
                # a plan behind it keeps it from looping off at full speed.
                speed_ref = np.maximum(0.0, speed_ref * np.cos(heading_ref - meas.heading))
            if sim.heading_rate_limit != "off":
                # Turn the reference toward the wanted heading by at most the rate's
                # turn a cycle, the short way round (a reversal of pi: to starboard).
                reference = turn_toward(reference, heading_ref, max_turn)
            else:
                reference = heading_ref
            heading_ref = reference
            if kinematic:
                command = np.column_stack([heading_ref, speed_ref])
            else:
                rudder, voltage, ap_state = autopilot_step(
                    autopilot, heading_ref, speed_ref, meas, ap_state, dt)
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
                ("command", command), ("heading_reference", heading_ref),
                ("obstacle_distance", obstacle_distance),
                ("obstacle_centres", centres), ("leg", np.asarray(plan.leg)),
            ):
                rec[key].append(value)
            if arrived.all() or k == n_max:
                break
            u = command
            x_next = integrate(derivative, t, x, u, dt)
            if compensate:
                own = integrate(model.derivative, t, x, u, dt)[:, :2] - x[:, :2]
                drift = drift_estimate(drift, x_next[:, :2] - x[:, :2], own, dt,
                                       sim.drift_time_constant)
            x = x_next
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
        labels=guidance.labels if levels else (),
        command_names=tuple(model.command_names),
        goals=goals,
        waypoints=scenario.waypoints(),
        leg_offsets=np.stack([scenario.leg_scenario(k).slot_offsets()
                              for k in range(scenario.n_legs)]),
        target=np.asarray(scenario.target, dtype=float),
        obstacle_specs=tuple(dataclasses.asdict(o) for o in scenario.obstacles),
        v_max=scenario.v_max(),
        slot_offsets=scenario.slot_offsets(),
        dt=dt,
        completed=bool(arrays["arrived"][-1].all()) if n else False,
        interrupted=interrupted,
        **arrays,
    )
