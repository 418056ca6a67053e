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

Arrays are shaped (B fleets, N vessels, ...): a single fleet is a batch of
one (:class:`musv.guidance.Guidance`), a Monte-Carlo study is a batch of
thousands (:mod:`musv.engine.runs`). Every vessel of every fleet is planned
independently of the others' plans, so a fleet's result does not depend on
what else is in the batch, nor on the number of threads.

Small batches are planned on one thread (:func:`plan_batch_serial`), large
ones on every core (:func:`plan_batch`); the two differ only in the loop
over vessels. A process that plans only small batches never starts Numba's
thread pool, so it can fork worker processes safely.

Other vessels are found by a dense loop for small fleets and on a grid
(:mod:`musv.engine.neighbours`) for large ones; each vessel keeps at most
``max_neighbours`` vessel-avoidance instances at once, the lowest-numbered
(the logical rule's own ranking), and counts any it had to leave out.

Adding a behaviour: its module in :mod:`musv.tasks` (class, ``CODE``, compiled
geometry) and one branch in step 1 of :func:`plan_vessels`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from musv.engine.neighbours import BUILT, NX, NY, X0, Y0, bucket, build_grid, obstacle_candidates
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


@njit(cache=True)
def plan_vessels(lo, hi, pos, head, spd, v_max, goals, offsets, centre, shapes, circles, obs_vel, poly,
                 poly_index, stack, gains, vessel_safe, options, hold_speed, prev_heading, nb_id_in,
                 nb_onset_in, nb_count_in, nb_id_out, nb_onset_out, nb_count_out, start, order, frame, cand,
                 n_cand, out_vel, out_heading, out_speed, out_unbounded, out_left_out, d_task, d_contrib,
                 d_active, d_scale, jac, vel, contrib, scale, level, near, near_d, near_u):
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
    Outputs ``out_*`` and, when ``d_task`` has levels, the dense record. The
    rest is one thread's scratch (:func:`scratch`).

    One body on purpose: every array handed to a compiled call costs a
    reference-count round trip, so the per-vessel path calls only functions
    of scalars (the geometry, gains, eq. 8, the projector and bound steps).
    """
    n, m = pos.shape[1], shapes.shape[0]
    rule, compensate = options[RULE], options[COMPENSATE] != 0
    projection, bounded = options[PROJECTION], options[BOUNDED] != 0
    cap_near = near.shape[0]
    mask = start.shape[1] - 2
    b, place = lo // n, lo % n - 1
    for _ in range(lo, hi):
        place += 1  # the next vessel, fleet by fleet (no division per vessel)
        if place == n:
            b, place = b + 1, 0
        grid = frame[b, BUILT] != 0.0
        # On a grid, vessels are planned place by place (bucket order): the
        # cells and vessels each one reads are those its predecessor read.
        i = order[b, place] if grid else place
        px, py = pos[b, i, 0], pos[b, i, 1]
        vm = v_max[b, i]
        # 1. The vessel's own stack: every acting instance, highest priority
        #    first, as (J, v = eq. 8, dense column).
        count = 0
        dense = 0  # first dense column of the behaviour in hand
        left_out = 0
        for t in range(stack.shape[0]):
            code = stack[t]
            law, parameter = int(gains[b, t, 0]), gains[b, t, 1]
            cap = law != CONSTANT  # an adaptive law promises |rate| <= v_max
            if code == TARGET:
                # eqs. 9-11: sigma = D_c, sigma_d = 0
                d, jx, jy = target_distance(px, py, goals[b, i, 0], goals[b, i, 1])
                lam = gain_value(law, parameter, d, math.nan, vm)
                vx, vy = task_velocity(jx, jy, 0.0, 0.0, -d, 0.0, lam, 0.0, cap, vm)
                jac[count, 0, 0], jac[count, 0, 1], jac[count, 1, 0], jac[count, 1, 1] = jx, jy, 0.0, 0.0
                vel[count, 0], vel[count, 1], level[count] = vx, vy, dense
                count += 1
                dense += 1
            elif code == FORMATION:
                # eqs. 15-17: sigma = p_i - c, sigma_d = delta_f,d, J = I
                ex, ey = formation_error(px, py, centre[b, 0], centre[b, 1], offsets[b, i, 0],
                                         offsets[b, i, 1])
                e = math.sqrt(ex * ex + ey * ey)
                lam = gain_value(law, parameter, e, math.nan, vm)
                vx, vy = task_velocity(1.0, 0.0, 0.0, 1.0, ex, ey, lam, 0.0, cap, vm)
                jac[count, 0, 0], jac[count, 0, 1], jac[count, 1, 0], jac[count, 1, 1] = 1.0, 0.0, 0.0, 1.0
                vel[count, 0], vel[count, 1], level[count] = vx, vy, dense
                count += 1
                dense += 1
            elif code == AVOIDANCE:
                # eqs. 12-14 (sigma = D_a, sigma_d = d), obstacles in scenario order first
                n_slots = 0
                cap_obstacles = options[MAX_OBSTACLES]
                n_check = n_cand[b, i] if n_cand[b, i] >= 0 else m
                for c in range(n_check):
                    k = cand[b, i, c] if n_cand[b, i] >= 0 else c
                    cx, cy, radius, safe = circles[b, k, 0], circles[b, k, 1], circles[b, k, 2], \
                        circles[b, k, 3]
                    if shapes[k] == CIRCLE:
                        rx, ry = px - cx, py - cy
                        if rx * rx + ry * ry >= safe * safe:
                            continue  # outside the safe distance: inactive (cheap test first)
                        db, ux, uy = circle_boundary(px, py, cx, cy, radius)
                    else:
                        db, ux, uy = polygon_boundary_point(px, py, poly[b], poly_index[k],
                                                            poly_index[k + 1])
                    dist = db + radius
                    if not dist < safe:
                        continue
                    if n_slots == cap_obstacles:
                        left_out += 1
                        continue
                    e = safe - dist
                    e0 = math.nan
                    for r in range(nb_count_in[b, i]):  # the onset follows the obstacle
                        if nb_id_in[b, i, r] == k:
                            e0 = nb_onset_in[b, i, r]
                            break
                    e0 = e if math.isnan(e0) else e0  # taken when it becomes active
                    nb_id_out[b, i, n_slots] = k
                    nb_onset_out[b, i, n_slots] = e0
                    n_slots += 1
                    lam = gain_value(law, parameter, e, e0, vm)
                    ff = closing_speed(ux, uy, obs_vel[b, k, 0], obs_vel[b, k, 1]) if compensate else 0.0
                    vx, vy = task_velocity(ux, uy, 0.0, 0.0, e, 0.0, lam, ff, cap, vm)
                    jac[count, 0, 0], jac[count, 0, 1], jac[count, 1, 0], jac[count, 1, 1] = ux, uy, 0.0, 0.0
                    vel[count, 0], vel[count, 1], level[count] = vx, vy, dense + k
                    count += 1
                # then the other vessels within the safe distance, by ascending
                # number (dense loop for a small fleet, the grid for a large one)
                safe = vessel_safe[b]
                n_near = 0
                if safe > 0.0:
                    # Cells of side 2d: the disc of radius d around the vessel
                    # overlaps at most 2 x 2 of them.
                    per_side = 0.5 / safe
                    ox, oy = frame[b, X0], frame[b, Y0]
                    gx0 = int(math.floor((px - safe - ox) * per_side)) if grid else 0
                    gy0 = int(math.floor((py - safe - oy) * per_side)) if grid else 0
                    gx1 = int(math.floor((px + safe - ox) * per_side)) if grid else 0
                    gy1 = int(math.floor((py + safe - oy) * per_side)) if grid else 0
                    fx, fy = int(frame[b, NX]), int(frame[b, NY])
                    hashed = fx == 0
                    for q in range(4 if grid else 1):
                        if grid:
                            gx, gy = gx0 + q // 2, gy0 + q % 2
                            if gx > gx1 or gy > gy1:
                                continue
                            h = bucket(gx, gy, fx, fy, mask)
                            if h < 0:
                                continue
                            repeat = False
                            for r in range(q if hashed else 0):  # hashed cells may share a bucket
                                rx, ry = gx0 + r // 2, gy0 + r % 2
                                repeat = repeat or (rx <= gx1 and ry <= gy1
                                                    and bucket(rx, ry, fx, fy, mask) == h)
                            if repeat:
                                continue
                            first, last = start[b, h], start[b, h + 1]
                        else:
                            first, last = 0, n
                        for slot in range(first, last):
                            j = order[b, slot] if grid else slot
                            if not avoids(i, j, rule):
                                continue
                            qx, qy = px - pos[b, j, 0], py - pos[b, j, 1]
                            if qx * qx + qy * qy >= safe * safe:
                                continue  # outside the safe distance (the cheap test first)
                            dist, ux, uy = vessel_distance(px, py, pos[b, j, 0], pos[b, j, 1], i, j)
                            if not dist < safe:
                                continue
                            # sorted by number, at most K long (the lowest numbers)
                            if n_near == cap_near:
                                left_out += 1
                                if j > near[cap_near - 1]:
                                    continue
                                n_near -= 1
                            r = n_near
                            while r > 0 and near[r - 1] > j:
                                near[r], near_d[r] = near[r - 1], near_d[r - 1]
                                near_u[r, 0], near_u[r, 1] = near_u[r - 1, 0], near_u[r - 1, 1]
                                r -= 1
                            near[r], near_d[r], near_u[r, 0], near_u[r, 1] = j, dist, ux, uy
                            n_near += 1
                for q in range(n_near):
                    j = near[q]
                    dist, ux, uy = near_d[q], near_u[q, 0], near_u[q, 1]
                    e = safe - dist
                    e0 = math.nan
                    for r in range(nb_count_in[b, i]):  # the onset follows the vessel, not the slot
                        if nb_id_in[b, i, r] == m + j:
                            e0 = nb_onset_in[b, i, r]
                            break
                    e0 = e if math.isnan(e0) else e0
                    nb_id_out[b, i, n_slots] = m + j
                    nb_onset_out[b, i, n_slots] = e0
                    n_slots += 1
                    lam = gain_value(law, parameter, e, e0, vm)
                    ff = 0.0
                    if compensate:
                        sj = spd[b, j]
                        ff = closing_speed(ux, uy, sj * math.cos(head[b, j]), sj * math.sin(head[b, j]))
                    vx, vy = task_velocity(ux, uy, 0.0, 0.0, e, 0.0, lam, ff, cap, vm)
                    jac[count, 0, 0], jac[count, 0, 1], jac[count, 1, 0], jac[count, 1, 1] = ux, uy, 0.0, 0.0
                    vel[count, 0], vel[count, 1], level[count] = vx, vy, dense + m + j
                    count += 1
                nb_count_out[b, i] = n_slots  # the slots beyond are left as they were
                dense += m + n
        out_left_out[b, i] = left_out
        # 2. Fusion by null-space projection down the stack (eq. 4).
        p00, p01, p10, p11 = 1.0, 0.0, 0.0, 1.0
        ux, uy = 0.0, 0.0
        for k in range(count):
            cx = p00 * vel[k, 0] + p01 * vel[k, 1]
            cy = p10 * vel[k, 0] + p11 * vel[k, 1]
            contrib[k, 0], contrib[k, 1] = cx, cy
            ux += cx
            uy += cy
            if projection != WEIGHTED and k < count - 1:
                p00, p01, p10, p11 = project_step(p00, p01, p10, p11, jac[k, 0, 0], jac[k, 0, 1],
                                                  jac[k, 1, 0], jac[k, 1, 1], projection)
        out_unbounded[b, i, 0], out_unbounded[b, i, 1] = ux, uy
        # 3. The ANSB speed bound, top-down (musv.nsb.speed_bound).
        vx, vy = ux, uy
        for k in range(count):
            scale[k] = 1.0
        if bounded and projection == WEIGHTED:
            # A weight-based helm has no priorities to keep: scale the whole sum.
            f = min(1.0, vm / max(math.sqrt(ux * ux + uy * uy), 1e-300))
            vx, vy = ux * f, uy * f
            for k in range(count):
                scale[k] = f
        elif bounded:
            tx, ty, whole = 0.0, 0.0, True
            for k in range(count):  # exact fast path: no running sum exceeds v_max
                tx += contrib[k, 0]
                ty += contrib[k, 1]
                whole = whole and tx * tx + ty * ty <= vm * vm
            if whole:
                vx, vy = tx, ty
            else:
                vx, vy, open_ = 0.0, 0.0, True
                for k in range(count):
                    s = bound_factor(vx, vy, contrib[k, 0], contrib[k, 1], vm) if open_ else 0.0
                    scale[k] = s
                    vx += s * contrib[k, 0]
                    vy += s * contrib[k, 1]
                    open_ = open_ and s >= 1.0
        # 4. eq. 7, holding the last heading where the plan is too slow to define one.
        speed = math.sqrt(vx * vx + vy * vy)
        out_vel[b, i, 0], out_vel[b, i, 1] = vx, vy
        out_speed[b, i] = speed
        out_heading[b, i] = math.atan2(vy, vx) if speed >= hold_speed else prev_heading[b, i]
        if d_task.shape[2] == 0:
            continue
        # The dense record (one column per possible level) for logs and plots.
        # A level that is not acting is scaled as the bound treats a zero
        # contribution: whole while nothing above it was cut, else dropped.
        cut = False
        k = 0
        for col in range(d_task.shape[2]):
            if k < count and level[k] == col:
                s = scale[k]
                d_task[b, i, col, 0], d_task[b, i, col, 1] = vel[k, 0], vel[k, 1]
                d_contrib[b, i, col, 0] = contrib[k, 0] * s
                d_contrib[b, i, col, 1] = contrib[k, 1] * s
                d_active[b, i, col] = True
                d_scale[b, i, col] = s
                cut = cut or s < 1.0
                k += 1
            else:
                d_task[b, i, col, 0], d_task[b, i, col, 1] = 0.0, 0.0
                d_contrib[b, i, col, 0], d_contrib[b, i, col, 1] = 0.0, 0.0
                d_active[b, i, col] = False
                if bounded and projection == WEIGHTED:
                    d_scale[b, i, col] = scale[0] if count > 0 else 1.0
                else:
                    d_scale[b, i, col] = 0.0 if (bounded and cut) else 1.0


@njit(cache=True)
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


@njit(cache=True)
def scratch(n_levels: int, max_neighbours: int) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                          np.ndarray, np.ndarray, np.ndarray,
                                                          np.ndarray, np.ndarray]:
    """One thread's work arrays for stacks of up to ``n_levels`` levels."""
    return (np.empty((n_levels, 2, 2)), np.empty((n_levels, 2)), np.empty((n_levels, 2)),
            np.empty(n_levels), np.empty(n_levels, dtype=np.int64),
            np.empty(max_neighbours, dtype=np.int64), np.empty(max_neighbours),
            np.empty((max_neighbours, 2)))


@njit(cache=True, parallel=True)
def plan_batch(pos, head, spd, v_max, goals, offsets, shapes, circles, obs_vel, poly, poly_index,
               stack, gains, vessel_safe, options, hold_speed, prev_heading, nb_id_in, nb_onset_in,
               nb_count_in, nb_id_out, nb_onset_out, nb_count_out, start, order, frame, cand, n_cand,
               centre,
               out_vel,
               out_heading, out_speed, out_unbounded, out_left_out, d_task, d_contrib, d_active,
               d_scale, max_levels, chunks):
    """Plan every vessel of every fleet (:func:`plan_vessels`), in parallel over ``chunks`` runs."""
    n_batch, n = pos.shape[0], pos.shape[1]
    for b in prange(n_batch):
        prepare_fleet(b, pos, vessel_safe, centre, start, order, frame, shapes, circles, poly,
                      poly_index, cand, n_cand)
    total = n_batch * n
    chunks = max(1, min(total, chunks))
    for c in prange(chunks):
        jac, vel, contrib, scale, level, near, near_d, near_u = scratch(max_levels,
                                                                        options[MAX_NEIGHBOURS])
        plan_vessels(c * total // chunks, (c + 1) * total // chunks, pos, head, spd, v_max, goals,
                     offsets, centre, shapes, circles, obs_vel, poly, poly_index, stack, gains,
                     vessel_safe, options, hold_speed, prev_heading, nb_id_in, nb_onset_in,
                     nb_count_in, nb_id_out, nb_onset_out, nb_count_out, start, order, frame, cand,
                     n_cand, out_vel, out_heading,
                     out_speed, out_unbounded, out_left_out, d_task, d_contrib, d_active, d_scale,
                     jac, vel, contrib, scale, level, near, near_d, near_u)


@njit(cache=True)
def plan_batch_serial(pos, head, spd, v_max, goals, offsets, shapes, circles, obs_vel, poly, poly_index,
                      stack, gains, vessel_safe, options, hold_speed, prev_heading, nb_id_in, nb_onset_in,
                      nb_count_in, nb_id_out, nb_onset_out, nb_count_out, start, order, frame, cand, n_cand,
                      centre, out_vel, out_heading, out_speed, out_unbounded, out_left_out, d_task, d_contrib,
                      d_active, d_scale, max_levels, chunks):
    """:func:`plan_batch` on one thread (small batches, and processes that fork)."""
    for b in range(pos.shape[0]):
        prepare_fleet(b, pos, vessel_safe, centre, start, order, frame, shapes, circles, poly,
                      poly_index, cand, n_cand)
    jac, vel, contrib, scale, level, near, near_d, near_u = scratch(max_levels, options[MAX_NEIGHBOURS])
    plan_vessels(0, pos.shape[0] * pos.shape[1], pos, head, spd, v_max, goals, offsets, centre, shapes,
                 circles, obs_vel, poly, poly_index, stack, gains, vessel_safe, options, hold_speed,
                 prev_heading, nb_id_in, nb_onset_in, nb_count_in, nb_id_out, nb_onset_out, nb_count_out,
                 start, order, frame, cand, n_cand, out_vel, out_heading, out_speed, out_unbounded,
                 out_left_out, d_task, d_contrib, d_active, d_scale, jac, vel, contrib, scale, level, near,
                 near_d, near_u)
