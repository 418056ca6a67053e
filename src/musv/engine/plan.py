"""One guidance step for a batch of fleets, compiled: the whole NSB / ANSB law in one place.

Everything the guidance computes for one vessel happens in
:func:`plan_vessels`, in the order of section III:

1. every behaviour of the priority stack is evaluated for the vessel (eq. 8
   through :func:`musv.tasks.base.task_velocity`, with the geometry of
   :mod:`musv.tasks.target`, :mod:`musv.tasks.avoidance`,
   :mod:`musv.tasks.formation` and :mod:`musv.obstacles`, and the gain laws of
   :mod:`musv.tasks.gains`); only the instances that act enter the vessel's
   own stack (an inactive level is exactly a no-op, :mod:`musv.nsb.fusion`);
2. they are fused by null-space projection (eq. 4,
   :func:`musv.nsb.fusion.project_step`);
3. under ANSB the speed is bounded by ``v_max`` keeping priority
   (:func:`musv.nsb.speed_bound.bound_factor`);
4. the expected heading (eq. 7) and speed are derived.

Steps 1-3 run level by level, each acting instance fused and bounded as it
comes (:func:`stack_level`, the same arithmetic in the same order as
running the fusion and then the bound). Vessels go in blocks of
:data:`BLOCK`, their state in rows of one flat array: a behaviour with one
instance per vessel (target reaching, formation) is then one loop over the
block's vessels that reads and writes only those rows, which the compiler
turns into SIMD code (:func:`single_level`); collision avoidance, whose
instances vary from vessel to vessel, goes vessel by vessel (its section of
:func:`plan_vessels`).

Arrays are shaped (B fleets, N vessels, ...): a single fleet is a batch of
one (:class:`musv.guidance.Guidance`), a Monte-Carlo study is a batch of
thousands (:mod:`musv.engine.runs`). Every vessel of every fleet is planned
independently of the others' plans, so a fleet's result does not depend on
what else is in the batch, nor on the number of threads.

Small batches are planned on one thread (:func:`plan_batch_serial`), large
ones on every core (:func:`plan_batch`); the two differ only in the loop
over vessels. :func:`plan_batch_by_address` is the serial one with the
arrays that stay put from call to call passed by address, for the calls of a
:class:`musv.engine.batch.Workspace` (a small fleet's step is short enough
for Numba's conversion of each array argument to count). A process that
plans only small batches never starts Numba's thread pool, so it can fork
worker processes safely.

Other vessels are found by a dense loop for small fleets and on a grid
(:mod:`musv.engine.neighbours`) for large ones; each vessel keeps at most
``max_neighbours`` vessel-avoidance instances at once, the lowest-numbered
(the logical rule's own ranking), and counts any it had to leave out.

Adding a behaviour: its module in :mod:`musv.tasks` (class, ``CODE``, compiled
geometry) and one branch in :func:`single_level` (one instance per vessel),
or a section of :func:`plan_vessels` like collision avoidance's (instances
that vary from vessel to vessel).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from musv.compiled import kernel
from musv.engine.addresses import view1, view2, view3, view4
from musv.engine.neighbours import BUILT, NX, NY, X0, Y0, bucket, build_grid, obstacle_candidates
from musv.geometry import atan2
from musv.nsb.fusion import WEIGHTED, project_step
from musv.nsb.speed_bound import bound_factor
from musv.obstacles import CIRCLE, circle_boundary, polygon_boundary_point
from musv.tasks.avoidance import CODE as AVOIDANCE
from musv.tasks.avoidance import avoids, closing_speed, vessel_distance
from musv.tasks.base import task_velocity
from musv.tasks.formation import CODE as FORMATION
from musv.tasks.formation import formation_error
from musv.tasks.gains import CONSTANT, gain_value
from musv.tasks.target import CODE as TARGET
from musv.tasks.target import target_distance

# Positions of the integer options in ``options``.
RULE, COMPENSATE, PROJECTION, BOUNDED, MAX_NEIGHBOURS, MAX_OBSTACLES = 0, 1, 2, 3, 4, 5
N_OPTIONS = 6

#: Vessels planned together: each pass over a block is one loop over its
#: vessels, which the compiler turns into SIMD code.
BLOCK = 64
# A block's float state is one flat array, row after row of BLOCK values, so
# that the compiler sees that rows never overlap; each name below is the
# offset of its row (vessel k of row R is ``state[R + k]``). The rows: the
# vessel's position and limit; P, the projector below the levels so far; U,
# the plain (unbounded) sum of their contributions; S, the bounded sum;
# whether the bound is still open (no level cut yet) and whether U has stayed
# within v_max (the bound's exact fast path, musv.nsb.speed_bound); the last
# level's velocity V (eq. 8), what it added, C = P V, and its factor;
(PX, PY, VM, P00, P01, P10, P11, UX, UY, SX, SY, OPEN, WHOLE, VX, VY, CX, CY,
 SCALE) = (r * BLOCK for r in range(18))
# and the inputs of the behaviour in hand, gathered from the batch's arrays:
# its gain law and parameter and up to two reference points.
LAW, PARAMETER, AX, AY, BX, BY = (r * BLOCK for r in range(18, 24))
N_STATE = 24
# Once the stack is done, the last level's rows hold the plan: its velocity,
# speed and heading (so that step 4 too is a loop over rows, atan2 included).
PLAN_X, PLAN_Y, PLAN_SPEED, PLAN_HEADING = VX, VY, SCALE, CX
# The block's integer state, likewise: the vessel's fleet, its number in the
# fleet, how many levels act on it and how many avoidance instances it left out.
FLEET, VESSEL, LEVELS, LEFT_OUT = (r * BLOCK for r in range(4))
N_INDEX = 4


@kernel(inline="always")
def stack_level(p00, p01, p10, p11, ux, uy, sx, sy, open_, whole, v_max, j00, j01, j10, j11, vx, vy,
                projection):
    """One acting level ``(J, v)`` added to a vessel's stack: eq. 4, then the speed bound.

    The level adds ``c = P v`` (eq. 4, :mod:`musv.nsb.fusion`) to the plain
    sum ``u``, and ``s c`` to the bounded sum ``s``, with ``s`` from
    :func:`musv.nsb.speed_bound.bound_factor` while the bound is ``open_``
    (0 once a level above was cut); ``whole`` stays 1 while ``u`` is within
    ``v_max`` (then the bounded plan is ``u`` itself, the bound's exact fast
    path); ``P`` moves below the level. Flags are 1.0 or 0.0. Scalars in and
    out, so that a loop over vessels calling it vectorises.

    Returns:
        ``(P, u, s_sum, open_, whole, cx, cy, s)`` after the level.
    """
    cx = p00 * vx + p01 * vy
    cy = p10 * vx + p11 * vy
    ux, uy = ux + cx, uy + cy
    whole = 1.0 if (whole != 0.0 and ux * ux + uy * uy <= v_max * v_max) else 0.0
    s = bound_factor(sx, sy, cx, cy, v_max) if open_ != 0.0 else 0.0
    sx, sy = sx + s * cx, sy + s * cy
    open_ = 1.0 if s >= 1.0 else 0.0
    if projection != WEIGHTED:
        p00, p01, p10, p11 = project_step(p00, p01, p10, p11, j00, j01, j10, j11, projection)
    return p00, p01, p10, p11, ux, uy, sx, sy, open_, whole, cx, cy, s


@kernel(inline="always")
def stack_one(state, k, j00, j01, j10, j11, vx, vy, projection):
    """:func:`stack_level` for vessel ``k`` of a block's ``state``; returns ``(cx, cy, s)``."""
    (state[P00 + k], state[P01 + k], state[P10 + k], state[P11 + k], state[UX + k], state[UY + k],
     state[SX + k], state[SY + k], state[OPEN + k], state[WHOLE + k], cx, cy, s) = stack_level(
        state[P00 + k], state[P01 + k], state[P10 + k], state[P11 + k], state[UX + k], state[UY + k],
        state[SX + k], state[SY + k], state[OPEN + k], state[WHOLE + k], state[VM + k], j00, j01, j10,
        j11, vx, vy, projection)
    return cx, cy, s


