"""The closed loop, compiled: guidance -> commands -> autopilot -> vessel model, step by step.

One function, :func:`run_fleet`, steps one fleet of a batch (B fleets of N
vessels) from its current step to arrival, ``max_time``, the end of a mission
leg, or the end of a chunk of steps, whichever comes first. Every caller runs
it: :func:`musv.simulate.simulate` (a batch of one, logging every step, in
chunks so that it can show progress and be interrupted) and
:func:`musv.sim.runs.run_batch` (thousands of fleets, no log, their metrics
summed as they go). One loop, so both give the same numbers.

Each step, at time ``t = k dt``:

1. the vessels' measured outputs (position, heading, speed, yaw rate);
2. the obstacles where they are at ``t`` (constant velocity or a timed track);
3. every ``guidance_every`` steps, the guidance plans (the engine's
   :func:`~musv.engine.plan.plan_range`, the call :class:`musv.guidance.Guidance`
   makes, with its safety filter when on); the plan is held between, and the
   vessel-steps sailed on a plan the filter could not make safe are counted;
4. arrivals and the step's metrics;
5. the command: the plan's heading and speed (eq. 7), steered against the
   vessel's own drift estimate when it compensates the current, the heading
   turned at no more than the vessel's turn rate when limited; the kinematic
   vessel sails it, the Nomoto vessel's autopilot (eq. 18) turns it into rudder
   and voltage; then saturated;
6. the step's log row (when logging);
7. the model integrated over ``dt``: Euler for the kinematic vessel (exact for
   a velocity held over the step), RK4 for eq. 6, with the current and wind
   drift on the hull; the drift estimate updated.

The arithmetic is that of the NumPy models (:mod:`musv.dynamics`,
:mod:`musv.control`, :mod:`musv.disturbances`), vessel by vessel, through their
compiled one-vessel functions.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from musv.commands import limit_heading_one
from musv.compiled import kernel
from musv.control.autopilot import autopilot_one
from musv.disturbances import PackedDrift, drift_at
from musv.dynamics.nomoto import saturate_one, speed_of_voltage, yaw_acceleration
from musv.engine.plan import STACK_TYPED, plan_range, prepare_fleet, scratch
from musv.geometry import atan2, wrap_one
from musv.obstacles import CIRCLE, Motion, circle_at, obstacle_boundary
from musv.safety.orca import INFEASIBLE_SAFEST


class Model(IntEnum):
    """The vessel models the loop steps (``[simulation] model``)."""

    KINEMATIC = 0
    NOMOTO = 1


class Status(IntEnum):
    """Where a fleet's run stands after :func:`run_fleet` returns."""

    RUNNING = 0  # the chunk ended; call again
    ARRIVED = 1  # every vessel at its goal
    TIMED_OUT = 2  # max_time reached
    LEG_DONE = 3  # the formation centre reached the leg's waypoint: the next plan is the next leg's


class Planner(NamedTuple):
    """The guidance engine's groups (:mod:`musv.engine.groups`) for the batch.

    ``memory_a`` and ``memory_b`` alternate as the planner's memory in and out;
    they share one heading array (each vessel reads its own, then writes it).
    ``diag`` has levels only when the log keeps them.
    """

    world: tuple
    stack: tuple
    grid: tuple
    memory_a: tuple
    memory_b: tuple
    out: tuple
    diag: tuple


class Vessels(NamedTuple):
    """The vessel model and its low-level control.

    Attributes:
        model: a :class:`Model` code.
        nomoto: (B, N, C) each vessel's eq. 6 parameters
            (:func:`musv.dynamics.nomoto.params_table`; unused by the kinematic model).
        heading_pid, speed_pid: (B, N, 3) (Kp, Ki, Kd) of the autopilot's loops (eq. 18).
        projected: the speed loop tracks the plan's speed along the bow
            (``speed_reference = "projected"``), else the planned speed.
    """

    model: int
    nomoto: np.ndarray
    heading_pid: np.ndarray
    speed_pid: np.ndarray
    projected: bool


