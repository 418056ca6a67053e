"""Collision avoidance (section III.B, eqs. 12-14) and the logical-priority rule.

Task, per obstacle or other vessel: the distance to it,
``sigma_a = D_a = |p_i - p_a|`` (eq. 14), desired value the safe distance
``d``; Jacobian ``J_a = (p_i - p_a)^T / D_a``. Eq. 8 gives eq. 12,
``v_a = lambda_a (d - D_a) (p_i - p_a) / D_a``: straight away from the obstacle.
An instance is active only while ``D_a < d``; its onset error ``d - D_a0`` is
taken when it becomes active and released when it ends (the caller keeps it,
see :class:`musv.guidance.GuidanceMemory`).

Safe distances: for a circular obstacle of radius ``r`` and influence radius
``r_in`` (IV.A: ``r_in = 0.2 r``) ``d = r + r_in`` from its centre; between
vessels ``d`` is the scenario's inter-vessel safe distance. A polygonal
obstacle has no centre: its task is the signed distance to its nearest
boundary point, desired value ``r_in``, Jacobian the outward normal there
(:mod:`musv.obstacles`). A moving obstacle is compensated like a moving vessel
(below).

Other vessels move. Eq. 12 is written for a fixed obstacle: the avoiding
vessel removes only its *own* approach, so a vessel that does not avoid back
(the lower-numbered one under the logical rule) can still close in and run
into it; with the NSB gain (0.025 1/s) the escape speed is centimetres per
second. Treating the other vessel as a moving obstacle, as task-priority
control does for any time-varying task, adds the speed at which it closes in
to the escape rate: ``sigma_dot = lambda (d - D_a)`` then holds for the
distance itself. Under ANSB the total escape rate stays capped at ``v_max``.
The compensation uses the other vessel's velocity from the fleet state
(heading and speed: telemetry on a real fleet, the last plan in the
kinematic simulation) and can be switched off with
``compensate_vessel_motion = false`` for the literal eq. 12.

Stack order among simultaneous avoidances: every active instance is a level
of its own, so an obstacle and two vessels at once are all in the stack, each
acting in the null space of the ones above it, in this fixed order: the
obstacles in scenario order (a fixed obstacle is the harder constraint), then
the other vessels by ascending number (the logical rule's own ranking).

Inter-vessel rules:

``"logical"`` (the paper's, III.B and Fig. 6)
    vessel ``i`` treats only vessels with smaller numbers as obstacles; USV 1
    reacts to no vessel, so two vessels never both swerve for each other.
``"symmetric"``
    every vessel avoids every other (the baseline "without collision
    avoidance strategy" of IV.D).

Gains: NSB, a constant ``lambda_a`` (IV.A: 0.025 1/s); ANSB, eq. 13,
``lambda_a = v_max / (d - D_a0)``, so ``|v_a| = v_max`` at onset and 0 at ``d``.

Activation (``activation``):

``"paper"`` (eqs. 12-13 as written)
    an instance acts exactly while ``D_a < d``. A vessel that the avoidance
    pushes out is released at ``d``, its mission takes it back in, and it
    is caught again: on/off along the safe circle, every activation at
    ``v_max`` under ANSB, however shallow the entry.
``"set-based"`` (after Moe, Antonelli, Teel, Pettersen and Schrimpf, 2016)
    the task is the set ``D_a >= d``. With ``r`` the *free plan* (what
    every level but the avoidance asks for, :mod:`musv.nsb.stack`, from the
    last step, carried in the memory) less the velocity of what is avoided,
    an instance starts to act inside the safe distance only if ``r`` leads
    into it (``J_a r < 0``), and it lets go once ``r`` leads out of it
    (``J_a r >= 0``) or the vessel is past ``d`` plus ``release_margin_m``.
    While it acts, its error is ``max(d - D_a, 0)``: outside ``d`` it holds
    the distance (the vessel slides along the safe circle) rather than
    pulling the vessel in. Under ANSB the gain is
    :class:`~musv.tasks.gains.DepthGain`, a push of ``v_max min((d - D_a) / h, 1)``
    (``h = push_depth_m``), continuous in ``D_a``, in place of eq. 13's
    onset gain. It goes round on a side chosen at onset and kept in its
    memory slot in place of the onset error (:func:`circulation`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, NamedTuple

import numpy as np

from musv.compiled import kernel
from musv.geometry import TINY, FloatArray
from musv.neighbours import BUILT, DONE, near_cell_slots
from musv.nsb.stack import FLEET, LEFT_OUT, PX, PY, VESSEL, VM, record_level, stack_constraint
from musv.obstacles import (
    CIRCLE,
    ON_BOUNDARY,
    Obstacle,
    circle_boundary,
    merge_overlapping,
    polygon_boundary_point,
)
from musv.tasks.base import STACKED, Limits, Task, TaskFunction, task_velocity
from musv.tasks.gains import CONSTANT, DepthGain, GainLaw, OnsetGain, gain_value, method_gain

if TYPE_CHECKING:
    from musv.fleet import FleetState
    from musv.scenario.schema import Scenario

INTER_VESSEL_RULES = ("logical", "symmetric")
#: When an avoidance instance acts (the module docstring).
ACTIVATIONS = ("paper", "set-based")
#: Engine codes of :data:`INTER_VESSEL_RULES`, in that order.
LOGICAL, SYMMETRIC = 0, 1


@kernel(inline="always")
def avoids(i: int, j: int, rule: int) -> bool:
    """Whether vessel ``i`` treats vessel ``j`` as an obstacle under ``rule``."""
    if rule == LOGICAL:
        return j < i
    return j != i


@kernel
def vessel_distance(pix: float, piy: float, pjx: float, pjy: float, i: int,
                    j: int) -> tuple[float, float, float]:
    """``(D_a, J_a)`` of eq. 14 for vessel ``i`` avoiding vessel ``j``.

    Returns:
        ``(D_a, ux, uy)``: the distance [m] and the Jacobian row, the unit
        vector from ``j`` to ``i``. Two vessels on one point push apart: the
        higher-numbered one along +x and the other along -x.
    """
    rx, ry = pix - pjx, piy - pjy
    d = math.sqrt(rx * rx + ry * ry)
    if d > TINY:
        inv = 1.0 / d
        return d, rx * inv, ry * inv
    return d, (1.0 if i >= j else -1.0), 0.0


@kernel(inline="always")
def closing_speed(ux: float, uy: float, vx: float, vy: float) -> float:
    """Speed [m/s] at which a vessel or obstacle moving at ``(vx, vy)`` closes in along ``u``.

    Another vessel j (or a moving obstacle) changes ``D_a`` by ``-u . v_j`` on
    its own (``u`` the unit vector from it to i). Where it closes in
    (``u . v_j > 0``) vessel i adds that speed to its escape; one moving away
    is not followed.
    """
    return max(ux * vx + uy * vy, 0.0)


class AvoidanceData(NamedTuple):
    """What the compiled collision avoidance reads, for B fleets.

    The obstacles themselves are the world's (:class:`musv.engine.groups.World`).

    Attributes:
        gains: (B, 2) the gain law ``(code, parameter)`` (:func:`musv.tasks.gains.gain_value`).
        vessel_safe: (B,) [m] the inter-vessel safe distance ``d``.
        vessel_reach: (B,) [m] ``d`` plus the release margin: how far the neighbour search looks.
        margin: (B,) [m] the release margin past ``d`` (0 under the paper's activation).
        rule: the inter-vessel rule's code (:data:`INTER_VESSEL_RULES`).
        compensate: add the closing speed of moving vessels and obstacles.
        set_based: the set-based activation (else the paper's, on exactly while ``D_a < d``).
        max_obstacles: obstacle instances a vessel carries at once.
        met_as: (B, M, 4) ``(x, y, r, d)`` [m] of the circle an obstacle is met
            as when fixed circles whose safe circles overlap are met as one
            (:func:`musv.obstacles.merge_overlapping`; the first of the group),
            NaN where an obstacle is met as itself.
        met_through: (B, M) an obstacle met through the first of its group
            (it acts through that one's instance, never its own).
    """

    gains: np.ndarray
    vessel_safe: np.ndarray
    vessel_reach: np.ndarray
    margin: np.ndarray
    rule: int
    compensate: bool
    set_based: bool
    max_obstacles: int
    met_as: np.ndarray
    met_through: np.ndarray


@kernel(inline="always")
def acts(set_based: bool, was_acting: bool, dist: float, safe: float, ux: float, uy: float,
         fx: float, fy: float) -> bool:
    """Whether an avoidance instance acts this step (``dist`` within the safe distance plus margin).

    The paper's activation: while ``dist < safe``. The set-based one: not if
    the free plan, relative to what is avoided, ``(fx, fy)``, leads away from
    it along ``u`` (the distance would grow without the avoidance; NaN,
    before a first step: it does not); else if it acted last step, or it is
    inside the safe distance.
    """
    if not set_based:
        return dist < safe
    if ux * fx + uy * fy >= 0.0:
        return False  # the free plan leaves the obstacle on its own: let it go
    return was_acting or dist < safe


#: A free plan whose slide along the safe circle is below this share of its
#: speed has no side of its own: the set-based avoidance goes round to starboard.
SIDE_CLEAR = 0.1
#: The side kept by a set-based instance: round the obstacle with it to port or starboard
#: of the approach.
PORT, STARBOARD = 1.0, -1.0


@kernel(inline="always")
def circulation(side: float, ux: float, uy: float, rx: float, ry: float) -> tuple[float, float, float]:
    """The side a set-based instance goes round on, and the velocity that keeps it going round.

    Args:
        side: the side kept since onset (:data:`PORT` or :data:`STARBOARD`), NaN at onset.
        ux: the Jacobian row, the unit vector from the obstacle to the vessel, ``x``,
        uy: and ``y``.
        rx: the free plan relative to the obstacle's motion, ``x`` (NaN before a first step),
        ry: and ``y``.

    Returns:
        ``(side, cx, cy)``. At onset the side is the free plan's own slide
        along the circle when it has one (more than :data:`SIDE_CLEAR` of its
        speed), else starboard, as a vessel alters course under COLREG. The
        velocity ``c t`` along the tangent ``t`` of that side makes up what the
        free plan asks for into the obstacle, which the avoidance takes out:
        ``c = max(0, -u . r - t . r)``. So a vessel whose mission leads
        straight through the obstacle's centre (no slide at all) goes round
        at the speed it was asked to approach, and one already sliding fast
        enough gets nothing.
    """
    tx, ty = side * -uy, side * ux  # the tangent of the side (port: u turned +90 degrees)
    if math.isnan(rx) or math.isnan(ry):
        return (STARBOARD if math.isnan(side) else side), 0.0, 0.0
    if math.isnan(side):
        along = -uy * rx + ux * ry  # the free plan's slide, toward port positive
        clear = abs(along) > SIDE_CLEAR * math.sqrt(rx * rx + ry * ry)
        side = (PORT if along > 0.0 else STARBOARD) if clear else STARBOARD
        tx, ty = side * -uy, side * ux
    c = max(0.0, -(ux * rx + uy * ry) - (tx * rx + ty * ry))
    return side, c * tx, c * ty


@kernel(_nrt=False)
def neighbours_block(w, state, index, near, safe_distances, rule, pos, grid):
    """The other vessels within the safe distance of each of the block's first ``w`` vessels.

    Distances of eq. 14, by ascending number, at most K of them (the lowest
    numbers). A dense loop for a small fleet, the grid (:mod:`musv.neighbours`) for a
    large one. Writes the block's neighbour lists ``near``: (BLOCK, K) their
    numbers, their distances, (BLOCK, K, 2) the Jacobian rows and (BLOCK,)
    how many; adds those left out to the block's LEFT_OUT row. Its own pass
    over the block, ahead of the stack: it depends only on the positions.
    """
    near_j, near_d, near_u, near_n = near
    start, order, frame = grid.start, grid.order, grid.frame
    n = pos.shape[1]
    cap_near = near_j.shape[1]
    for k in range(w):
        fb, i = index[FLEET + k], index[VESSEL + k]
        px, py = state[PX + k], state[PY + k]
        built = frame[fb, BUILT] != 0.0
        safe = safe_distances[fb]
        n_near, left_out = 0, 0
        if safe > 0.0:
            # Cells of side at least 2d (the largest reach of the stack's
            # behaviours): the disc of radius d around the vessel overlaps at
            # most 2 x 2 of them.
            for q in range(4):
                slot0, slot1, go = near_cell_slots(q, fb, px, py, safe, n, start, frame)
                if go == DONE:
                    break
                for slot in range(slot0, slot1):
                    j = order[fb, slot] if built else slot
                    if not avoids(i, j, rule):
                        continue
                    qx, qy = px - pos[fb, j, 0], py - pos[fb, j, 1]
                    if qx * qx + qy * qy >= safe * safe:
                        continue  # outside the safe distance (the cheap test first)
                    dist, ux, uy = vessel_distance(px, py, pos[fb, j, 0], pos[fb, j, 1], i, j)
                    if not dist < safe:
                        continue
                    # sorted by number, at most K long (the lowest numbers)
                    if n_near == cap_near:
                        left_out += 1
                        if j > near_j[k, cap_near - 1]:
                            continue
                        n_near -= 1
                    r = n_near
                    while r > 0 and near_j[k, r - 1] > j:
                        near_j[k, r], near_d[k, r] = near_j[k, r - 1], near_d[k, r - 1]
                        near_u[k, r, 0], near_u[k, r, 1] = near_u[k, r - 1, 0], near_u[k, r - 1, 1]
                        r -= 1
                    near_j[k, r], near_d[k, r], near_u[k, r, 0], near_u[k, r, 1] = j, dist, ux, uy
                    n_near += 1
        near_n[k] = n_near
        index[LEFT_OUT + k] += left_out


@kernel(_nrt=False)
def avoidance_level(data, dense, slot, block):
    """Eqs. 12-14 (``sigma = D_a``, ``sigma_d = d``) for the vessels of a block, vessel by vessel.

    The obstacles in scenario order first, then the other vessels within the
    safe distance by ascending number; each acting instance is a level of the
    vessel's stack of its own (:func:`musv.nsb.stack.stack_constraint`), and keeps
    its onset error ``d - D_a0`` (eq. 13; set-based: its side) in the vessel's memory slots from
    ``slot`` on (obstacle ``q`` as ``q``, vessel ``j`` as ``M + j``, whatever
    the behaviour's place in the stack). The two kinds of instance are written
    out, not one inlined helper: with the helper the N = 10 000 step measured
    about 50 % slower.
    """
    # One name a field, each its own assignment (Numba's inliner, which puts
    # this body into the engine's, is safest with plain ones).
    state = block.state
    index = block.index_rows
    w = block.w
    pos = block.world.pos
    head = block.world.head
    spd = block.world.spd
    shapes = block.world.shapes
    circles = block.world.circles
    obs_vel = block.world.obs_vel
    poly = block.world.poly
    poly_index = block.world.poly_index
    cand = block.grid.cand
    n_cand = block.grid.n_cand
    id_in = block.memory_in.instance
    onset_in = block.memory_in.onset
    id_out = block.memory_out.instance
    onset_out = block.memory_out.onset
    projection = block.projection
    keep_records = block.record
    records = block.rec
    near_j = block.near[0]
    near_d = block.near[1]
    near_u = block.near[2]
    near_n = block.near[3]
    m = shapes.shape[0]
    n_slots_max = data.max_obstacles + near_j.shape[1]
    free_in = block.memory_in.free
    set_based = data.set_based
    met_as = data.met_as
    met_through = data.met_through
    n_met = met_through.shape[1]
    neighbours_block(w, state, index, block.near, data.vessel_reach, data.rule, pos, block.grid)
    for k in range(w):
        fb, i = index[FLEET + k], index[VESSEL + k]
        px, py, vm = state[PX + k], state[PY + k], state[VM + k]
        fx, fy, margin = 0.0, 0.0, 0.0
        if set_based:  # read only where it is used: a large fleet reads its memory out of order
            fx, fy, margin = free_in[fb, i, 0], free_in[fb, i, 1], data.margin[fb]
        law, parameter = int(data.gains[fb, 0]), data.gains[fb, 1]
        cap = law != CONSTANT  # an adaptive law promises |rate| <= v_max
        # The instances acting at the last step, for their onset errors: the
        # slots in use run up to the first empty one (-1).
        n_prev = 0
        while n_prev < n_slots_max and id_in[fb, i, slot + n_prev] >= 0:
            n_prev += 1
        n_slots, left_out = 0, 0
        n_check = n_cand[fb, i] if n_cand[fb, i] >= 0 else m
        for c in range(n_check):
            q = cand[fb, i, c] if n_cand[fb, i] >= 0 else c
            cx, cy = circles[fb, q, 0], circles[fb, q, 1]
            radius, safe = circles[fb, q, 2], circles[fb, q, 3]
            if q < n_met:  # (a task may know fewer obstacles than the world holds)
                if met_through[fb, q]:
                    continue  # its group is met as one, through its first
                if not math.isnan(met_as[fb, q, 3]):
                    cx, cy = met_as[fb, q, 0], met_as[fb, q, 1]
                    radius, safe = met_as[fb, q, 2], met_as[fb, q, 3]
            reach = safe + margin
            if shapes[q] == CIRCLE:
                rx, ry = px - cx, py - cy
                if rx * rx + ry * ry >= reach * reach:
                    continue  # out of reach: inactive (the cheap test first)
                db, ux, uy = circle_boundary(px, py, cx, cy, radius)
            else:
                db, ux, uy = polygon_boundary_point(px, py, poly[fb], poly_index[q], poly_index[q + 1])
            dist = db + radius
            if not dist < reach:
                continue
            e0 = math.nan
            for r in range(n_prev):  # the onset follows the obstacle
                if id_in[fb, i, slot + r] == q:
                    e0 = onset_in[fb, i, slot + r]
                    break
            # The free plan relative to the obstacle's own motion (set-based release).
            ax, ay = fx, fy
            if set_based:
                ax, ay = fx - obs_vel[fb, q, 0], fy - obs_vel[fb, q, 1]
            if not acts(set_based, not math.isnan(e0), dist, safe, ux, uy, ax, ay):
                continue
            if n_slots == data.max_obstacles:
                left_out += 1
                continue
            e = max(safe - dist, 0.0)  # the paper's: > 0 here; set-based: held at d outside it
            wx, wy = 0.0, 0.0
            if set_based:  # the slot keeps the side gone round on (the gain needs no onset)
                e0, wx, wy = circulation(e0, ux, uy, ax, ay)
            e0 = e if math.isnan(e0) else e0  # taken when it becomes active
            id_out[fb, i, slot + n_slots] = q
            onset_out[fb, i, slot + n_slots] = e0
            n_slots += 1
            lam = gain_value(law, parameter, e, e0, vm)
            ff = 0.0
            if data.compensate:
                ff = closing_speed(ux, uy, obs_vel[fb, q, 0], obs_vel[fb, q, 1])
            vx, vy = task_velocity(ux, uy, 0.0, 0.0, e, 0.0, lam, ff, cap, vm)
            vx, vy = vx + wx, vy + wy
            gx, gy, s = stack_constraint(state, k, ux, uy, 0.0, 0.0, vx, vy, projection)
            if keep_records:
                record_level(k, index, records, dense + q, vx, vy, gx, gy, s)
        safe = data.vessel_safe[fb]
        for q in range(near_n[k]):
            j = near_j[k, q]
            dist, ux, uy = near_d[k, q], near_u[k, q, 0], near_u[k, q, 1]
            e0 = math.nan
            for r in range(n_prev):  # the onset follows the vessel, not the slot
                if id_in[fb, i, slot + r] == m + j:
                    e0 = onset_in[fb, i, slot + r]
                    break
            sj = spd[fb, j]
            vjx, vjy = sj * math.cos(head[fb, j]), sj * math.sin(head[fb, j])
            ax, ay = fx - vjx, fy - vjy
            if not acts(set_based, not math.isnan(e0), dist, safe, ux, uy, ax, ay):
                continue
            e = max(safe - dist, 0.0)
            wx, wy = 0.0, 0.0
            if set_based:
                e0, wx, wy = circulation(e0, ux, uy, ax, ay)
            e0 = e if math.isnan(e0) else e0
            id_out[fb, i, slot + n_slots] = m + j
            onset_out[fb, i, slot + n_slots] = e0
            n_slots += 1
            lam = gain_value(law, parameter, e, e0, vm)
            ff = 0.0
            if data.compensate:
                ff = closing_speed(ux, uy, vjx, vjy)
            vx, vy = task_velocity(ux, uy, 0.0, 0.0, e, 0.0, lam, ff, cap, vm)
            vx, vy = vx + wx, vy + wy
            gx, gy, s = stack_constraint(state, k, ux, uy, 0.0, 0.0, vx, vy, projection)
            if keep_records:
                record_level(k, index, records, dense + m + j, vx, vy, gx, gy, s)
        if n_slots < n_slots_max:
            id_out[fb, i, slot + n_slots] = -1  # the end of the slots in use
        index[LEFT_OUT + k] += left_out
    return STACKED


@kernel
def avoidance_reach(data, b):
    """Vessels need the others within the inter-vessel safe distance (plus the release margin)."""
    return data.vessel_reach[b]


def polygon_signed_distance(points: FloatArray, vertices: FloatArray) -> tuple[FloatArray, FloatArray]:
    """A polygon's ``sigma`` and ``J`` (eq. 14 for an outline), in NumPy.

    Args:
        points: (N, 2) [m].
        vertices: (V, 2) [m] the outline, not repeated at the end, either orientation.

    Returns:
        ``(distance, normal)``: (N,) [m] the signed distance to the nearest
        boundary point (negative inside, by even-odd ray casting); (N, 2) its
        gradient, the unit vector from that point to the point (reversed
        inside); within :data:`musv.obstacles.ON_BOUNDARY` of the outline, the
        nearest edge's outward normal.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    a = np.asarray(vertices, dtype=float).reshape(-1, 2)
    b = np.roll(a, -1, axis=0)
    edge = b - a  # (V, 2)
    rel = p[:, None, :] - a[None, :, :]  # (N, V, 2)
    t = np.clip(np.sum(rel * edge, axis=-1) / np.maximum(np.sum(edge * edge, axis=-1), TINY), 0.0, 1.0)
    gap = rel - t[..., None] * edge  # the point minus its nearest point on each edge
    dist = np.sqrt(np.sum(gap * gap, axis=-1))
    nearest = np.argmin(dist, axis=1)
    rows = np.arange(len(p))
    best, away = dist[rows, nearest], gap[rows, nearest]
    py = p[:, None, 1]
    crosses = (a[None, :, 1] > py) != (b[None, :, 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[None, :, 0] + (py - a[None, :, 1]) * edge[None, :, 0] / edge[None, :, 1]
    inside = np.sum(crosses & (p[:, None, 0] < x_cross), axis=1) % 2 == 1
    sign = np.where(inside, -1.0, 1.0)
    on = best <= ON_BOUNDARY
    normal = np.zeros_like(p)
    normal[~on] = sign[~on, None] * away[~on] / best[~on, None]
    ccw = np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]) > 0.0  # positive shoelace area
    e = edge[nearest]
    # The outward normal: to the right of an edge of an anticlockwise outline.
    out = np.column_stack([e[:, 1], -e[:, 0]]) * (1.0 if ccw else -1.0)
    out /= np.maximum(np.sqrt(np.sum(out * out, axis=1, keepdims=True)), TINY)
    normal[on] = out[on]
    return np.where(on, best, sign * best), normal


@dataclass(frozen=True)
class CollisionAvoidance(Task):
    """Keep each vessel outside the safe distance of obstacles and other vessels (eqs. 12-14).

    Attributes:
        obstacles: the M obstacles (circles, polygons, fixed or moving).
        vessel_safe_distance: [m] ``d`` between two vessels.
        n_vessels: N, the fleet's size (one instance per other vessel).
        rule: which vessels each vessel avoids (:data:`INTER_VESSEL_RULES`).
        gain_law: constant (NSB), :class:`OnsetGain` (ANSB, the paper's
            activation) or :class:`~musv.tasks.gains.DepthGain` (ANSB, set-based).
        compensate_vessel_motion: add the closing speed of moving vessels and
            obstacles to the escape rate.
        activation: ``"paper"`` or ``"set-based"`` (:data:`ACTIVATIONS`, the module docstring).
        release_margin: [m] past the safe distance, a set-based instance lets go
            whatever the free plan.
        met_as: each obstacle as it is met (:func:`musv.obstacles.merge_overlapping`:
            a group of fixed circles whose safe circles overlap is met as one
            circle, through its first; None for the others); ``()``: each as itself.
    """

    kind = "collision_avoidance"
    Data = AvoidanceData
    level = avoidance_level
    reach = avoidance_reach

    @dataclass(frozen=True)
    class Params:
        """``[guidance.collision_avoidance]`` of a scenario file."""

        gain_per_s: float = 0.025
        """NSB gain ``lambda_a`` [1/s] (IV.A)."""
        vessel_safe_distance_m: float = 5.0
        """Safe distance ``d`` between two vessels [m]."""
        inter_vessel_rule: Literal["logical", "symmetric"] = "logical"
        """Which vessels each vessel avoids (III.B)."""
        compensate_vessel_motion: bool = True
        """Also move away at the speed another vessel closes in (see the module docstring)."""
        activation: Literal["paper", "set-based"] = "paper"
        """When an instance acts: on exactly inside the safe distance (eqs. 12-13), or set-based."""
        release_margin_m: float = 1.0
        """Set-based: past the safe distance by this much [m], an instance lets go in any case."""
        push_depth_m: float = 2.0
        """Set-based under ANSB: the depth inside the safe distance [m] at which the push reaches v_max."""
        merge_overlapping_obstacles: bool = True
        """Meet fixed circles whose safe circles overlap as one circle holding them all."""

    obstacles: tuple[Obstacle, ...]
    vessel_safe_distance: float
    n_vessels: int
    gain_law: GainLaw
    rule: str = "logical"
    compensate_vessel_motion: bool = True
    activation: str = "paper"
    release_margin: float = 1.0
    met_as: tuple[Obstacle | None, ...] = ()

    def __post_init__(self) -> None:
        """Refuse an inter-vessel rule or activation not in their lists, and a negative margin."""
        if self.rule not in INTER_VESSEL_RULES:
            raise ValueError(f"inter-vessel rule must be one of {INTER_VESSEL_RULES}, "
                             f"got {self.rule!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {ACTIVATIONS}, got {self.activation!r}")
        if not self.release_margin >= 0.0:
            raise ValueError(f"release margin must be >= 0 m, got {self.release_margin!r}")
        if self.met_as and len(self.met_as) != len(self.obstacles):
            raise ValueError(f"met_as must have one entry per obstacle ({len(self.obstacles)}), "
                             f"got {len(self.met_as)}")

    @classmethod
    def from_scenario(cls, scenario: Scenario, params: CollisionAvoidance.Params) -> CollisionAvoidance:
        """Avoid ``scenario``'s obstacles and vessels with its method's gain law.

        Under ANSB: eq. 13 with the paper's activation, :class:`DepthGain` with the set-based one.
        Overlapping fixed circles are met as one unless that circle would hold a
        vessel's start or goal (``merge_overlapping_obstacles``).
        """
        set_based = params.activation == "set-based"
        adaptive = DepthGain(params.push_depth_m) if set_based else OnsetGain()
        obstacles = tuple(scenario.obstacles)
        met_as: tuple[Obstacle | None, ...] = ()
        if params.merge_overlapping_obstacles:
            keep_clear = np.concatenate([scenario.initial_positions(), scenario.goals()])
            met_as = merge_overlapping(obstacles, keep_clear)
            if met_as == obstacles:
                met_as = ()
        return cls(
            obstacles=obstacles,
            met_as=met_as,
            vessel_safe_distance=params.vessel_safe_distance_m,
            n_vessels=len(scenario.vessels),
            rule=params.inter_vessel_rule,
            gain_law=method_gain(scenario.guidance.method, params.gain_per_s, adaptive),
            compensate_vessel_motion=params.compensate_vessel_motion,
            activation=params.activation,
            release_margin=params.release_margin_m if set_based else 0.0,
        )

    @property
    def set_based(self) -> bool:
        """Whether the activation is set-based."""
        return self.activation == "set-based"

    @property
    def reads_free_plan(self) -> bool:
        """The set-based activation reads the free plan (to decide when to let go)."""
        return self.set_based

    def obstacle_margin(self) -> float:
        """How far past an obstacle's safe distance [m] an instance may still act.

        The release margin, and, for the first of a group met as one, how far
        the group's safe circle reaches past its own.
        """
        margin = self.release_margin if self.set_based else 0.0
        extra = 0.0
        for own, met in zip(self.obstacles, self.met_as, strict=False):
            if met is not None and met is not own:
                # |p - c_own| <= |p - c_met| + |c_met - c_own|: within the group's reach.
                shift = math.hypot(met.centre[0] - own.centre[0], met.centre[1] - own.centre[1])
                extra = max(extra, met.safe_distance + shift - own.safe_distance)
        return margin + extra

    @property
    def rule_code(self) -> int:
        """The engine code of :attr:`rule`."""
        return INTER_VESSEL_RULES.index(self.rule)

    @property
    def n_obstacles(self) -> int:
        """M, the number of obstacles."""
        return len(self.obstacles)

    @property
    def n_instances(self) -> int:
        """M + N: one instance per obstacle, then one per vessel (the vessel itself never acts)."""
        return self.n_obstacles + self.n_vessels

    def max_levels(self, limits: Limits) -> int:
        """At most ``limits.max_obstacles`` obstacles and ``limits.max_neighbours`` vessels at once."""
        return min(limits.max_obstacles, self.n_obstacles) + min(limits.max_neighbours, self.n_vessels)

    def n_slots(self, limits: Limits) -> int:
        """One slot per instance that may act at once: its number and onset error ``d - D_a0`` [m]."""
        return limits.max_obstacles + limits.max_neighbours

    @classmethod
    def empty(cls, n_batch: int, n_vessels: int, limits: Limits) -> AvoidanceData:
        """Zero gains and safe distances for B fleets without collision avoidance."""
        zero = np.zeros(n_batch)
        return AvoidanceData(gains=np.zeros((n_batch, 2)), vessel_safe=zero, vessel_reach=zero.copy(),
                             margin=zero.copy(), rule=LOGICAL, compensate=False, set_based=False,
                             max_obstacles=int(limits.max_obstacles), met_as=np.zeros((n_batch, 0, 4)),
                             met_through=np.zeros((n_batch, 0), dtype=np.bool_))

    @classmethod
    def pack(cls, tasks: Sequence[Task], n_vessels: int, limits: Limits) -> AvoidanceData:
        """The ``Data`` of B fleets' avoidance.

        Every fleet must have the same inter-vessel rule and motion
        compensation, and ``n_vessels`` vessels.
        """
        gains = np.zeros((len(tasks), 2))
        safe = np.zeros(len(tasks))
        margin = np.zeros(len(tasks))
        m = max([len(getattr(t, "obstacles", ())) for t in tasks], default=0)
        met_as = np.full((len(tasks), m, 4), np.nan)
        met_through = np.zeros((len(tasks), m), dtype=np.bool_)
        rules = set()
        for b, task in enumerate(tasks):
            if not isinstance(task, CollisionAvoidance):
                raise TypeError(f"fleet {b}: expected a CollisionAvoidance, got {type(task).__name__}")
            if task.n_vessels != n_vessels:
                raise ValueError(f"fleet {b}: avoidance is set for {task.n_vessels} vessels, the fleet "
                                 f"has {n_vessels}")
            gains[b] = (task.gain_law.code, task.gain_law.parameter)
            safe[b] = task.vessel_safe_distance
            margin[b] = task.release_margin if task.set_based else 0.0
            for q, (own, met) in enumerate(zip(task.obstacles, task.met_as, strict=False)):
                if met is None:
                    met_through[b, q] = True
                elif met is not own:
                    met_as[b, q] = (met.centre[0], met.centre[1], met.radius, met.safe_distance)
            rules.add((task.rule, task.compensate_vessel_motion, task.activation))
        if len(rules) > 1:
            raise ValueError("every fleet of a batch must have the same inter-vessel rule, motion "
                             f"compensation and activation, got {sorted(rules)}")
        rule, compensate, activation = rules.pop()
        return AvoidanceData(gains=gains, vessel_safe=safe, vessel_reach=safe + margin, margin=margin,
                             rule=INTER_VESSEL_RULES.index(rule), compensate=bool(compensate),
                             set_based=activation == "set-based", max_obstacles=int(limits.max_obstacles),
                             met_as=met_as, met_through=met_through)

    def labels(self) -> tuple[str, ...]:
        """``avoid_obstacle_1 ...`` in scenario order, then ``avoid_usv_1 ...`` by vessel number."""
        obstacles = tuple(f"avoid_obstacle_{k + 1}" for k in range(self.n_obstacles))
        return obstacles + tuple(f"avoid_usv_{j + 1}" for j in range(self.n_vessels))

    def task_function(self, positions: FloatArray, fleet: FleetState) -> TaskFunction:
        """Eqs. 12-14 in NumPy: one instance per obstacle (scenario order), then one per vessel.

        Obstacle ``q``: a circle's ``sigma = |p - c(t)|`` (its centre at
        ``fleet.time``), ``J`` the unit vector from the centre (+x on it),
        ``sigma_d = r + r_in``; a polygon's ``sigma`` its signed boundary
        distance, ``J`` the outward normal (:func:`polygon_signed_distance`),
        ``sigma_d = r_in``. Vessel ``j``: ``sigma = |p - p_j|`` with ``p_j``
        from ``fleet``, ``J`` the unit vector from ``p_j`` (of two vessels on
        one point, the higher-numbered pushed along +x), ``sigma_d`` the
        inter-vessel safe distance, acting only where the inter-vessel rule
        says so (NaN for a vessel and itself). Each acts while
        ``sigma < sigma_d``; with motion compensation a moving obstacle or
        vessel that closes in along ``J`` adds that speed as a feed-forward.
        Activity ignores :class:`Limits` (the engine's cap on instances acting at once).
        An obstacle met as one with others (:attr:`met_as`) is the group's circle
        for the first of the group, and never acts for the rest (``sigma`` NaN).
        """
        p = np.asarray(positions, dtype=float)
        n, m = len(p), self.n_obstacles
        k_all = m + self.n_vessels
        sigma = np.full((n, k_all), np.nan)
        jac = np.zeros((n, k_all, 2))
        desired = np.zeros((n, k_all))
        active = np.zeros((n, k_all), dtype=bool)
        ff = np.zeros((n, k_all))
        t = float(fleet.time)
        for q, obstacle in enumerate(self.met_as or self.obstacles):
            velocity = np.zeros(2)
            if obstacle is None:
                continue  # met through the first of its group
            if obstacle.shape == "polygon":
                dist, u = polygon_signed_distance(p, np.asarray(obstacle.vertices, dtype=float))
            else:
                rel = p - obstacle.centre_at(t)
                dist = np.sqrt(np.sum(rel * rel, axis=1))
                u = np.tile([1.0, 0.0], (n, 1))
                far = dist > TINY
                u[far] = rel[far] / dist[far, None]
                velocity = obstacle.velocity_at(t)
            sigma[:, q], jac[:, q], desired[:, q] = dist, u, obstacle.safe_distance
            active[:, q] = dist < obstacle.safe_distance
            ff[:, q] = np.maximum(u @ velocity, 0.0)
        others = np.asarray(fleet.positions, dtype=float)
        own_velocity = np.asarray(fleet.speeds, dtype=float)[:, None] * np.column_stack(
            [np.cos(fleet.headings), np.sin(fleet.headings)])
        numbers = np.arange(n)
        rule = self.rule_code
        for j in range(self.n_vessels):
            q = m + j
            rel = p - others[j]
            dist = np.sqrt(np.sum(rel * rel, axis=1))
            u = np.zeros((n, 2))
            u[:, 0] = np.where(numbers >= j, 1.0, -1.0)
            far = dist > TINY
            u[far] = rel[far] / dist[far, None]
            sigma[:, q], jac[:, q], desired[:, q] = dist, u, self.vessel_safe_distance
            sigma[j, q] = np.nan  # not an instance of vessel j itself
            allowed = (numbers > j) if rule == LOGICAL else (numbers != j)
            active[:, q] = allowed & (dist < self.vessel_safe_distance)
            ff[:, q] = np.maximum(u @ own_velocity[j], 0.0)
        if not self.compensate_vessel_motion:
            ff[:] = 0.0
        return TaskFunction(sigma=sigma[..., None], jacobian=jac[:, :, None, :], desired=desired[..., None],
                            active=active, feedforward=np.where(active, ff, 0.0))