@kernel(inline="always")
def record_level(k, index, rec_col, rec_vel, rec_contrib, rec_scale, col, vx, vy, cx, cy, s):
    """Keep what a level did to vessel ``k`` for the dense diagnostics."""
    q = index[LEVELS + k]
    rec_col[k, q] = col
    rec_vel[k, q, 0], rec_vel[k, q, 1] = vx, vy
    rec_contrib[k, q, 0], rec_contrib[k, q, 1] = cx, cy
    rec_scale[k, q] = s
    index[LEVELS + k] = q + 1


@kernel(inline="always")
def single_level(w, code, t, state, index, gains, goals, offsets, centre, projection):
    """Behaviour ``t`` of the stack, one instance per vessel (target reaching or formation),
    for the first ``w`` vessels of a block: eq. 8, then :func:`stack_level`.

    Its inputs are first gathered into the block's rows, so that the loop
    that does the maths reads and writes the block's own rows only, and
    compiles to SIMD code (``code`` is a constant at each call: one loop per
    behaviour, its Jacobian's zeros folded in).
    """
    for k in range(w):
        fb, i = index[FLEET + k], index[VESSEL + k]
        state[LAW + k], state[PARAMETER + k] = gains[fb, t, 0], gains[fb, t, 1]
        if code == TARGET:
            state[AX + k], state[AY + k] = goals[fb, i, 0], goals[fb, i, 1]
        else:
            state[AX + k], state[AY + k] = centre[fb, 0], centre[fb, 1]
            state[BX + k], state[BY + k] = offsets[fb, i, 0], offsets[fb, i, 1]
    for k in range(min(w, BLOCK)):
        vm, law, parameter = state[VM + k], int(state[LAW + k]), state[PARAMETER + k]
        px, py = state[PX + k], state[PY + k]
        if code == TARGET:
            # eqs. 9-11: sigma = D_c, sigma_d = 0, J = the unit row away from the goal
            d, j00, j01 = target_distance(px, py, state[AX + k], state[AY + k])
            j10, j11 = 0.0, 0.0
            lam = gain_value(law, parameter, d, math.nan, vm)
            vx, vy = task_velocity(j00, j01, 0.0, 0.0, -d, 0.0, lam, 0.0, law != CONSTANT, vm)
        else:
            # eqs. 15-17: sigma = p_i - c, sigma_d = delta_f,d, J = I
            ex, ey = formation_error(px, py, state[AX + k], state[AY + k], state[BX + k], state[BY + k])
            j00, j01, j10, j11 = 1.0, 0.0, 0.0, 1.0
            e = math.sqrt(ex * ex + ey * ey)
            lam = gain_value(law, parameter, e, math.nan, vm)
            vx, vy = task_velocity(1.0, 0.0, 0.0, 1.0, ex, ey, lam, 0.0, law != CONSTANT, vm)
        # stack_level on the rows, not stack_one: an array handed to a helper
        # inside this loop stops the vectoriser (checked in the assembly).
        p00, p01, p10, p11, ux, uy, sx, sy, open_, whole, cx, cy, s = stack_level(
            state[P00 + k], state[P01 + k], state[P10 + k], state[P11 + k], state[UX + k], state[UY + k],
            state[SX + k], state[SY + k], state[OPEN + k], state[WHOLE + k], vm, j00, j01, j10, j11, vx,
            vy, projection)
        state[P00 + k], state[P01 + k], state[P10 + k], state[P11 + k] = p00, p01, p10, p11
        state[UX + k], state[UY + k], state[SX + k], state[SY + k] = ux, uy, sx, sy
        state[OPEN + k], state[WHOLE + k] = open_, whole
        state[VX + k], state[VY + k], state[CX + k], state[CY + k], state[SCALE + k] = vx, vy, cx, cy, s


