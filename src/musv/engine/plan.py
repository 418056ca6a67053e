"""One guidance step for a batch of fleets, compiled, generic over the registered behaviours.

Everything the guidance computes for one vessel happens in
:func:`plan_range`, in the order of section III:

1. every behaviour of the priority stack is evaluated for the vessel (eq. 8,
   by the behaviour's own ``level``: :mod:`musv.tasks`); only the instances
   that act enter the vessel's own stack (an inactive level is exactly a
   no-op, :mod:`musv.nsb.fusion`);
2. they are fused by null-space projection (eq. 4) and
3. under ANSB bounded by ``v_max`` keeping priority, level by level as they
   come (:mod:`musv.nsb.stack`: the same arithmetic in the same order as
   running the fusion and then the bound, :mod:`musv.nsb.speed_bound`);
4. the plan (bounded or not); with the safety filter on
   (:class:`~musv.engine.groups.Safety`), replaced by the velocity nearest
   it that keeps the vessel clear of its neighbours, of the fixed circles and
   of the moving ones, the ships (:mod:`musv.safety`: ORCA's half-planes,
   solved exactly; COLREG conduct against ships); then the
   expected heading (eq. 7) and speed are derived.

Vessels go in blocks of :data:`~musv.nsb.stack.BLOCK`, their state in rows of
one flat array, so that a behaviour with one instance per vessel is one loop
over the block's vessels that the compiler turns into SIMD code.

The engine knows no behaviour by name: a batch's :class:`~musv.engine.groups.Stack`
holds each behaviour's ``Data`` in a tuple, and each level of the stack is
dispatched to its behaviour's compiled code by the type of that ``Data``
(:func:`musv.tasks.base.behaviour_level`). A stack's set of behaviours is
compiled once, whatever their order.

Arrays are shaped (B fleets, N vessels, ...): a single fleet is a batch of
one (:class:`musv.guidance.Guidance`), a Monte-Carlo study is a batch of
thousands. Every vessel of every fleet is planned independently of the
others' plans, so a fleet's result does not depend on what else is in the
batch, nor on the number of threads. Small batches are planned on one thread
(:func:`plan_batch_serial`), large ones by several threads, each its share
(:func:`plan_share`, without the GIL; Numba's own parallel loops cannot take
a stack's tuple of behaviours).

Other vessels are found by a dense loop for small fleets and on a grid
(:mod:`musv.neighbours`) for large ones, sized by the largest distance within
which a behaviour needs the others (its ``reach``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba.core.caching import NullCache
from numba.core.extending import overload

from musv.compiled import NO_RUNTIME, kernel
from musv.engine.groups import Block, Memory, Output
from musv.geometry import atan2
from musv.neighbours import BUILT, DONE, build_grid, near_cell_slots, obstacle_candidates
from musv.nsb.fusion import WEIGHTED
from musv.nsb.stack import (
    BLOCK,
    CX,
    CY,
    FLEET,
    FX,
    FY,
    LEFT_OUT,
    LEVELS,
    N_INDEX,
    N_STATE,
    OPEN,
    P00,
    P01,
    P10,
    P11,
    PLAN_HEADING,
    PLAN_SPEED,
    PLAN_X,
    PLAN_Y,
    PX,
    PY,
    Q00,
    Q01,
    Q10,
    Q11,
    SCALE,
    SX,
    SY,
    UX,
    UY,
    VESSEL,
    VM,
    VX,
    VY,
    WHOLE,
    record_level,
    stack_rows,
)
from musv.obstacles import CIRCLE
from musv.safety.orca import PASSED, filter_vessel
from musv.tasks.base import (
    ROWS,
    behaviour_level,
    behaviour_of,
    behaviour_prepare,
    behaviour_reach,
    no_prepare,
    no_reach,
)


@kernel(inline="always")
def dense_record(k, state, index, rec, stack, diag):
    """Vessel ``k``'s dense record, one column per possible level, for logs and plots.

    A level that is not acting is scaled as the bound treats a zero
    contribution: whole while nothing above it was cut, else dropped.
    """
    rec_col, rec_vel, rec_contrib, rec_scale = rec
    bounded, projection = stack.bounded, stack.projection
    b, i, count = index[FLEET + k], index[VESSEL + k], index[LEVELS + k]
    weighted = bounded and projection == WEIGHTED
    f = 1.0
    if weighted:
        ux, uy = state[UX + k], state[UY + k]
        f = min(1.0, state[VM + k] / max(math.sqrt(ux * ux + uy * uy), 1e-300))
    whole = not bounded or state[WHOLE + k] != 0.0
    cut = False
    q = 0
    for col in range(diag.task.shape[2]):
        if q < count and rec_col[k, q] == col:
            s = f if weighted else (1.0 if whole else rec_scale[k, q])
            diag.task[b, i, col, 0], diag.task[b, i, col, 1] = rec_vel[k, q, 0], rec_vel[k, q, 1]
            diag.contrib[b, i, col, 0] = rec_contrib[k, q, 0] * s
            diag.contrib[b, i, col, 1] = rec_contrib[k, q, 1] * s
            diag.active[b, i, col] = True
            diag.scale[b, i, col] = s
            cut = cut or s < 1.0
            q += 1
        else:
            diag.task[b, i, col, 0], diag.task[b, i, col, 1] = 0.0, 0.0
            diag.contrib[b, i, col, 0], diag.contrib[b, i, col, 1] = 0.0, 0.0
            diag.active[b, i, col] = False
            if weighted:
                diag.scale[b, i, col] = f if count > 0 else 1.0
            else:
                diag.scale[b, i, col] = 0.0 if (bounded and cut) else 1.0


# The dispatch to the behaviours. A stack's behaviours are a tuple of Data of
# different types, which compiled code can index by constants only: each call
# below is, once compiled, one branch per behaviour of the tuple
# (``if which == 0: level of behaviours[0] ...``), written out for the
# tuple's length when Numba first types it (_unrolled). Run as Python they
# index the tuple. Compiled as functions of their own, not inlined into the
# planner's body: inlined (Numba's inline="always", and likewise a
# literal_unroll loop), the planner's dense record was silently skipped.
def level(behaviours, which, dense, slot, block):
    """``level`` of behaviour number ``which`` of ``behaviours`` for ``block``; its return code."""
    return behaviour_level(behaviours[which], dense, slot, block)


def reach(behaviours, b):
    """The largest ``reach`` [m] of the behaviours for fleet ``b``."""
    return max(behaviour_reach(data, b) for data in behaviours)


def prepare(behaviours, b, world, memory_in, memory_out, out, first_slot):
    """Every behaviour's ``prepare`` for fleet ``b`` (``first_slot``: each one's first memory slot)."""
    for k, data in enumerate(behaviours):
        behaviour_prepare(data, b, world, memory_in, memory_out, out, first_slot[k])


def _unrolled(name: str, arguments: str, first: str, body: str, last: str, behaviours: Any) -> Any:
    """The function ``name(behaviours, <arguments>)``, unrolled over the behaviours.

    Its lines: ``first``, then ``body`` once for each of the behaviours
    (``{k}`` its number; ``f{k}`` its compiled ``name``, found by the type of
    its ``Data``), then ``last``.
    """
    lines = [f"def {name}(behaviours, {arguments}):", f"    {first}"]
    lines += [f"    {body.format(k=k)}" for k in range(len(behaviours))]
    lines.append(f"    {last}")
    namespace: dict[str, Any] = {f"f{k}": getattr(behaviour_of(data), name)
                                 for k, data in enumerate(behaviours)}
    exec("\n".join(lines), namespace)  # noqa: S102 - the source is the lines above
    return namespace[name]


@overload(level, jit_options=NO_RUNTIME)
def _level(behaviours, which, dense, slot, block):
    return _unrolled("level", "which, dense, slot, block", "code = -1",
                     "code = f{k}(behaviours[{k}], dense, slot, block) if which == {k} else code",
                     "return code", behaviours)


@overload(reach, jit_options=NO_RUNTIME)
def _reach(behaviours, b):
    return _unrolled("reach", "b", "r = 0.0", "r = max(r, f{k}(behaviours[{k}], b))", "return r", behaviours)


@overload(prepare, jit_options=NO_RUNTIME)
def _prepare(behaviours, b, world, memory_in, memory_out, out, first_slot):
    return _unrolled("prepare", "b, world, memory_in, memory_out, out, first_slot", "pass",
                     "f{k}(behaviours[{k}], b, world, memory_in, memory_out, out, first_slot[{k}])",
                     "return None", behaviours)


@kernel(_nrt=False)
def plan_range(lo, hi, world, stack, grid, memory_in, memory_out, out, diag, work):
    """Plan vessels ``lo .. hi - 1`` of the batch, numbered fleet by fleet (``b N + i``).

    ``world``, ``stack``, ``grid`` (from :func:`prepare_fleet`), the memories
    and the outputs are the groups of :mod:`musv.engine.groups`; ``diag`` has
    levels only when the dense record is asked for; ``work`` is one thread's
    scratch (:func:`scratch`).
    """
    state, index, rec, near, safe = work
    behaviours = stack.behaviours
    n = world.pos.shape[1]
    projection, bounded = stack.projection, stack.bounded
    record = diag.task.shape[2] > 0
    order, frame = grid.order, grid.frame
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
            state[PX + k], state[PY + k] = world.pos[fb, i, 0], world.pos[fb, i, 1]
            state[VM + k] = stack.v_max[fb, i]
            state[P00 + k], state[P01 + k], state[P10 + k], state[P11 + k] = 1.0, 0.0, 0.0, 1.0
            state[UX + k], state[UY + k], state[SX + k], state[SY + k] = 0.0, 0.0, 0.0, 0.0
            state[OPEN + k], state[WHOLE + k] = 1.0, 1.0
        if stack.free_plan:
            for k in range(w):
                state[Q00 + k], state[Q01 + k], state[Q10 + k], state[Q11 + k] = 1.0, 0.0, 0.0, 1.0
                state[FX + k], state[FY + k] = 0.0, 0.0
        block = Block(w, state, index, world, grid, memory_in, memory_out, projection, record, rec, near)
        # 1-3. The stack, highest priority first: each level's behaviour,
        #      found by its Data, adds its acting instances (eq. 8), fused
        #      (eq. 4) and bounded as they come.
        for t in range(stack.order.shape[0]):
            dense = stack.dense[t]
            if level(behaviours, stack.order[t], dense, stack.slot[t], block) == ROWS:
                stack_rows(w, state, projection, stack.free_plan)
                if record:
                    for k in range(w):
                        record_level(k, index, rec, dense, state[VX + k], state[VY + k], state[CX + k],
                                     state[CY + k], state[SCALE + k])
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
        if stack.safety.enabled:
            # The safety filter after the fusion and the bound, before eq. 7 is read.
            filter_block(w, state, index, world, stack, grid, out, safe)
        for k in range(w):
            fb, i = index[FLEET + k], index[VESSEL + k]
            out.unbounded[fb, i, 0], out.unbounded[fb, i, 1] = state[UX + k], state[UY + k]
            out.velocity[fb, i, 0], out.velocity[fb, i, 1] = state[PLAN_X + k], state[PLAN_Y + k]
            speed = state[PLAN_SPEED + k]
            out.speed[fb, i] = speed
            memory_out.heading[fb, i] = (state[PLAN_HEADING + k] if speed >= stack.hold_speed
                                         else memory_in.heading[fb, i])
            out.left_out[fb, i] = index[LEFT_OUT + k]
        if stack.free_plan:
            for k in range(w):
                fb, i = index[FLEET + k], index[VESSEL + k]
                memory_out.free[fb, i, 0], memory_out.free[fb, i, 1] = state[FX + k], state[FY + k]
        if record:
            for k in range(w):
                dense_record(k, state, index, rec, stack, diag)


@kernel(_nrt=False)
def filter_neighbours(fb, i, world, stack, grid, ids, dist):
    """Vessel ``i`` of fleet ``fb``'s neighbours for the safety filter, nearest first; how many.

    Every other vessel ``j`` nearer than ``separation + tau (v_max_i + v_max_j)``
    (a symmetric range, whatever the behaviours' rules), the nearest
    ``len(ids)`` of them (ties to the lower number), into ``ids`` and their
    squared distances into ``dist``. A dense loop for a small fleet, else the
    grid, whose cells are at least twice :attr:`~musv.engine.groups.Safety.reach`
    (:func:`prepare_fleet`): the disc of that radius overlaps at most 2 x 2 of
    them (:func:`musv.neighbours.near_cell_slots`).
    """
    safety = stack.safety
    pos, v_max = world.pos[fb], stack.v_max[fb]
    start, order, frame = grid.start, grid.order, grid.frame
    n, cap = pos.shape[0], ids.shape[0]
    px, py, vm = pos[i, 0], pos[i, 1], v_max[i]
    built = frame[fb, BUILT] != 0.0
    count = 0
    for q in range(4):
        slot0, slot1, go = near_cell_slots(q, fb, px, py, safety.reach, n, start, frame)
        if go == DONE:
            break
        for slot in range(slot0, slot1):
            j = np.int64(order[fb, slot]) if built else np.int64(slot)
            if j == i or cap == 0:
                continue
            rx, ry = pos[j, 0] - px, pos[j, 1] - py
            d = rx * rx + ry * ry
            limit = safety.separation + safety.tau * (vm + v_max[j])
            if not d < limit * limit:
                continue
            if count == cap:
                if not (d < dist[cap - 1] or (d == dist[cap - 1] and j < ids[cap - 1])):
                    continue
                count -= 1
            r = count
            while r > 0 and (d < dist[r - 1] or (d == dist[r - 1] and j < ids[r - 1])):
                ids[r], dist[r] = ids[r - 1], dist[r - 1]
                r -= 1
            ids[r], dist[r] = j, d
            count += 1
    return count


@kernel(_nrt=False)
def filter_block(w, state, index, world, stack, grid, out, safe):
    """The safety filter on the block's plans (:mod:`musv.safety`), in place of them.

    For each vessel: its neighbours (:func:`filter_neighbours`), every
    vessel's current velocity and the circles (:func:`prepare_safety`),
    the plan as the desired velocity; the velocity nearest it within ORCA's
    half-planes and ``|v| <= v_max`` (:func:`musv.safety.orca.filter_vessel`)
    becomes the plan, its speed and heading (eq. 7) taken from it, and its
    status goes to ``out.filter_status``. ``safe`` is the thread's
    ``(lines, bisectors, neighbour numbers, their squared distances)``.
    """
    safety = stack.safety
    lines, proj, ids, dist = safe
    for k in range(w):
        fb, i = index[FLEET + k], np.int64(index[VESSEL + k])
        # The plan as the desired velocity (row i is all the kernel reads of it).
        out.velocity[fb, i, 0], out.velocity[fb, i, 1] = state[PLAN_X + k], state[PLAN_Y + k]
        count = filter_neighbours(fb, i, world, stack, grid, ids, dist)
        circles = grid.circles[fb, :grid.n_circles[fb]]
        vx, vy, status = filter_vessel(i, world.pos[fb], grid.velocity[fb], out.velocity[fb], stack.v_max[fb],
                                       safety.reciprocal[fb], ids, 0, count, circles, safety.separation,
                                       safety.tau, safety.tau_obstacle, safety.tau_ship, safety.dt,
                                       safety.obstacle_margin, safety.colregs,
                                       lines, proj)
        state[PLAN_X + k], state[PLAN_Y + k] = vx, vy
        state[PLAN_SPEED + k] = math.sqrt(vx * vx + vy * vy)
        state[PLAN_HEADING + k] = atan2(vy, vx)  # eq. 7, of the filtered plan
        out.filter_status[fb, i] = status


@kernel(inline="always")
def prepare_safety(b, world, stack, grid):
    """What the safety filter reads of fleet ``b`` this step, once for all its vessels.

    Every vessel's current velocity ``spd (cos head, sin head)`` (the same
    for every vessel's program, so that the half-planes are reciprocal) and
    the circles, with their velocities now (polygons are left to the
    behaviours).
    """
    for i in range(world.pos.shape[1]):
        s, h = world.spd[b, i], world.head[b, i]
        grid.velocity[b, i, 0], grid.velocity[b, i, 1] = s * math.cos(h), s * math.sin(h)
    c = 0
    for q in range(world.shapes.shape[0]):
        if world.shapes[q] != CIRCLE:
            continue
        ovx, ovy = world.obs_vel[b, q, 0], world.obs_vel[b, q, 1]
        grid.circles[b, c, 0], grid.circles[b, c, 1] = world.circles[b, q, 0], world.circles[b, q, 1]
        # A fixed circle by its radius; a moving one, a ship that will not give way, by its
        # safe distance, as the fleet's vessels keep theirs from each other.
        fixed = ovx == 0.0 and ovy == 0.0
        grid.circles[b, c, 2] = world.circles[b, q, 2] if fixed else world.circles[b, q, 3]
        grid.circles[b, c, 3], grid.circles[b, c, 4] = ovx, ovy
        c += 1
    grid.n_circles[b] = c


@kernel(inline="always")
def prepare_small_fleet(b, world, stack, grid, memory_in, memory_out, out):
    """:func:`prepare_fleet` for a fleet too small for a grid, with nothing that allocates.

    Every obstacle is each vessel's candidate, then each behaviour's own
    ``prepare``. Without an allocation it can be compiled without Numba's
    runtime (:func:`prepare_small_share`).
    """
    grid.frame[b, BUILT] = 0.0
    for i in range(grid.n_cand.shape[1]):
        grid.n_cand[b, i] = -1
    if stack.safety.enabled:
        prepare_safety(b, world, stack, grid)
    prepare(stack.behaviours, b, world, memory_in, memory_out, out, stack.first_slot)


@kernel(inline="always")
def prepare_fleet(b, world, stack, grid, memory_in, memory_out, out):
    """Per-fleet work before fleet ``b``'s vessels are planned.

    The neighbour grid and each vessel's candidate obstacles (every obstacle
    without a grid), then each behaviour's own ``prepare`` (the formation
    centre, say), with the step's memories and outputs.
    """
    behaviours = stack.behaviours
    # A small fleet has no grid (a dense loop finds its neighbours): no reach to ask for.
    r = reach(behaviours, b) if grid.start.shape[1] > 2 else 0.0
    if stack.safety.enabled and grid.start.shape[1] > 2:
        r = max(r, stack.safety.reach)  # the grid finds the filter's neighbours too
    if r > 0.0:
        side = 2.0 * r  # see the neighbour search of musv.tasks.avoidance
        build_grid(world.pos[b], side, grid.start[b], grid.order[b], grid.frame[b])
        obstacle_candidates(world.pos[b], world.shapes, world.circles[b], world.poly[b], world.poly_index,
                            side, stack.obstacle_margin, grid.start[b], grid.order[b], grid.frame[b],
                            grid.cand[b], grid.n_cand[b])
        if stack.safety.enabled:
            prepare_safety(b, world, stack, grid)
        prepare(behaviours, b, world, memory_in, memory_out, out, stack.first_slot)
    else:
        prepare_small_fleet(b, world, stack, grid, memory_in, memory_out, out)


@kernel(inline="always")
def scratch(n_levels: int, max_neighbours: int, n_lines: int, n_near: int) -> tuple:
    """One thread's work for :func:`plan_range`: a block's rows, level records and neighbour lists.

    ``(state, index, (columns, velocities, contributions, factors), (numbers,
    distances, Jacobian rows, counts), (lines, bisectors, numbers, squared
    distances))``, the last one vessel's safety-filter program at a time
    (``n_lines`` lines, ``n_near`` neighbours:
    :class:`~musv.engine.groups.Safety`; none with the filter off). Three
    allocations, none cleared (the planner writes every entry before it reads
    it); the index rows unsigned, so that indexing with them skips Numba's
    negative-index wraparound.
    """
    lv, nb = BLOCK * n_levels, BLOCK * max_neighbours
    floats = np.empty(N_STATE * BLOCK + 5 * lv + 3 * nb + 8 * n_lines + n_near)
    ints = np.empty(lv + nb + BLOCK + n_near, dtype=np.int64)
    f1, f2, f3 = N_STATE * BLOCK, N_STATE * BLOCK + 2 * lv, N_STATE * BLOCK + 4 * lv
    f4, f5 = f3 + lv, f3 + lv + nb
    i1, i2, i3 = 0, lv, lv + nb
    rec = (ints[i1:i2].reshape((BLOCK, n_levels)), floats[f1:f2].reshape((BLOCK, n_levels, 2)),
           floats[f2:f3].reshape((BLOCK, n_levels, 2)), floats[f3:f4].reshape((BLOCK, n_levels)))
    near = (ints[i2:i3].reshape((BLOCK, max_neighbours)), floats[f4:f5].reshape((BLOCK, max_neighbours)),
            floats[f5:f5 + 2 * nb].reshape((BLOCK, max_neighbours, 2)), ints[i3:i3 + BLOCK])
    f6, f7, f8 = f5 + 2 * nb, f5 + 2 * nb + 4 * n_lines, f5 + 2 * nb + 8 * n_lines
    safe = (floats[f6:f7].reshape((n_lines, 4)), floats[f7:f8].reshape((n_lines, 4)),
            ints[i3 + BLOCK:i3 + BLOCK + n_near], floats[f8:f8 + n_near])
    return floats[:f1], np.empty(N_INDEX * BLOCK, dtype=np.uint32), rec, near, safe


@kernel(nogil=True)
def plan_share(first, stride, chunks, world, stack, grid, memory_in, memory_out, out, diag):
    """One thread's share of a batch: chunks ``first, first + stride, ...``.

    The batch's vessels are cut into ``chunks`` equal runs (:func:`plan_range`).
    Run by several threads at once (:func:`musv.engine.batch.plan`), each on its
    own share, without the GIL.
    """
    total = world.pos.shape[0] * world.pos.shape[1]
    work = scratch(stack.max_levels, stack.max_neighbours, stack.safety.n_lines, stack.safety.max_neighbours)
    for c in range(first, chunks, stride):
        plan_range(c * total // chunks, (c + 1) * total // chunks, world, stack, grid, memory_in, memory_out,
                   out, diag, work)


@kernel(nogil=True)
def prepare_share(first, stride, world, stack, grid, memory_in, memory_out, out):
    """One thread's share of :func:`prepare_fleet`: thread ``first`` of ``stride``, a run of fleets.

    A run, not every ``stride``-th fleet: neighbouring fleets' grids and
    behaviour data share cache lines, which two threads writing in turn
    would pass back and forth (1000 five-vessel fleets prepared in 193 µs on
    two threads that way, against 129 µs on one).
    """
    n_batch = world.pos.shape[0]
    for b in range(first * n_batch // stride, (first + 1) * n_batch // stride):
        prepare_fleet(b, world, stack, grid, memory_in, memory_out, out)


@kernel(nogil=True, _nrt=False)
def prepare_small_share(first, stride, world, stack, grid, memory_in, memory_out, out):
    """:func:`prepare_share` for fleets too small for a grid (a batch of small fleets).

    Without Numba's runtime: two threads counting references to the same
    arrays up and down, fleet after fleet, would contend for them (1000
    five-vessel fleets prepared in 130-150 µs on one thread with the
    counting, slower still on two; 20 µs on one without).
    """
    n_batch = world.pos.shape[0]
    for b in range(first * n_batch // stride, (first + 1) * n_batch // stride):
        prepare_small_fleet(b, world, stack, grid, memory_in, memory_out, out)


@kernel
def plan_batch_serial(world, stack, grid, memory_in, memory_out, out, diag):
    """Plan every vessel of every fleet on one thread (:func:`plan_range`)."""
    for b in range(world.pos.shape[0]):
        prepare_fleet(b, world, stack, grid, memory_in, memory_out, out)
    work = scratch(stack.max_levels, stack.max_neighbours, stack.safety.n_lines, stack.safety.max_neighbours)
    # np.int64, not the literal 0: Numba would compile plan_range once more
    # for a literal first argument, apart from the other callers' int64.
    plan_range(np.int64(0), world.pos.shape[0] * world.pos.shape[1], world, stack, grid, memory_in,
               memory_out, out, diag, work)


@kernel
def plan_fleet(world, stack, grid, memory_in, diag):
    """One fleet's step (a batch of one) into fresh arrays, as one flat tuple.

    The fields of the :class:`~musv.engine.groups.Output` but the formation
    and the filter's status, then those of the new
    :class:`~musv.engine.groups.Memory`, then the filter's status. The path
    of :class:`musv.guidance.Guidance`: what it returns is the caller's to
    keep. The new memory's slots that no instance uses read -1 (and NaN
    onsets). A flat tuple of arrays, not the named groups: Numba builds a
    named tuple for Python by unpickling its class at every call.
    """
    n, k = world.pos.shape[1], memory_in.instance.shape[2]
    out = Output(np.empty((1, n, 2)), np.empty((1, n)), np.empty((1, n)), np.empty((1, n, 2)),
                 np.empty((1, n), dtype=np.int64), np.empty((1, 0, 2)),
                 np.full((1, n), PASSED, dtype=np.int8))
    new = Memory(np.empty((1, n)), np.full((1, n, k), -1, dtype=np.int64), np.full((1, n, k), np.nan),
                 np.full((1, n, 2), np.nan))
    plan_batch_serial(world, stack, grid, memory_in, new, out, diag)
    return (out.velocity, out.heading, out.speed, out.unbounded, out.left_out, new.heading, new.instance,
            new.onset, new.free, out.filter_status)


#: The package's compiled functions whose argument types may hold a behaviour's Data
#: or a stack's tuple of them (the behaviours' default ``prepare`` and ``reach`` take
#: any Data); :mod:`musv.sim.loop` adds its own.
STACK_TYPED: list = [plan_range, plan_share, prepare_share, prepare_small_share, plan_batch_serial,
                     plan_fleet, no_prepare, no_reach, filter_neighbours, filter_block]


def keep_out_of_cache() -> None:
    """Save no more compiled engine code to Numba's disk cache in this process.

    For a batch that holds a behaviour from outside the package. Numba keeps
    every compiled signature of a function in one index on disk, and reading
    it back unpickles every type in it: a signature holding the ``Data`` of a
    behaviour defined in a user's script would make every later process that
    cannot import that script fail to load the engine at all. Code already
    compiled stays in use; what is compiled from now on is compiled afresh in
    each process.
    """
    for function in STACK_TYPED:
        function._cache = NullCache()
