"""Many kinematic runs to arrival, stepped in compiled code: the engine of Monte-Carlo studies.

The loop of :func:`musv.simulate.simulate` for the kinematic vessel of the
paper's section IV.A-C (``p <- p + v dt``, the plan's heading and speed as
the command), with every fleet of a :class:`~musv.engine.batch.Batch` run to
arrival (or ``max_time``) in parallel over the fleets. The guidance is the
engine's own :func:`~musv.engine.plan.plan_range`, the same function
:class:`musv.guidance.Guidance` calls; only the stepping and the metrics
are here, and nothing is logged but each run's summary:

* sailing time (the last vessel within the arrival tolerance of its goal) and
  each vessel's arrival time;
* the largest planned speed, and how often a plan exceeded ``v_max``;
* the closest approach of two vessels (and when) and to any obstacle's
  boundary (at the samples and, as in :mod:`musv.metrics`, on the straight
  segments between them for vessel pairs and fixed circles);
* the RMS formation error (distance to ``c + delta_f,d``, eq. 17) and the
  largest at the end.

A fleet's result is the same whether it runs alone or in a batch of
thousands (tests/test_engine.py checks it to 1e-9, and against
:func:`musv.simulate.simulate`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from musv.compiled import kernel
from musv.engine.batch import Batch, Workspace, in_threads, thread_count
from musv.engine.groups import World
from musv.engine.plan import STACK_TYPED, plan_range, prepare_fleet, scratch
from musv.geometry import FloatArray
from musv.guidance import Guidance
from musv.metrics import SPEED_TOL
from musv.obstacles import CIRCLE, obstacle_boundary
from musv.scenario.schema import Scenario
from musv.tasks.avoidance import CollisionAvoidance


@dataclass(frozen=True)
class RunSummary:
    """One row per run (B runs of N vessels). Times [s], distances [m], speeds [m/s].

    Attributes:
        sailing_time_s: (B,) when the last vessel arrived; NaN if not by ``max_time``.
        arrival_time_s: (B, N) each vessel's first time at its goal (NaN: never).
        steps: (B,) samples taken (the last one is the arrival).
        max_planned_speed_mps: (B,) largest planned speed of any vessel.
        bound_exceeded: (B,) whether any plan exceeded its ``v_max`` (by
            ``musv.metrics.SPEED_TOL``); speed_bound_violations: (B,) in how
            many (sample, vessel) pairs.
        min_inter_vessel_distance_m: (B,) closest approach of two vessels (NaN for one vessel),
            at the samples and between them; min_inter_vessel_time_s: (B,) when.
        min_obstacle_clearance_m: (B,) closest approach to an obstacle's boundary (NaN: none).
        formation_rms_error_m: (B,) RMS over samples and vessels of the formation error;
            final_formation_error_m: (B,) the largest at the last sample.
        left_out: (B,) vessel-avoidance instances left out for want of slots (0 for small fleets).
    """

    sailing_time_s: FloatArray
    arrival_time_s: FloatArray
    steps: np.ndarray
    max_planned_speed_mps: FloatArray
    bound_exceeded: np.ndarray
    speed_bound_violations: np.ndarray
    min_inter_vessel_distance_m: FloatArray
    min_inter_vessel_time_s: FloatArray
    min_obstacle_clearance_m: FloatArray
    formation_rms_error_m: FloatArray
    final_formation_error_m: FloatArray
    left_out: np.ndarray

    @property
    def arrived(self) -> np.ndarray:
        """(B,) whether every vessel of the run reached its goal."""
        return np.isfinite(self.sailing_time_s)


# Columns of the per-run outputs: floats (B, N_FLOATS) and integers (B, N_INTS).
(SAILING, PEAK_SPEED, CLOSEST_PAIR, CLOSEST_PAIR_TIME, CLEARANCE, FORMATION_RMS,
 FINAL_FORMATION) = range(7)
N_FLOATS = 7
STEPS, EXCEEDED, VIOLATIONS, LEFT_OUT = range(4)
N_INTS = 4


class Course(NamedTuple):
    """How the runs are stepped and judged (B runs of N vessels, M obstacles).

    Attributes:
        dt: [s] the step; max_steps: steps at most; guidance_every: steps per plan.
        tolerance: [m] a vessel has arrived within this of its goal.
        goals: (B, N, 2) [m] each vessel's goal; slots: (B, N, 2) [m] its formation slot offset.
        circles0: (B, M, 4) the obstacles at ``t = 0`` (they move at constant velocity).
    """

    dt: float
    max_steps: int
    guidance_every: int
    tolerance: float
    goals: np.ndarray
    slots: np.ndarray
    circles0: np.ndarray


class Results(NamedTuple):
    """Each run's summary: arrival (B, N) times, floats (B, N_FLOATS), ints (B, N_INTS)."""

    arrival: np.ndarray
    floats: np.ndarray
    ints: np.ndarray