@kernel
def neighbours_block(w, state, index, near, near_d, near_u, near_n, pos, vessel_safe, rule, start, order,
                     frame):
    """The other vessels within the safe distance of each of the first ``w`` vessels of a
    block (eq. 14), by ascending number, at most K of them (the lowest numbers).

    A dense loop for a small fleet, the grid for a large one. Writes
    ``near`` (BLOCK, K) their numbers, ``near_d`` their distances, ``near_u``
    (BLOCK, K, 2) the Jacobian rows, ``near_n`` (BLOCK,) how many, and adds
    those left out to the block's LEFT_OUT row. Its own pass, ahead of the
    stack: it depends only on the positions.
    """
    n = pos.shape[1]
    cap_near = near.shape[1]
    mask = start.shape[1] - 2
    for k in range(w):
        fb, i = index[FLEET + k], index[VESSEL + k]
        px, py = state[PX + k], state[PY + k]
        grid = frame[fb, BUILT] != 0.0
        safe = vessel_safe[fb]
        n_near, left_out = 0, 0
        if safe > 0.0:
            # Cells of side 2d: the disc of radius d around the vessel overlaps
            # at most 2 x 2 of them, from (gx0, gy0).
            per_side = 0.5 / safe
            ox, oy = frame[fb, X0], frame[fb, Y0]
            gx0 = int(math.floor((px - safe - ox) * per_side)) if grid else 0
            gy0 = int(math.floor((py - safe - oy) * per_side)) if grid else 0
            fx, fy = int(frame[fb, NX]), int(frame[fb, NY])
            for q in range(4 if grid else 1):
                if not grid:
                    slot0, slot1 = 0, n
                elif fx > 0:
                    # A compact frame: row by row, the two cells of a row are
                    # consecutive buckets, so one run of slots.
                    if q >= 2:
                        break
                    gy, xa, xb = gy0 + q, max(gx0, 0), min(gx0 + 1, fx - 1)
                    if gy < 0 or gy >= fy or xa > xb:
                        continue
                    slot0, slot1 = start[fb, gy * fx + xa], start[fb, gy * fx + xb + 1]
                else:
                    # Hashed: cell by cell, each bucket once.
                    gx1 = int(math.floor((px + safe - ox) * per_side))
                    gy1 = int(math.floor((py + safe - oy) * per_side))
                    gx, gy = gx0 + q // 2, gy0 + q % 2
                    if gx > gx1 or gy > gy1:
                        continue
                    h = bucket(gx, gy, fx, fy, mask)
                    repeat = False
                    for r in range(q):  # two cells may share a bucket
                        rx, ry = gx0 + r // 2, gy0 + r % 2
                        repeat = repeat or (rx <= gx1 and ry <= gy1
                                            and bucket(rx, ry, fx, fy, mask) == h)
                    if repeat:
                        continue
                    slot0, slot1 = start[fb, h], start[fb, h + 1]
                for slot in range(slot0, slot1):
                    j = order[fb, slot] if grid else slot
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
                        if j > near[k, cap_near - 1]:
                            continue
                        n_near -= 1
                    r = n_near
                    while r > 0 and near[k, r - 1] > j:
                        near[k, r], near_d[k, r] = near[k, r - 1], near_d[k, r - 1]
                        near_u[k, r, 0], near_u[k, r, 1] = near_u[k, r - 1, 0], near_u[k, r - 1, 1]
                        r -= 1
                    near[k, r], near_d[k, r], near_u[k, r, 0], near_u[k, r, 1] = j, dist, ux, uy
                    n_near += 1
        near_n[k] = n_near
        index[LEFT_OUT + k] += left_out


