"""From scenarios to the closed loop's arrays (:mod:`musv.sim.loop`): Python sets the run up.

:func:`prepare` packs B scenarios that share what :func:`batch_traits` lists
(one scenario for :func:`musv.simulate.simulate`, thousands of perturbations
of one for :func:`musv.sim.runs.run_batch`): each mission leg's guidance stack
(:class:`musv.engine.batch.Batch`), the vessels' models and autopilots, the
obstacles' motion, the current and wind, and the state before the first step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from musv.disturbances import pack_drift
from musv.dynamics import KinematicModel, NomotoModel, stack_params
from musv.dynamics.base import VesselModel
from musv.dynamics.nomoto import TABLE_COLUMNS, params_table
from musv.engine.batch import Batch, Workspace
from musv.engine.groups import World
from musv.guidance import Guidance, arrival_radii, filter_parameters, leg_tasks
from musv.metrics import SPEED_TOL
from musv.obstacles import pack_motion
from musv.scenario.schema import Scenario
from musv.sim.loop import Course, Model, Planner, Record, Sailing, Status, Summary, Vessels, new_summary
from musv.tasks.avoidance import CollisionAvoidance


def vessel_model(scenario: Scenario) -> VesselModel:
    """The fleet's vessel model, with each vessel's own parameters."""
    if scenario.simulation.model == "nomoto":
        return NomotoModel(stack_params([v.nomoto for v in scenario.vessels]))
    if scenario.simulation.model == "kinematic":
        return KinematicModel()
    raise ValueError(f"unknown vessel model {scenario.simulation.model!r}")


def batch_traits(scenario: Scenario) -> dict[str, tuple]:
    """What the scenarios of one batch must share, by what it is.

    The loop steps every fleet of a batch with one clock, one vessel model and
    one stack (:class:`musv.engine.batch.Batch`), so these must agree; start
    positions, goals, obstacle placement and motion, currents, vessel
    parameters, gains and safe distances may differ.
    """
    sim, g = scenario.simulation, scenario.guidance
    avoidance = g.params.get("collision_avoidance") or CollisionAvoidance.Params()
    env = scenario.environment
    return {
        "vessel count": (len(scenario.vessels),),
        "[guidance] priority or task set": tuple(g.stack),
        "obstacle shapes": tuple((o.shape, len(o.vertices), len(o.track)) for o in scenario.obstacles),
        "[simulation] settings": (sim.dt, sim.max_time, sim.guidance_every, sim.arrival_tolerance, sim.model,
                                  sim.speed_reference, sim.heading_rate_limit),
        "[guidance] method, projection or heading hold speed": (g.bounded, g.projection,
                                                                g.heading_hold_speed),
        "[guidance.collision_avoidance] rule or motion compensation": (
            avoidance.inter_vessel_rule, avoidance.compensate_vessel_motion),
        "drift (current or wind, its compensation, current regions)": (
            env.active, sim.drift_compensation and env.active, sim.drift_time_constant,
            tuple(len(r.vertices) for r in env.regions)),
        "mission legs": (scenario.n_legs,),
        "[guidance.safety_filter]": (g.safety_filter,),
    }


@dataclass
class Loop:
    """B runs' arrays for :func:`musv.sim.loop.run_fleet`, and what changes with the leg.

    Attributes:
        planner, vessels, course, sailing, summary: the loop's groups.
        batches: each mission leg's packed guidance stack.
        waypoints: (L, B, 2) [m] each leg's end; radii: (L,) [m] its arrival radius.
        levels: the number of stack levels the log keeps (0: none).
        command_names: the columns of the applied command (the model's ``command_names``).
    """

    planner: Planner
    vessels: Vessels
    course: Course
    sailing: Sailing
    summary: Summary
    batches: tuple[Batch, ...]
    waypoints: np.ndarray
    radii: np.ndarray
    levels: int
    command_names: tuple[str, ...]

    @property
    def n_legs(self) -> int:
        """Mission legs (1: no waypoints)."""
        return len(self.batches)

    def leg(self, k: int) -> None:
        """Sail leg ``k`` from the next step: its stack, its waypoint; arrivals on the last."""
        self.planner = self.planner._replace(stack=self.batches[k].stack)
        self.course = self.course._replace(final_leg=k == self.n_legs - 1, waypoint=self.waypoints[k],
                                           leg_radius=float(self.radii[k]))
        self.sailing.status[self.sailing.status == Status.LEG_DONE] = Status.RUNNING

    def record(self, rows: int, leg: int) -> Record:
        """Log rows for a chunk of ``rows`` steps of fleet 0 (``rows = 0``: no log).

        Not cleared: the loop writes a row before anything reads it.
        """
        w = self.planner.world
        n, m = w.pos.shape[1], w.shapes.shape[0]
        levels = self.levels if rows else 0
        e = np.empty
        return Record(time=e(rows), positions=e((rows, n, 2)), velocity=e((rows, n, 2)),
                      unbounded=e((rows, n, 2)), heading=e((rows, n)), task=e((rows, n, levels, 2)),
                      contrib=e((rows, n, levels, 2)), active=e((rows, n, levels), dtype=np.bool_),
                      arrived=e((rows, n), dtype=np.bool_), actual_heading=e((rows, n)),
                      actual_speed=e((rows, n)), yaw_rate=e((rows, n)), command=e((rows, n, 2)),
                      reference=e((rows, n)),
                      obstacle_distance=e((rows, n, m)), obstacle_centres=e((rows, m, 2)),
                      leg=e(rows, dtype=np.int64), formation=e((rows, n, 2)),
                      filter_status=e((rows, n), dtype=np.int8), rows=np.zeros(1, dtype=np.int64),
                      leg_number=int(leg))


def prepare(scenarios: Sequence[Scenario], guidances: Sequence[Guidance] | None = None, *,
            levels: bool = False) -> Loop:
    """The loop's arrays for ``scenarios`` (which share :func:`batch_traits`), before the first step.

    Args:
        scenarios: B scenarios.
        guidances: their guidance (built from them by default).
        levels: the log keeps every stack level (task velocities, contributions, activity).
    """
    first = scenarios[0]
    sim, spec = first.simulation, first.guidance
    # The behaviours of every leg: a Guidance's own, else built for the loop alone (a
    # Guidance would also pack a planner of its own for each run of a batch).
    tasks = ([g.leg_tasks for g in guidances] if guidances is not None
             else [leg_tasks(s) for s in scenarios])
    # The safety filter (off by default), its step the plan's: dt x guidance_every.
    safety = filter_parameters(spec, float(sim.dt * sim.guidance_every))
    v_max = np.stack([s.v_max() for s in scenarios])
    # Every scenario's obstacles in the world, whether or not the stack avoids them: the
    # log and the metrics measure the clearance to them.
    obstacles = [tuple(s.obstacles) for s in scenarios]
    batches = tuple(Batch.pack([legs[k] for legs in tasks], v_max, projection=spec.projection,
                               bounded=spec.bounded, hold_speed=spec.heading_hold_speed, obstacles=obstacles,
                               safety=safety)
                    for k in range(first.n_legs))
    batch = batches[0]
    b, n = batch.n_batch, batch.n_vessels
    ws = Workspace(batch)
    shapes, circles, obs_vel, poly, index = batch.obstacles_at(0.0)
    world = World(pos=np.zeros((b, n, 2)), head=np.zeros((b, n)), spd=np.zeros((b, n)), shapes=shapes,
                  circles=circles.copy(), obs_vel=obs_vel.copy(), poly=poly, poly_index=index)
    # The state before the first step, as each model starts it (at rest on its course).
    x = np.zeros((b, n, 4))
    u = np.zeros((b, n, 2))
    first_memory, second_memory = ws.memories
    nomoto = sim.model == "nomoto"
    # Each vessel's eq. 6 parameters, for the Nomoto model only (the kinematic loop reads none).
    table = np.zeros((b, n, len(TABLE_COLUMNS)))
    for q, s in enumerate(scenarios):
        model = vessel_model(s)
        x0, u0 = model.initial_state(s.initial_positions(), s.initial_headings(), np.zeros(n))
        x[q, :, :x0.shape[1]], u[q] = x0, u0
        first_memory.heading[q] = model.outputs(x0, u0).heading
        if isinstance(model, NomotoModel):
            table[q] = params_table(model.params, n)
    memories = (first_memory, second_memory._replace(heading=first_memory.heading))
    diag = ws.diagnostics(batch) if levels else ws.no_diagnostics
    planner = Planner(world, batch.stack, ws.grid, memories[0], memories[1], ws.output, diag)
    gains = [np.ascontiguousarray(np.broadcast_to(np.array([getattr(s.simulation, name) for s in scenarios],
                                                           dtype=float)[:, None, :], (b, n, 3)))
             for name in ("heading_pid", "speed_pid")]
    vessels = Vessels(model=int(Model.NOMOTO if nomoto else Model.KINEMATIC), nomoto=table,
                      heading_pid=gains[0], speed_pid=gains[1],
                      projected=bool(nomoto and sim.speed_reference == "projected"))
    waypoints = np.ascontiguousarray(np.stack([s.waypoints() for s in scenarios], axis=1), dtype=float)
    radii = np.array(arrival_radii(first), dtype=float)
    env = first.environment
    course = Course(dt=float(sim.dt), max_steps=int(np.floor(sim.max_time / sim.dt + 1e-9)),
                    guidance_every=int(sim.guidance_every), tolerance=float(sim.arrival_tolerance),
                    goals=np.ascontiguousarray(np.stack([s.goals() for s in scenarios]), dtype=float),
                    slots=np.ascontiguousarray(np.stack([s.slot_offsets() for s in scenarios]), dtype=float),
                    final_leg=first.n_legs == 1, waypoint=waypoints[0], leg_radius=float(radii[0]),
                    motion=pack_motion(obstacles),
                    drift=pack_drift([s.environment for s in scenarios]), drifting=bool(env.active),
                    compensate=bool(sim.drift_compensation and env.active),
                    drift_tau=float(sim.drift_time_constant), hold_speed=float(spec.heading_hold_speed),
                    limit_heading=sim.heading_rate_limit != "off",
                    max_turn=np.stack([s.heading_rates() * s.simulation.dt for s in scenarios]))
    autopilot = np.zeros((b, n, 3))
    autopilot[:, :, 2] = math.nan  # no speed measured yet
    sailing = Sailing(x=x, u=u, autopilot=autopilot, drift=np.zeros((b, n, 2)),
                      reference=first_memory.heading.copy(),
                      arrived=np.zeros((b, n), dtype=np.bool_), previous=np.zeros((b, n, 2)),
                      step=np.zeros(b, dtype=np.int64), plans=np.zeros(b, dtype=np.int64),
                      status=np.full(b, int(Status.RUNNING), dtype=np.int64),
                      flagged=np.zeros((b, n), dtype=np.bool_))
    return Loop(planner=planner, vessels=vessels, course=course, sailing=sailing,
                summary=new_summary(b, n, SPEED_TOL), batches=batches, waypoints=waypoints, radii=radii,
                levels=len(batch.labels) if levels else 0, command_names=tuple(model.command_names))