class Course(NamedTuple):
    """How the runs are stepped and judged.

    Attributes:
        dt: [s] the step; max_steps: the last step (``floor(max_time / dt)``);
            guidance_every: steps per plan.
        tolerance: [m] a vessel has arrived within this of its goal.
        goals: (B, N, 2) [m] each vessel's goal; slots: (B, N, 2) [m] its
            formation slot offset (for the formation error).
        final_leg: the leg sailed is the mission's last (only then do vessels arrive).
        waypoint: (B, 2) [m] the end of the leg sailed; leg_radius: [m] the leg
            is done when the formation centre is this close to it.
        motion: the obstacles' motion.
        drift: the current and wind (:class:`musv.disturbances.PackedDrift`).
        drifting: whether any drift acts; compensate: the vessels steer against their
            own estimate of it, filtered with time constant ``drift_tau`` [s].
        hold_speed: [m/s] the guidance's heading-hold speed (eq. 7), for the compensated command.
        limit_heading: the heading reference turns by at most ``max_turn`` (B, N)
            [rad] a step (``[simulation] heading_rate_limit``).
    """

    dt: float
    max_steps: int
    guidance_every: int
    tolerance: float
    goals: np.ndarray
    slots: np.ndarray
    final_leg: bool
    waypoint: np.ndarray
    leg_radius: float
    motion: Motion
    drift: PackedDrift
    drifting: bool
    compensate: bool
    drift_tau: float
    hold_speed: float
    limit_heading: bool
    max_turn: np.ndarray


class Sailing(NamedTuple):
    """What a fleet carries from step to step (and from call to call).

    Attributes:
        x: (B, N, 4) the model's state: ``(x, y, psi, r)`` [m, m, rad, rad/s] for
            eq. 6 (psi continuous), ``(x, y, -, -)`` for the kinematic vessel.
        u: (B, N, 2) the command applied over the last step (``(rudder, voltage)``
            or ``(heading, speed)``).
        autopilot: (B, N, 3) the autopilot's memory (:func:`musv.control.autopilot.autopilot_one`).
        drift: (B, N, 2) [m/s] each vessel's estimate of its drift.
        reference: (B, N) [rad] the heading reference handed to the autopilot (or
            sailed by the kinematic vessel) over the last step.
        arrived: (B, N) whether each vessel has reached its goal.
        previous: (B, N, 2) [m] the positions at the last sample (for closest approaches
            between samples).
        step: (B,) the next step to run; plans: (B,) plans made (which memory is in);
            status: (B,) a :class:`Status`.
        flagged: (B, N) the vessels that first had avoidance instances left out for
            want of slots (see :attr:`musv.guidance.GuidanceOutput.left_out`).
    """

    x: np.ndarray
    u: np.ndarray
    autopilot: np.ndarray
    drift: np.ndarray
    reference: np.ndarray
    arrived: np.ndarray
    previous: np.ndarray
    step: np.ndarray
    plans: np.ndarray
    status: np.ndarray
    flagged: np.ndarray


# Columns of the summary: floats (B, N_FLOATS) and integers (B, N_INTS), summed or
# kept as the steps go (see musv.sim.runs.RunSummary for their meaning).
(SAILING, PEAK_SPEED, CLOSEST_PAIR, CLOSEST_PAIR_TIME, CLEARANCE, FORMATION_SUM,
 FINAL_FORMATION, FIRST_LEFT_OUT) = range(8)
N_FLOATS = 8
SAMPLES, EXCEEDED, VIOLATIONS, LEFT_OUT, INFEASIBLE = range(5)
N_INTS = 5


class Summary(NamedTuple):
    """Each fleet's metrics as the steps go: arrival times (B, N) [s], floats, integers."""

    arrival: np.ndarray
    floats: np.ndarray
    ints: np.ndarray
    speed_tol: float