@kernel(inline="always")
def dense_record(k, state, index, rec_col, rec_vel, rec_contrib, rec_scale, bounded, projection, d_task,
                 d_contrib, d_active, d_scale):
    """Vessel ``k``'s dense record, one column per possible level, for logs and plots.

    A level that is not acting is scaled as the bound treats a zero
    contribution: whole while nothing above it was cut, else dropped.
    """
    b, i, count = index[FLEET + k], index[VESSEL + k], index[LEVELS + k]
    weighted = bounded and projection == WEIGHTED
    f = 1.0
    if weighted:
        ux, uy = state[UX + k], state[UY + k]
        f = min(1.0, state[VM + k] / max(math.sqrt(ux * ux + uy * uy), 1e-300))
    whole = not bounded or state[WHOLE + k] != 0.0
    cut = False
    q = 0
    for col in range(d_task.shape[2]):
        if q < count and rec_col[k, q] == col:
            s = f if weighted else (1.0 if whole else rec_scale[k, q])
            d_task[b, i, col, 0], d_task[b, i, col, 1] = rec_vel[k, q, 0], rec_vel[k, q, 1]
            d_contrib[b, i, col, 0] = rec_contrib[k, q, 0] * s
            d_contrib[b, i, col, 1] = rec_contrib[k, q, 1] * s
            d_active[b, i, col] = True
            d_scale[b, i, col] = s
            cut = cut or s < 1.0
            q += 1
        else:
            d_task[b, i, col, 0], d_task[b, i, col, 1] = 0.0, 0.0
            d_contrib[b, i, col, 0], d_contrib[b, i, col, 1] = 0.0, 0.0
            d_active[b, i, col] = False
            if weighted:
                d_scale[b, i, col] = f if count > 0 else 1.0
            else:
                d_scale[b, i, col] = 0.0 if (bounded and cut) else 1.0