@kernel(inline="always")
def _segment_min(sx: float, sy: float, ex: float, ey: float) -> tuple[float, float]:
    """Closest approach to the origin of a point moving straight from ``s`` to ``e``, and
    where along the way (0 at ``s``, 1 at ``e``)."""
    dx, dy = ex - sx, ey - sy
    dd = dx * dx + dy * dy
    tau = 0.0 if dd <= 0.0 else min(max(-(sx * dx + sy * dy) / dd, 0.0), 1.0)
    cx, cy = sx + tau * dx, sy + tau * dy
    return math.sqrt(cx * cx + cy * cy), tau


@kernel
def _run_fleet(b, world, stack, grid, memories, out, diag, course, results):
    pos, head, spd = world.pos, world.head, world.spd
    shapes, circles, obs_vel, poly, poly_index = (world.shapes, world.circles, world.obs_vel, world.poly,
                                                  world.poly_index)
    goals, slots, circles0, dt = course.goals, course.slots, course.circles0, course.dt
    memory_a, memory_b = memories
    heading, speed, left_out = memory_a.heading, out.speed, out.left_out
    v_max = stack.v_max
    out_arrival, out_float, out_int = results
    n, m = pos.shape[1], shapes.shape[0]
    work = scratch(stack.max_levels, stack.max_neighbours)
    prev = np.empty((n, 2))
    arrived = np.zeros(n, dtype=np.bool_)
    out_arrival[b] = math.nan
    out_float[b, SAILING] = math.nan
    peak, exceeded, pair, clear, ferr2, samples, dropped = 0.0, False, math.inf, math.inf, 0.0, 0, 0
    pair_time, worst2, violations = math.nan, 0.0, 0
    for k in range(course.max_steps + 1):
        t = k * dt
        for q in range(m):  # obstacles where they are now (constant velocity)
            circles[b, q, 0] = circles0[b, q, 0] + t * obs_vel[b, q, 0]
            circles[b, q, 1] = circles0[b, q, 1] + t * obs_vel[b, q, 1]
        if k % course.guidance_every == 0:
            prepare_fleet(b, world, stack, grid)
            # The memory alternates between two buffers: read one, write the other.
            if (k // course.guidance_every) % 2 == 0:
                plan_range(b * n, (b + 1) * n, world, stack, grid, memory_a, memory_b, out, diag, work)
            else:
                plan_range(b * n, (b + 1) * n, world, stack, grid, memory_b, memory_a, out, diag, work)
            for i in range(n):
                dropped += left_out[b, i]
        # The sample at time t: arrivals, speeds, formation error, clearances.
        cx, cy = 0.0, 0.0
        for i in range(n):
            cx += pos[b, i, 0]
            cy += pos[b, i, 1]
        cx, cy = cx / n, cy / n
        all_in = True
        worst2 = 0.0  # the sample's largest squared formation error
        for i in range(n):
            px, py = pos[b, i, 0], pos[b, i, 1]
            gx, gy = goals[b, i, 0] - px, goals[b, i, 1] - py
            if not arrived[i] and math.sqrt(gx * gx + gy * gy) <= course.tolerance:
                arrived[i] = True
                out_arrival[b, i] = t
            all_in = all_in and arrived[i]
            peak = max(peak, speed[b, i])
            if speed[b, i] > v_max[b, i] + SPEED_TOL:
                exceeded = True
                violations += 1
            fx, fy = px - cx - slots[b, i, 0], py - cy - slots[b, i, 1]
            ferr2 += fx * fx + fy * fy
            worst2 = max(worst2, fx * fx + fy * fy)
            for q in range(m):
                db, _, _ = obstacle_boundary(px, py, shapes[q], circles[b, q, 0], circles[b, q, 1],
                                             circles[b, q, 2], poly[b], poly_index[q],
                                             poly_index[q + 1])
                clear = min(clear, db)
                fixed = shapes[q] == CIRCLE and obs_vel[b, q, 0] == 0.0 and obs_vel[b, q, 1] == 0.0
                if k > 0 and fixed:
                    ox, oy = circles[b, q, 0], circles[b, q, 1]
                    seg, _ = _segment_min(prev[i, 0] - ox, prev[i, 1] - oy, px - ox, py - oy)
                    clear = min(clear, seg - circles[b, q, 2])
            for j in range(i):
                rx, ry = px - pos[b, j, 0], py - pos[b, j, 1]
                if k > 0:  # on the segment sailed since the last sample, as musv.metrics
                    d, tau = _segment_min(prev[i, 0] - prev[j, 0], prev[i, 1] - prev[j, 1], rx, ry)
                    when = (k - 1) * dt + tau * dt
                else:
                    d, when = math.sqrt(rx * rx + ry * ry), 0.0
                if d < pair:  # the first closest approach
                    pair, pair_time = d, when
        samples += 1
        if all_in:
            out_float[b, SAILING] = t
            break
        if k == course.max_steps:
            break
        # The kinematic vessel sails the plan (musv.dynamics.kinematic): the
        # command is the heading (wrapped to (-pi, pi]) and the speed (>= 0).
        for i in range(n):
            prev[i, 0], prev[i, 1] = pos[b, i, 0], pos[b, i, 1]
            h = heading[b, i]
            if h <= -math.pi or h > math.pi:
                h -= 2.0 * math.pi * math.floor((h + math.pi) / (2.0 * math.pi))
            h = math.pi if h == -math.pi else h
            s = max(speed[b, i], 0.0)
            head[b, i], spd[b, i] = h, s
            pos[b, i, 0] += dt * (s * math.cos(h))
            pos[b, i, 1] += dt * (s * math.sin(h))
    out_float[b, PEAK_SPEED] = peak
    out_float[b, CLOSEST_PAIR] = pair if n > 1 else math.nan
    out_float[b, CLOSEST_PAIR_TIME] = pair_time if n > 1 else math.nan
    out_float[b, CLEARANCE] = clear if m > 0 else math.nan
    out_float[b, FORMATION_RMS] = math.sqrt(ferr2 / (samples * n))
    out_float[b, FINAL_FORMATION] = math.sqrt(worst2)
    out_int[b, STEPS], out_int[b, EXCEEDED], out_int[b, VIOLATIONS] = samples, exceeded, violations
    out_int[b, LEFT_OUT] = dropped


@kernel(nogil=True)
def _run_share(first, stride, world, stack, grid, memories, out, diag, course, results):
    """One thread's share of the runs: fleets ``first, first + stride, ...`` (interleaved, so
    that long and short runs spread over the threads)."""
    for b in range(first, world.pos.shape[0], stride):
        _run_fleet(b, world, stack, grid, memories, out, diag, course, results)


STACK_TYPED.extend([_run_fleet, _run_share])


def kinematic_problems(scenario: Scenario) -> list[str]:
    """What keeps ``scenario`` from :func:`run_kinematic` at all (empty: nothing)."""
    problems = []
    if scenario.simulation.model != "kinematic":
        problems.append(f"model {scenario.simulation.model!r} (only the kinematic model runs here)")
    if scenario.n_legs != 1:
        problems.append("mission waypoints (one leg only)")
    if scenario.environment.active:
        problems.append("a current or wind drift")
    if any(o.track for o in scenario.obstacles):
        problems.append("an obstacle on a timed track (constant velocities only)")
    return problems


def batch_traits(scenario: Scenario) -> dict[str, tuple]:
    """What the scenarios of one :func:`run_kinematic` batch must share, by what it is.

    The batch steps every fleet with one clock and holds one stack, one
    obstacle layout, one speed bound, projection and hold speed, and one
    inter-vessel rule (:class:`musv.engine.batch.Batch`); start positions,
    goals, obstacle placement, gains and safe distances may differ.
    """
    sim, g = scenario.simulation, scenario.guidance
    avoidance = g.params.get("collision_avoidance") or CollisionAvoidance.Params()
    return {
        "vessel count": (len(scenario.vessels),),
        "[guidance] priority": tuple(g.priority),
        "obstacle shapes": tuple((o.shape, len(o.vertices)) for o in scenario.obstacles),
        "[simulation] settings": (sim.dt, sim.max_time, sim.guidance_every, sim.arrival_tolerance),
        "[guidance] method, projection or heading hold speed": (g.bounded, g.projection,
                                                                g.heading_hold_speed),
        "[guidance.collision_avoidance] rule or motion compensation": (
            avoidance.inter_vessel_rule, avoidance.compensate_vessel_motion),
    }


def kinematic_batches(scenarios: Sequence[Scenario]) -> tuple[list[list[int]], list[int]]:
    """``scenarios`` sorted for :func:`run_kinematic`: groups (indices, in order) that can
    run as one batch each, and the scenarios it cannot run at all."""
    groups: dict[tuple, list[int]] = {}
    refused = []
    for k, scenario in enumerate(scenarios):
        if kinematic_problems(scenario):
            refused.append(k)
        else:
            groups.setdefault(tuple(batch_traits(scenario).values()), []).append(k)
    return list(groups.values()), refused


def _check(scenario: Scenario, first_traits: dict[str, tuple]) -> None:
    problems = kinematic_problems(scenario)
    mine = batch_traits(scenario)
    problems += [f"{name} unlike the first scenario's" for name in mine if mine[name] != first_traits[name]]
    if problems:
        raise ValueError(f"scenario {scenario.name!r} cannot run in a kinematic batch: "
                         + "; ".join(problems))


def run_kinematic(scenarios: Sequence[Scenario], *, parallel: bool = True) -> RunSummary:
    """Run every scenario to arrival with the kinematic vessel; one summary row each.

    The scenarios must share what :func:`batch_traits` lists (they are
    usually perturbations of one base scenario) and be free of
    :func:`kinematic_problems`; they may differ in start positions, goals,
    obstacle placement, gains and safe distances.

    Args:
        scenarios: B scenarios.
        parallel: run the fleets on every core (else on one thread; the
            results are the same).
    """
    scenarios = list(scenarios)
    if not scenarios:
        raise ValueError("no scenarios to run")
    first = scenarios[0]
    first_traits = batch_traits(first)
    for s in scenarios:
        _check(s, first_traits)
    guidances = [Guidance.from_scenario(s) for s in scenarios]
    spec = first.guidance
    batch = Batch.pack([g.tasks for g in guidances], np.stack([g.v_max for g in guidances]),
                       projection=spec.projection, bounded=spec.bounded,
                       hold_speed=spec.heading_hold_speed)
    sim = first.simulation
    b, n = batch.n_batch, batch.n_vessels
    shapes, circles0, obs_vel, poly, index = batch.obstacles_at(0.0)
    w = World(pos=np.ascontiguousarray(np.stack([s.initial_positions() for s in scenarios]), dtype=float),
              head=np.ascontiguousarray(np.stack([s.initial_headings() for s in scenarios]), dtype=float),
              spd=np.zeros((b, n)), shapes=shapes, circles=circles0.copy(), obs_vel=obs_vel, poly=poly,
              poly_index=index)
    course = Course(dt=float(sim.dt), max_steps=int(np.floor(sim.max_time / sim.dt + 1e-9)),
                    guidance_every=int(sim.guidance_every), tolerance=float(sim.arrival_tolerance),
                    goals=np.ascontiguousarray(np.stack([s.goals() for s in scenarios]), dtype=float),
                    slots=np.ascontiguousarray(np.stack([s.slot_offsets() for s in scenarios]), dtype=float),
                    circles0=circles0)
    # The planner's grid, memories (two, alternating) and outputs, as plan() has them;
    # one heading buffer: each vessel reads its own, then writes it.
    ws = Workspace(batch)
    first_memory, second_memory = ws.memories
    first_memory.heading[:] = w.head
    memories = (first_memory, second_memory._replace(heading=first_memory.heading))
    results = Results(np.full((b, n), np.nan), np.empty((b, N_FLOATS)), np.zeros((b, N_INTS), dtype=np.int64))
    threads = min(b, thread_count()) if parallel else 1
    in_threads(threads, _run_share, w, batch.stack, ws.grid, memories, ws.output, ws.no_diagnostics, course,
               results)
    arrival, floats, ints = results
    return RunSummary(sailing_time_s=floats[:, SAILING], arrival_time_s=arrival, steps=ints[:, STEPS],
                      max_planned_speed_mps=floats[:, PEAK_SPEED], bound_exceeded=ints[:, EXCEEDED] != 0,
                      speed_bound_violations=ints[:, VIOLATIONS],
                      min_inter_vessel_distance_m=floats[:, CLOSEST_PAIR],
                      min_inter_vessel_time_s=floats[:, CLOSEST_PAIR_TIME],
                      min_obstacle_clearance_m=floats[:, CLEARANCE],
                      formation_rms_error_m=floats[:, FORMATION_RMS],
                      final_formation_error_m=floats[:, FINAL_FORMATION], left_out=ints[:, LEFT_OUT])