class Record(NamedTuple):
    """One fleet's log rows for a chunk of steps (C rows; none for a batch run).

    The columns of :class:`musv.log.SimLog`, row ``r`` for step ``first + r``;
    ``rows[0]`` counts the rows written. ``task``, ``contrib`` and ``active``
    have levels only when the log keeps them.
    """

    time: np.ndarray
    positions: np.ndarray
    velocity: np.ndarray
    unbounded: np.ndarray
    heading: np.ndarray
    task: np.ndarray
    contrib: np.ndarray
    active: np.ndarray
    arrived: np.ndarray
    actual_heading: np.ndarray
    actual_speed: np.ndarray
    yaw_rate: np.ndarray
    command: np.ndarray
    reference: np.ndarray
    obstacle_distance: np.ndarray
    obstacle_centres: np.ndarray
    leg: np.ndarray
    formation: np.ndarray
    filter_status: np.ndarray
    rows: np.ndarray
    leg_number: int


def new_summary(b: int, n: int, speed_tol: float) -> Summary:
    """A summary before the first step."""
    floats = np.zeros((b, N_FLOATS))
    floats[:, SAILING] = math.nan
    floats[:, [CLOSEST_PAIR, CLEARANCE]] = math.inf
    floats[:, [CLOSEST_PAIR_TIME, FIRST_LEFT_OUT]] = math.nan
    return Summary(np.full((b, n), math.nan), floats, np.zeros((b, N_INTS), dtype=np.int64), speed_tol)


@kernel(inline="always")
def _segment_min(sx: float, sy: float, ex: float, ey: float) -> tuple[float, float]:
    """Closest approach to the origin of a point moving straight from ``s`` to ``e``.

    Returns the distance and where along the way (0 at ``s``, 1 at ``e``).
    """
    dx, dy = ex - sx, ey - sy
    dd = dx * dx + dy * dy
    tau = 0.0 if dd <= 0.0 else min(max(-(sx * dx + sy * dy) / dd, 0.0), 1.0)
    cx, cy = sx + tau * dx, sy + tau * dy
    return math.sqrt(cx * cx + cy * cy), tau


@kernel(inline="always")
def _velocity(vessels, course, b, i, x, y, psi, command_0, command_1):
    """The hull's velocity over ground [m/s] at ``(x, y, psi)`` under the applied command.

    With (``course.drifting``) the drift there; then the same without it.
    """
    if vessels.model == Model.NOMOTO:
        speed = speed_of_voltage(vessels.nomoto[b, i], command_1)
        heading = psi
    else:
        speed = max(command_1, 0.0)
        heading = wrap_one(command_0)
    ox, oy = speed * math.cos(heading), speed * math.sin(heading)
    if course.drifting:
        dx, dy = drift_at(course.drift, b, x, y)
        return ox + dx, oy + dy, ox, oy
    return ox, oy, ox, oy


@kernel(inline="always")
def _integrate(vessels, course, sailing, b, i, dt):
    """Advance vessel ``i``'s state over ``dt`` under its applied command.

    Returns its own displacement through the water (what it would have
    sailed without the drift).
    """
    x = sailing.x[b, i]
    c0, c1 = sailing.u[b, i, 0], sailing.u[b, i, 1]
    if vessels.model != Model.NOMOTO:
        # Euler, exact for a velocity held over the step.
        x0, y0 = x[0], x[1]
        vx, vy, ox, oy = _velocity(vessels, course, b, i, x0, y0, 0.0, c0, c1)
        x[0], x[1] = x0 + dt * vx, y0 + dt * vy
        return (x0 + dt * ox) - x0, (y0 + dt * oy) - y0
    p = vessels.nomoto[b, i]
    half = 0.5 * dt
    x0, y0, psi0, r0 = x[0], x[1], x[2], x[3]
    a1x, a1y, o1x, o1y = _velocity(vessels, course, b, i, x0, y0, psi0, c0, c1)
    a1p, a1r = r0, yaw_acceleration(p, r0, c0)
    a2x, a2y, o2x, o2y = _velocity(vessels, course, b, i, x0 + half * a1x, y0 + half * a1y,
                                   psi0 + half * a1p, c0, c1)
    r2 = r0 + half * a1r
    a2p, a2r = r2, yaw_acceleration(p, r2, c0)
    a3x, a3y, o3x, o3y = _velocity(vessels, course, b, i, x0 + half * a2x, y0 + half * a2y,
                                   psi0 + half * a2p, c0, c1)
    r3 = r0 + half * a2r
    a3p, a3r = r3, yaw_acceleration(p, r3, c0)
    a4x, a4y, o4x, o4y = _velocity(vessels, course, b, i, x0 + dt * a3x, y0 + dt * a3y,
                                   psi0 + dt * a3p, c0, c1)
    r4 = r0 + dt * a3r
    a4p, a4r = r4, yaw_acceleration(p, r4, c0)
    sixth = dt / 6.0
    x[0] = x0 + sixth * (a1x + 2.0 * a2x + 2.0 * a3x + a4x)
    x[1] = y0 + sixth * (a1y + 2.0 * a2y + 2.0 * a3y + a4y)
    x[2] = psi0 + sixth * (a1p + 2.0 * a2p + 2.0 * a3p + a4p)
    x[3] = r0 + sixth * (a1r + 2.0 * a2r + 2.0 * a3r + a4r)
    if not course.compensate:
        return 0.0, 0.0
    # The same step without the drift, from the same start: the vessel's own motion.
    own = _own_rk4(vessels, b, i, x0, y0, psi0, r0, c0, c1, dt)
    return own[0] - x0, own[1] - y0