@kernel
def plan_vessels(lo, hi, pos, head, spd, v_max, goals, offsets, centre, shapes, circles, obs_vel, poly,
                 poly_index, stack, gains, vessel_safe, options, hold_speed, prev_heading, nb_id_in,
                 nb_onset_in, nb_count_in, nb_id_out, nb_onset_out, nb_count_out, start, order, frame, cand,
                 n_cand, out_vel, out_heading, out_speed, out_unbounded, out_left_out, d_task, d_contrib,
                 d_active, d_scale, work):
    """Plan vessels ``lo .. hi - 1`` of the batch, numbered fleet by fleet (``b N + i``).

    Inputs (B fleets, N vessels, M obstacles, T behaviours, K neighbour slots):
    ``pos`` (B, N, 2), ``head``, ``spd``, ``v_max`` (B, N); ``goals``,
    ``offsets`` (B, N, 2); ``centre`` (B, 2) from :func:`prepare_fleet`;
    the obstacles as :func:`musv.obstacles.pack_obstacles` gives them, per
    fleet; ``stack`` (T,) behaviour codes and ``gains`` (B, T, 2) their gain
    laws; ``vessel_safe`` (B,); ``options`` (see the ``RULE``... constants);
    the memory in (``prev_heading``; ``nb_id_in``, ``nb_onset_in`` (B, N, K):
    the avoidance instances acting, obstacle ``k`` as ``k`` and vessel ``j``
    as ``M + j``, and their onset errors; ``nb_count_in`` (B, N) how many of
    the K slots are in use) and out; the grid ``start``, ``order``, ``frame``
    and each vessel's candidate obstacles ``cand`` (B, N, C),
    ``n_cand`` (B, N) (-1: every obstacle) from :func:`prepare_fleet`.
    Outputs ``out_*`` and, when ``d_task`` has levels, the dense record.
    ``work`` is one thread's scratch (:func:`scratch`).

    The vessels go in blocks of :data:`BLOCK`; each behaviour of the stack is
    one pass over the block, so that a behaviour with one instance per vessel
    (target reaching, formation) is a plain loop over vessels.
    """
    state, index, rec_col, rec_vel, rec_contrib, rec_scale, near, near_d, near_u, near_n = work
    n = pos.shape[1]
    projection, bounded = options[PROJECTION], options[BOUNDED] != 0
    record = d_task.shape[2] > 0
    m = shapes.shape[0]
    rule, compensate = options[RULE], options[COMPENSATE] != 0
    cap_obstacles = options[MAX_OBSTACLES]
    b, place = lo // n, lo % n - 1
    for first in range(lo, hi, BLOCK):
        w = min(BLOCK, hi - first)
        # The block's vessels, fleet by fleet; on a grid, place by place
        # (bucket order): the cells and vessels each one reads are those its
        # predecessor read.
        for k in range(w):
            place += 1  # no division per vessel
            if place == n:
                b, place = b + 1, 0
            i = order[b, place] if frame[b, BUILT] != 0.0 else place
            index[FLEET + k], index[VESSEL + k] = b, i
            index[LEVELS + k], index[LEFT_OUT + k] = 0, 0
        for k in range(w):
            fb, i = index[FLEET + k], index[VESSEL + k]
            state[PX + k], state[PY + k], state[VM + k] = pos[fb, i, 0], pos[fb, i, 1], v_max[fb, i]
            state[P00 + k], state[P01 + k], state[P10 + k], state[P11 + k] = 1.0, 0.0, 0.0, 1.0
            state[UX + k], state[UY + k], state[SX + k], state[SY + k] = 0.0, 0.0, 0.0, 0.0
            state[OPEN + k], state[WHOLE + k] = 1.0, 1.0
        # 1-3. The stack, highest priority first: each acting instance's eq. 8,
        #      fused (eq. 4) and bounded as it comes (stack_level): one pass
        #      over the block per behaviour with one instance per vessel,
        #      vessel by vessel for collision avoidance.
        dense = 0  # first dense column of the behaviour in hand
        for t in range(stack.shape[0]):
            code = stack[t]
            if code == AVOIDANCE:
                # eqs. 12-14 (sigma = D_a, sigma_d = d), vessel by vessel: the
                # obstacles in scenario order first, then the other vessels
                # within the safe distance by ascending number (a dense loop
                # for a small fleet, the grid for a large one), each keeping
                # its onset error in the memory's slots. The two kinds of
                # instance are written out, not one inlined helper: with the
                # helper the N = 10 000 step measured about 50 % slower.
                neighbours_block(w, state, index, near, near_d, near_u, near_n, pos, vessel_safe, rule,
                                 start, order, frame)
                for k in range(w):
                    fb, i = index[FLEET + k], index[VESSEL + k]
                    px, py, vm = state[PX + k], state[PY + k], state[VM + k]
                    law, parameter = int(gains[fb, t, 0]), gains[fb, t, 1]
                    cap = law != CONSTANT  # an adaptive law promises |rate| <= v_max
                    n_slots, left_out = 0, 0
                    n_check = n_cand[fb, i] if n_cand[fb, i] >= 0 else m
                    for c in range(n_check):
                        q = cand[fb, i, c] if n_cand[fb, i] >= 0 else c
                        cx, cy = circles[fb, q, 0], circles[fb, q, 1]
                        radius, safe = circles[fb, q, 2], circles[fb, q, 3]
                        if shapes[q] == CIRCLE:
                            rx, ry = px - cx, py - cy
                            if rx * rx + ry * ry >= safe * safe:
                                continue  # outside the safe distance: inactive (cheap test first)
                            db, ux, uy = circle_boundary(px, py, cx, cy, radius)
                        else:
                            db, ux, uy = polygon_boundary_point(px, py, poly[fb], poly_index[q],
                                                                poly_index[q + 1])
                        dist = db + radius
                        if not dist < safe:
                            continue
                        if n_slots == cap_obstacles:
                            left_out += 1
                            continue
                        e = safe - dist
                        e0 = math.nan
                        for r in range(nb_count_in[fb, i]):  # the onset follows the obstacle
                            if nb_id_in[fb, i, r] == q:
                                e0 = nb_onset_in[fb, i, r]
                                break
                        e0 = e if math.isnan(e0) else e0  # taken when it becomes active
                        nb_id_out[fb, i, n_slots] = q
                        nb_onset_out[fb, i, n_slots] = e0
                        n_slots += 1
                        lam = gain_value(law, parameter, e, e0, vm)
                        ff = 0.0
                        if compensate:
                            ff = closing_speed(ux, uy, obs_vel[fb, q, 0], obs_vel[fb, q, 1])
                        vx, vy = task_velocity(ux, uy, 0.0, 0.0, e, 0.0, lam, ff, cap, vm)
                        gx, gy, s = stack_one(state, k, ux, uy, 0.0, 0.0, vx, vy, projection)
                        if record:
                            record_level(k, index, rec_col, rec_vel, rec_contrib, rec_scale, dense + q, vx,
                                         vy, gx, gy, s)
                    safe = vessel_safe[fb]
                    n_near = near_n[k]
                    for q in range(n_near):
                        j = near[k, q]
                        dist, ux, uy = near_d[k, q], near_u[k, q, 0], near_u[k, q, 1]
                        e = safe - dist
                        e0 = math.nan
                        for r in range(nb_count_in[fb, i]):  # the onset follows the vessel, not the slot
                            if nb_id_in[fb, i, r] == m + j:
                                e0 = nb_onset_in[fb, i, r]
                                break
                        e0 = e if math.isnan(e0) else e0
                        nb_id_out[fb, i, n_slots] = m + j
                        nb_onset_out[fb, i, n_slots] = e0
                        n_slots += 1
                        lam = gain_value(law, parameter, e, e0, vm)
                        ff = 0.0
                        if compensate:
                            sj = spd[fb, j]
                            ff = closing_speed(ux, uy, sj * math.cos(head[fb, j]), sj * math.sin(head[fb, j]))
                        vx, vy = task_velocity(ux, uy, 0.0, 0.0, e, 0.0, lam, ff, cap, vm)
                        gx, gy, s = stack_one(state, k, ux, uy, 0.0, 0.0, vx, vy, projection)
                        if record:
                            record_level(k, index, rec_col, rec_vel, rec_contrib, rec_scale, dense + m + j,
                                         vx, vy, gx, gy, s)
                    nb_count_out[fb, i] = n_slots  # the slots beyond are left as they were
                    index[LEFT_OUT + k] += left_out
                dense += m + n
                continue
            # One call per behaviour, its code a constant: each compiles to its own loop.
            if code == TARGET:
                single_level(w, TARGET, t, state, index, gains, goals, offsets, centre, projection)
            elif code == FORMATION:
                single_level(w, FORMATION, t, state, index, gains, goals, offsets, centre, projection)
            else:
                continue
            if record:
                for k in range(w):
                    record_level(k, index, rec_col, rec_vel, rec_contrib, rec_scale, dense, state[VX + k],
                                 state[VY + k], state[CX + k], state[CY + k], state[SCALE + k])
            dense += 1
        # 4. The plan: bounded or not, then eq. 7, holding the last heading
        #    where the plan is too slow to define one.
        for k in range(min(w, BLOCK)):
            vm, ux, uy = state[VM + k], state[UX + k], state[UY + k]
            if bounded and projection == WEIGHTED:
                # A weight-based helm has no priorities to keep: scale the whole sum.
                f = min(1.0, vm / max(math.sqrt(ux * ux + uy * uy), 1e-300))
                vx, vy = ux * f, uy * f
            elif bounded and state[WHOLE + k] == 0.0:
                vx, vy = state[SX + k], state[SY + k]
            else:
                vx, vy = ux, uy
            state[PLAN_X + k], state[PLAN_Y + k] = vx, vy
            state[PLAN_SPEED + k] = math.sqrt(vx * vx + vy * vy)
            state[PLAN_HEADING + k] = atan2(vy, vx)  # eq. 7
        for k in range(w):
            fb, i = index[FLEET + k], index[VESSEL + k]
            out_unbounded[fb, i, 0], out_unbounded[fb, i, 1] = state[UX + k], state[UY + k]
            out_vel[fb, i, 0], out_vel[fb, i, 1] = state[PLAN_X + k], state[PLAN_Y + k]
            speed = state[PLAN_SPEED + k]
            out_speed[fb, i] = speed
            out_heading[fb, i] = state[PLAN_HEADING + k] if speed >= hold_speed else prev_heading[fb, i]
            out_left_out[fb, i] = index[LEFT_OUT + k]
        if record:
            for k in range(w):
                dense_record(k, state, index, rec_col, rec_vel, rec_contrib, rec_scale, bounded,
                             projection, d_task, d_contrib, d_active, d_scale)


@kernel(inline="always")
def prepare_fleet(b: int, pos: np.ndarray, vessel_safe: np.ndarray, centre: np.ndarray, start: np.ndarray,
                  order: np.ndarray, frame: np.ndarray, shapes: np.ndarray, circles: np.ndarray, poly:
                  np.ndarray, poly_index: np.ndarray, cand: np.ndarray, n_cand: np.ndarray) -> None:
    """Per-fleet work before its vessels are planned: the formation centre, the grid and
    each vessel's candidate obstacles (every obstacle without a grid)."""
    n = pos.shape[1]
    sx, sy = 0.0, 0.0
    for i in range(n):
        sx += pos[b, i, 0]
        sy += pos[b, i, 1]
    # c, the mean of the positions (tasks/formation.py), read once for the step
    centre[b, 0], centre[b, 1] = sx / n, sy / n
    if start.shape[1] > 2 and vessel_safe[b] > 0.0:
        side = 2.0 * vessel_safe[b]  # see the neighbour search in plan_vessels
        build_grid(pos[b], side, start[b], order[b], frame[b])
        obstacle_candidates(pos[b], shapes, circles[b], poly[b], poly_index, side, start[b], order[b],
                            frame[b], cand[b], n_cand[b])
    else:
        frame[b, BUILT] = 0.0
        n_cand[b, :] = -1