@kernel(inline="always")
def _own_rk4(vessels, b, i, x0, y0, psi0, r0, c0, c1, dt):
    """The RK4 step of eq. 6 with no drift: ``(x, y)`` at its end."""
    p = vessels.nomoto[b, i]
    half = 0.5 * dt
    speed = speed_of_voltage(p, c1)
    a1x, a1y, a1p, a1r = speed * math.cos(psi0), speed * math.sin(psi0), r0, yaw_acceleration(p, r0, c0)
    psi2, r2 = psi0 + half * a1p, r0 + half * a1r
    a2x, a2y, a2p, a2r = speed * math.cos(psi2), speed * math.sin(psi2), r2, yaw_acceleration(p, r2, c0)
    psi3, r3 = psi0 + half * a2p, r0 + half * a2r
    a3x, a3y, a3p = speed * math.cos(psi3), speed * math.sin(psi3), r3
    psi4 = psi0 + dt * a3p
    a4x, a4y = speed * math.cos(psi4), speed * math.sin(psi4)
    sixth = dt / 6.0
    return (x0 + sixth * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
            y0 + sixth * (a1y + 2.0 * a2y + 2.0 * a3y + a4y))


@kernel
def run_fleet(b, end, planner, vessels, course, sailing, summary, record):
    """Step fleet ``b`` from ``sailing.step[b]`` to arrival, time-out, leg's end or step ``end``.

    ``end`` is exclusive; sets ``sailing.status[b]`` (a :class:`Status`).
    """
    world, stack, grid, out, diag = planner.world, planner.stack, planner.grid, planner.out, planner.diag
    pos, head, spd = world.pos, world.head, world.spd
    heading_plan = planner.memory_a.heading  # both memories' (see Planner)
    n, m = pos.shape[1], world.shapes.shape[0]
    dt = course.dt
    nomoto = vessels.model == Model.NOMOTO
    logging = record.time.shape[0] > 0
    work = scratch(stack.max_levels, stack.max_neighbours, stack.safety.n_lines, stack.safety.max_neighbours)
    yaw = np.zeros(n)
    x, u, arrived, previous = sailing.x, sailing.u, sailing.arrived, sailing.previous
    floats, ints = summary.floats[b], summary.ints[b]
    # The gain of each vessel's drift estimate, a first-order filter of time constant drift_tau.
    gain = min(1.0, dt / course.drift_tau) if course.drift_tau > 0 else 1.0
    status = Status.RUNNING
    k = sailing.step[b]
    while k < end:
        t = k * dt
        # 1. What the sensors report (musv.dynamics: the model's outputs).
        for i in range(n):
            pos[b, i, 0], pos[b, i, 1] = x[b, i, 0], x[b, i, 1]
            if nomoto:
                head[b, i] = wrap_one(x[b, i, 2])
                spd[b, i] = speed_of_voltage(vessels.nomoto[b, i], u[b, i, 1])
                yaw[i] = x[b, i, 3]
            else:
                head[b, i] = wrap_one(u[b, i, 0])
                spd[b, i] = max(u[b, i, 1], 0.0)
        # 2. The obstacles now.
        for q in range(m):
            if world.shapes[q] == CIRCLE:
                world.circles[b, q, 0], world.circles[b, q, 1], world.obs_vel[b, q, 0], \
                    world.obs_vel[b, q, 1] = circle_at(course.motion, b, q, t)
        # 3. The plan, every guidance_every steps; the memory alternates between two buffers.
        leg_done = False
        if k % course.guidance_every == 0:
            if sailing.plans[b] % 2 == 0:
                prepare_fleet(b, world, stack, grid, planner.memory_a, planner.memory_b, out)
                plan_range(b * n, (b + 1) * n, world, stack, grid, planner.memory_a, planner.memory_b, out,
                           diag, work)
            else:
                prepare_fleet(b, world, stack, grid, planner.memory_b, planner.memory_a, out)
                plan_range(b * n, (b + 1) * n, world, stack, grid, planner.memory_b, planner.memory_a, out,
                           diag, work)
            sailing.plans[b] += 1
            dropped = 0
            for i in range(n):
                dropped += out.left_out[b, i]
            if dropped > 0 and ints[LEFT_OUT] == 0:
                floats[FIRST_LEFT_OUT] = t
                for i in range(n):
                    sailing.flagged[b, i] = out.left_out[b, i] > 0
            ints[LEFT_OUT] += dropped
            if not course.final_leg:
                cx, cy = 0.0, 0.0
                for i in range(n):
                    cx += pos[b, i, 0]
                    cy += pos[b, i, 1]
                cx, cy = cx / n, cy / n
                ex, ey = cx - course.waypoint[b, 0], cy - course.waypoint[b, 1]
                leg_done = math.sqrt(ex * ex + ey * ey) <= course.leg_radius
        if stack.safety.enabled:
            # Vessel-steps sailed on a plan the safety filter could not make safe (as the log counts them).
            for i in range(n):
                if out.filter_status[b, i] == INFEASIBLE_SAFEST:
                    ints[INFEASIBLE] += 1
        # 4. Arrivals and the sample's metrics (as musv.metrics reads the log).
        _sample(b, k, t, planner, course, sailing, summary)
        all_in = True
        for i in range(n):
            all_in = all_in and arrived[b, i]
        # 5. The command, saturated.
        for i in range(n):
            heading_ref, speed_ref = heading_plan[b, i], out.speed[b, i]
            if course.compensate:
                # Steer the velocity through the water so that the velocity over
                # ground is the plan's: w = v - c_hat.
                wx = out.velocity[b, i, 0] - sailing.drift[b, i, 0]
                wy = out.velocity[b, i, 1] - sailing.drift[b, i, 1]
                speed_ref = math.sqrt(wx * wx + wy * wy)
                if speed_ref >= course.hold_speed:
                    heading_ref = atan2(wy, wx)
            if nomoto and vessels.projected:
                # Sail the part of the plan the hull points along (the plan's, not the
                # rate-limited reference's: the speed follows where the plan leads).
                speed_ref = max(0.0, speed_ref * math.cos(heading_ref - head[b, i]))
            if course.limit_heading:
                heading_ref = limit_heading_one(sailing.reference[b, i], heading_ref, course.max_turn[b, i])
            sailing.reference[b, i] = heading_ref
            if nomoto:
                p = vessels.nomoto[b, i]
                rudder, voltage = autopilot_one(p, vessels.heading_pid[b, i], vessels.speed_pid[b, i],
                                                sailing.autopilot[b, i], heading_ref, speed_ref, head[b, i],
                                                spd[b, i], yaw[i], dt)
                u[b, i, 0], u[b, i, 1] = saturate_one(p, rudder, voltage, u[b, i, 0], dt)
            else:
                u[b, i, 0], u[b, i, 1] = wrap_one(heading_ref), max(speed_ref, 0.0)
        # 6. The log row.
        if logging:
            _log_row(record, b, t, planner, sailing, yaw)
        if all_in:
            floats[SAILING] = t
            status = Status.ARRIVED
            k += 1
            break
        if k == course.max_steps:
            status = Status.TIMED_OUT
            k += 1
            break
        # 7. The model over dt, and each vessel's drift estimate.
        for i in range(n):
            x0, y0 = x[b, i, 0], x[b, i, 1]
            previous[b, i, 0], previous[b, i, 1] = x0, y0
            ox, oy = _integrate(vessels, course, sailing, b, i, dt)
            if course.compensate:
                est = sailing.drift[b, i]
                sx = ((x[b, i, 0] - x0) - ox) / dt
                sy = ((x[b, i, 1] - y0) - oy) / dt
                est[0] = est[0] + gain * (sx - est[0])
                est[1] = est[1] + gain * (sy - est[1])
        k += 1
        if leg_done:
            status = Status.LEG_DONE
            break
    sailing.step[b] = k
    sailing.status[b] = status