@kernel(inline="always")
def scratch(n_levels: int, max_neighbours: int) -> tuple:
    """One thread's work for :func:`plan_vessels`: a block's state, levels and neighbour lists.

    Three allocations, none cleared (the planner writes every entry before it
    reads it): the floats and the integers as views of one array each, and
    the block's index rows, unsigned so that indexing with them skips
    Numba's negative-index wraparound. A small fleet's step allocates its
    scratch every call, where each allocation is a measurable part of the
    step.
    """
    lv, nb = BLOCK * n_levels, BLOCK * max_neighbours
    floats = np.empty(N_STATE * BLOCK + 5 * lv + 3 * nb)
    ints = np.empty(lv + nb + BLOCK, dtype=np.int64)
    f1, f2, f3 = N_STATE * BLOCK, N_STATE * BLOCK + 2 * lv, N_STATE * BLOCK + 4 * lv
    f4, f5 = f3 + lv, f3 + lv + nb
    i1, i2, i3 = 0, lv, lv + nb
    return (floats[:f1], np.empty(N_INDEX * BLOCK, dtype=np.uint32), ints[i1:i2].reshape((BLOCK, n_levels)),
            floats[f1:f2].reshape((BLOCK, n_levels, 2)), floats[f2:f3].reshape((BLOCK, n_levels, 2)),
            floats[f3:f4].reshape((BLOCK, n_levels)), ints[i2:i3].reshape((BLOCK, max_neighbours)),
            floats[f4:f5].reshape((BLOCK, max_neighbours)),
            floats[f5:f5 + 2 * nb].reshape((BLOCK, max_neighbours, 2)), ints[i3:i3 + BLOCK])


@kernel(parallel=True)
def plan_batch(pos, head, spd, shapes, circles, obs_vel, poly, poly_index, v_max, goals, offsets,
               stack, gains, vessel_safe, options, hold_speed, prev_heading, nb_id_in, nb_onset_in,
               nb_count_in, nb_id_out, nb_onset_out, nb_count_out, start, order, frame, cand, n_cand,
               centre, out_vel, out_heading, out_speed, out_unbounded, out_left_out, d_task, d_contrib,
               d_active, d_scale, max_levels, chunks):
    """Plan every vessel of every fleet (:func:`plan_vessels`), in parallel over ``chunks`` runs.

    The arguments that change from step to step (the fleets' state and the
    obstacles where they are now) come first, the batch's constants and the
    buffers after them (see :func:`musv.engine.batch.plan`).
    """
    n_batch, n = pos.shape[0], pos.shape[1]
    for b in prange(n_batch):
        prepare_fleet(b, pos, vessel_safe, centre, start, order, frame, shapes, circles, poly,
                      poly_index, cand, n_cand)
    total = n_batch * n
    chunks = max(1, min(total, chunks))
    for c in prange(chunks):
        work = scratch(max_levels, options[MAX_NEIGHBOURS])
        plan_vessels(c * total // chunks, (c + 1) * total // chunks, pos, head, spd, v_max, goals,
                     offsets, centre, shapes, circles, obs_vel, poly, poly_index, stack, gains,
                     vessel_safe, options, hold_speed, prev_heading, nb_id_in, nb_onset_in,
                     nb_count_in, nb_id_out, nb_onset_out, nb_count_out, start, order, frame, cand,
                     n_cand, out_vel, out_heading,
                     out_speed, out_unbounded, out_left_out, d_task, d_contrib, d_active, d_scale,
                     work)


@kernel
def plan_batch_serial(pos, head, spd, shapes, circles, obs_vel, poly, poly_index, v_max, goals, offsets,
                      stack, gains, vessel_safe, options, hold_speed, prev_heading, nb_id_in, nb_onset_in,
                      nb_count_in, nb_id_out, nb_onset_out, nb_count_out, start, order, frame, cand, n_cand,
                      centre, out_vel, out_heading, out_speed, out_unbounded, out_left_out, d_task, d_contrib,
                      d_active, d_scale, max_levels, chunks):
    """:func:`plan_batch` on one thread (small batches, and processes that fork)."""
    for b in range(pos.shape[0]):
        prepare_fleet(b, pos, vessel_safe, centre, start, order, frame, shapes, circles, poly,
                      poly_index, cand, n_cand)
    work = scratch(max_levels, options[MAX_NEIGHBOURS])
    # np.int64, not the literal 0: Numba would compile plan_vessels once more
    # for a literal first argument, apart from the other callers' int64.
    plan_vessels(np.int64(0), pos.shape[0] * pos.shape[1], pos, head, spd, v_max, goals, offsets, centre,
                 shapes, circles, obs_vel, poly, poly_index, stack, gains, vessel_safe, options, hold_speed,
                 prev_heading, nb_id_in, nb_onset_in, nb_count_in, nb_id_out, nb_onset_out, nb_count_out,
                 start, order, frame, cand, n_cand, out_vel, out_heading, out_speed, out_unbounded,
                 out_left_out, d_task, d_contrib, d_active, d_scale, work)


#: What :func:`plan_batch_by_address` reads from its table, in order: name,
#: dtype and dimensions of :func:`plan_batch_serial`'s arguments from ``v_max``
#: to ``d_scale``, less ``hold_speed`` (a number).
BY_ADDRESS = (
    ("v_max", np.float64, 2), ("goals", np.float64, 3), ("offsets", np.float64, 3), ("stack", np.int64, 1),
    ("gains", np.float64, 3), ("vessel_safe", np.float64, 1), ("options", np.int64, 1),
    ("prev_heading", np.float64, 2), ("nb_id_in", np.int64, 3), ("nb_onset_in", np.float64, 3),
    ("nb_count_in", np.int64, 2), ("nb_id_out", np.int64, 3), ("nb_onset_out", np.float64, 3),
    ("nb_count_out", np.int64, 2), ("start", np.uint32, 2), ("order", np.uint32, 2),
    ("frame", np.float64, 2), ("cand", np.int32, 3), ("n_cand", np.int32, 2), ("centre", np.float64, 2),
    ("out_vel", np.float64, 3), ("out_heading", np.float64, 2), ("out_speed", np.float64, 2),
    ("out_unbounded", np.float64, 3), ("out_left_out", np.int64, 2), ("d_task", np.float64, 4),
    ("d_contrib", np.float64, 4), ("d_active", np.bool_, 3), ("d_scale", np.float64, 3),
)


@kernel
def plan_batch_by_address(pos, head, spd, shapes, circles, obs_vel, poly, poly_index, hold_speed, max_levels,
                          table):
    """:func:`plan_batch_serial` with the arguments that stay put from call to call
    passed by address (:mod:`musv.engine.addresses`, layout :data:`BY_ADDRESS`:
    array k of the table is the k-th of them, in the order of the call below).
    """
    f8, i8, u4, i4, b1 = np.float64, np.int64, np.uint32, np.int32, np.bool_
    plan_batch_serial(
        pos, head, spd, shapes, circles, obs_vel, poly, poly_index,
        view2(table, 0, f8), view3(table, 1, f8), view3(table, 2, f8), view1(table, 3, i8),
        view3(table, 4, f8), view1(table, 5, f8), view1(table, 6, i8), hold_speed, view2(table, 7, f8),
        view3(table, 8, i8), view3(table, 9, f8), view2(table, 10, i8), view3(table, 11, i8),
        view3(table, 12, f8), view2(table, 13, i8), view2(table, 14, u4), view2(table, 15, u4),
        view2(table, 16, f8), view3(table, 17, i4), view2(table, 18, i4), view2(table, 19, f8),
        view3(table, 20, f8), view2(table, 21, f8), view2(table, 22, f8), view3(table, 23, f8),
        view2(table, 24, i8), view4(table, 25, f8), view4(table, 26, f8), view3(table, 27, b1),
        view3(table, 28, f8), max_levels, np.int64(1))