@kernel(inline="always")
def _sample(b, k, t, planner, course, sailing, summary):
    """Fleet ``b``'s sample at step ``k`` (time ``t``), into its summary.

    Arrivals, the largest speed, the formation error and the clearances.
    """
    world = planner.world
    pos, speed, v_max = world.pos, planner.out.speed, planner.stack.v_max
    arrived, previous = sailing.arrived, sailing.previous
    floats, ints, arrival = summary.floats[b], summary.ints[b], summary.arrival[b]
    speed_tol = summary.speed_tol
    n, m = pos.shape[1], world.shapes.shape[0]
    dt = course.dt
    cx, cy = 0.0, 0.0
    for i in range(n):
        cx += pos[b, i, 0]
        cy += pos[b, i, 1]
    cx, cy = cx / n, cy / n
    worst2 = 0.0
    for i in range(n):
        px, py = pos[b, i, 0], pos[b, i, 1]
        gx, gy = px - course.goals[b, i, 0], py - course.goals[b, i, 1]
        if course.final_leg and not arrived[b, i] and math.sqrt(gx * gx + gy * gy) <= course.tolerance:
            arrived[b, i] = True
            arrival[i] = t
        floats[PEAK_SPEED] = max(floats[PEAK_SPEED], speed[b, i])
        if speed[b, i] > v_max[b, i] + speed_tol:
            ints[EXCEEDED] = 1
            ints[VIOLATIONS] += 1
        ox, oy = planner.out.formation[b, i, 0], planner.out.formation[b, i, 1]
        if math.isnan(ox):  # no behaviour set this step's slot: the leg's
            ox, oy = course.slots[b, i, 0], course.slots[b, i, 1]
        fx, fy = px - cx - ox, py - cy - oy
        floats[FORMATION_SUM] += fx * fx + fy * fy
        worst2 = max(worst2, fx * fx + fy * fy)
        for q in range(m):
            db, _, _ = obstacle_boundary(px, py, world.shapes[q], world.circles[b, q, 0],
                                         world.circles[b, q, 1], world.circles[b, q, 2], world.poly[b],
                                         world.poly_index[q], world.poly_index[q + 1])
            floats[CLEARANCE] = min(floats[CLEARANCE], db)
            fixed = (world.shapes[q] == CIRCLE and world.obs_vel[b, q, 0] == 0.0
                     and world.obs_vel[b, q, 1] == 0.0)
            if k > 0 and fixed:
                ox, oy = world.circles[b, q, 0], world.circles[b, q, 1]
                seg, _ = _segment_min(previous[b, i, 0] - ox, previous[b, i, 1] - oy, px - ox, py - oy)
                floats[CLEARANCE] = min(floats[CLEARANCE], seg - world.circles[b, q, 2])
        for j in range(i):
            rx, ry = px - pos[b, j, 0], py - pos[b, j, 1]
            if k > 0:  # on the segment sailed since the last sample, as musv.metrics
                d, tau = _segment_min(previous[b, i, 0] - previous[b, j, 0],
                                      previous[b, i, 1] - previous[b, j, 1], rx, ry)
                when = (k - 1) * dt + tau * dt
            else:
                d, when = math.sqrt(rx * rx + ry * ry), 0.0
            if d < floats[CLOSEST_PAIR]:  # the first closest approach
                floats[CLOSEST_PAIR], floats[CLOSEST_PAIR_TIME] = d, when
    floats[FINAL_FORMATION] = worst2
    ints[SAMPLES] += 1


@kernel(inline="always")
def _log_row(record, b, t, planner, sailing, yaw):
    """Row ``record.rows[0]`` of the chunk's log: fleet ``b`` at time ``t`` (yaw rates ``yaw``)."""
    world, out, diag = planner.world, planner.out, planner.diag
    pos, head, spd = world.pos[b], world.head[b], world.spd[b]
    heading, arrived, u = planner.memory_a.heading[b], sailing.arrived[b], sailing.u[b]
    levels = diag.task.shape[2]
    r = record.rows[0]
    n, m = pos.shape[0], world.shapes.shape[0]
    record.time[r] = t
    record.leg[r] = record.leg_number
    for i in range(n):
        record.positions[r, i, 0], record.positions[r, i, 1] = pos[i, 0], pos[i, 1]
        record.velocity[r, i, 0], record.velocity[r, i, 1] = out.velocity[b, i, 0], out.velocity[b, i, 1]
        record.unbounded[r, i, 0], record.unbounded[r, i, 1] = out.unbounded[b, i, 0], out.unbounded[b, i, 1]
        record.heading[r, i] = heading[i]
        record.formation[r, i, 0], record.formation[r, i, 1] = out.formation[b, i, 0], out.formation[b, i, 1]
        record.filter_status[r, i] = out.filter_status[b, i]
        for lv in range(levels):
            record.task[r, i, lv, 0] = diag.task[b, i, lv, 0]
            record.task[r, i, lv, 1] = diag.task[b, i, lv, 1]
            record.contrib[r, i, lv, 0] = diag.contrib[b, i, lv, 0]
            record.contrib[r, i, lv, 1] = diag.contrib[b, i, lv, 1]
            record.active[r, i, lv] = diag.active[b, i, lv]
        record.arrived[r, i] = arrived[i]
        record.actual_heading[r, i], record.actual_speed[r, i] = head[i], spd[i]
        record.yaw_rate[r, i] = yaw[i]
        record.command[r, i, 0], record.command[r, i, 1] = u[i, 0], u[i, 1]
        record.reference[r, i] = sailing.reference[b, i]
        for q in range(m):
            d, _, _ = obstacle_boundary(pos[i, 0], pos[i, 1], world.shapes[q], world.circles[b, q, 0],
                                        world.circles[b, q, 1], world.circles[b, q, 2], world.poly[b],
                                        world.poly_index[q], world.poly_index[q + 1])
            record.obstacle_distance[r, i, q] = d
    for q in range(m):
        if world.shapes[q] == CIRCLE:
            record.obstacle_centres[r, q, 0], record.obstacle_centres[r, q, 1] = (world.circles[b, q, 0],
                                                                                  world.circles[b, q, 1])
        else:
            start = world.poly_index[q]
            record.obstacle_centres[r, q, 0] = world.poly[b, start, 0]
            record.obstacle_centres[r, q, 1] = world.poly[b, start, 1]
    record.rows[0] = r + 1


@kernel(nogil=True)
def run_share(first, stride, end, planner, vessels, course, sailing, summary, record):
    """One thread's share of a batch: fleets ``first, first + stride, ...``, each to step ``end``.

    Interleaved, so that long and short runs spread over the threads.
    """
    for b in range(first, planner.world.pos.shape[0], stride):
        if sailing.status[b] == Status.RUNNING:
            run_fleet(b, end, planner, vessels, course, sailing, summary, record)


STACK_TYPED.extend([run_fleet, run_share])
