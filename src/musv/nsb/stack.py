"""A block of vessels' priority stacks, compiled: eq. 4 and the speed bound, level by level.

The engine (:mod:`musv.engine.plan`) plans vessels in blocks of :data:`BLOCK`.
A block's float state is one flat array, row after row of :data:`BLOCK`
values, so that the compiler sees that rows never overlap and a loop over the
block's vessels that reads and writes only its rows turns into SIMD code. Each
name below is the offset of its row: vessel ``k`` of row ``R`` is
``state[R + k]``.

What a behaviour (:mod:`musv.tasks`) sees of a block:

* rows it reads: the vessel's position ``PX, PY`` and its limit ``VM``;
* rows it may use for its own inputs, gathered from its arrays before the
  loop that does the maths (``LAW, PARAMETER, AX, AY, BX, BY``);
* rows it writes when it has one instance per vessel: the instance's Jacobian
  ``J00, J01, J10, J11`` (row-major; a rank-1 task's second row is 0) and its
  velocity ``VX, VY`` (eq. 8). The engine then adds them to every vessel's
  stack (:func:`stack_rows`);
* a behaviour whose instances vary from vessel to vessel adds each acting
  instance itself with :func:`stack_one`, and keeps its record for the
  diagnostics with :func:`record_level`; a *constraint* (collision
  avoidance) adds its instances with :func:`stack_constraint` instead.

The stack rows: ``P``, the projector below the levels so far; ``U``, the plain
(unbounded) sum of their contributions; ``S``, the bounded sum; whether the
bound is still open (no level cut yet) and whether ``U`` has stayed within
``v_max`` (the bound's exact fast path, :mod:`musv.nsb.speed_bound`); the last
level's velocity ``V``, what it added ``C = P V`` and its bound factor.

Beside the stack, the *free plan*: ``F``, the plain sum of every level but the
constraints', each projected only into the null space of the levels above it
that are not constraints (``Q``, their projector). It is what the vessel would
be asked for with no avoidance acting, the velocity a set-based avoidance
(:mod:`musv.tasks.avoidance`) tests against before it lets go: the engine
keeps it in the memory for the next step (:class:`musv.engine.groups.Memory`),
for a stack with a behaviour that reads it (``Stack.free_plan``; in any other
stack these rows hold nothing of use and :func:`stack_rows` leaves them alone).

The integer rows (``index``): the vessel's fleet, its number in the fleet, how
many levels act on it and how many instances it had to leave out.
"""

from __future__ import annotations

from musv.compiled import kernel
from musv.nsb.fusion import WEIGHTED, project_step
from musv.nsb.speed_bound import at_bound, bound_factor

#: Vessels planned together (see the module docstring).
BLOCK = 256
(PX, PY, VM, P00, P01, P10, P11, UX, UY, SX, SY, OPEN, WHOLE, VX, VY, CX, CY,
 SCALE) = (r * BLOCK for r in range(18))
LAW, PARAMETER, AX, AY, BX, BY = (r * BLOCK for r in range(18, 24))
J00, J01, J10, J11 = (r * BLOCK for r in range(24, 28))
FX, FY, Q00, Q01, Q10, Q11 = (r * BLOCK for r in range(28, 34))
N_STATE = 34
# Once the stack is done, the last level's rows hold the plan: its velocity,
# speed and heading (so that the heading, eq. 7, is a loop over rows too).
PLAN_X, PLAN_Y, PLAN_SPEED, PLAN_HEADING = VX, VY, SCALE, CX
FLEET, VESSEL, LEVELS, LEFT_OUT = (r * BLOCK for r in range(4))
N_INDEX = 4


@kernel(inline="always")
def stack_level(p00, p01, p10, p11, ux, uy, sx, sy, open_, whole, v_max, j00, j01, j10, j11, vx, vy,
                projection):
    """One acting level ``(J, v)`` added to a vessel's stack: eq. 4, then the speed bound.

    The level adds ``c = P v`` (eq. 4, :mod:`musv.nsb.fusion`) to the plain
    sum ``u``, and ``s c`` to the bounded sum ``s``, with ``s`` from
    :func:`musv.nsb.speed_bound.bound_factor` while the bound is ``open_``
    (0 once a level above was cut, or the bounded sum reached ``v_max``:
    :func:`musv.nsb.speed_bound.at_bound`); ``whole`` stays 1 while ``u`` is within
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
    open_ = 1.0 if (s >= 1.0 and not at_bound(sx, sy, v_max)) else 0.0
    if projection != WEIGHTED:
        p00, p01, p10, p11 = project_step(p00, p01, p10, p11, j00, j01, j10, j11, projection)
    return p00, p01, p10, p11, ux, uy, sx, sy, open_, whole, cx, cy, s


@kernel(inline="always")
def free_level(q00, q01, q10, q11, fx, fy, j00, j01, j10, j11, vx, vy, projection):
    """One level added to the free plan: ``F += Q v``, then ``Q`` below the level.

    Returns:
        ``(Q, F)`` after the level.
    """
    fx += q00 * vx + q01 * vy
    fy += q10 * vx + q11 * vy
    if projection != WEIGHTED:
        q00, q01, q10, q11 = project_step(q00, q01, q10, q11, j00, j01, j10, j11, projection)
    return q00, q01, q10, q11, fx, fy


@kernel(inline="always")
def stack_one(state, k, j00, j01, j10, j11, vx, vy, projection):
    """:func:`stack_level` for vessel ``k`` of a block's ``state``; returns ``(cx, cy, s)``.

    The level counts in the free plan too.
    """
    q00, q01, q10, q11, fx, fy = free_level(
        state[Q00 + k], state[Q01 + k], state[Q10 + k], state[Q11 + k], state[FX + k], state[FY + k],
        j00, j01, j10, j11, vx, vy, projection)
    state[Q00 + k], state[Q01 + k], state[Q10 + k], state[Q11 + k] = q00, q01, q10, q11
    state[FX + k], state[FY + k] = fx, fy
    return stack_constraint(state, k, j00, j01, j10, j11, vx, vy, projection)


@kernel(inline="always")
def stack_constraint(state, k, j00, j01, j10, j11, vx, vy, projection):
    """:func:`stack_one` for a constraint (collision avoidance): left out of the free plan."""
    (state[P00 + k], state[P01 + k], state[P10 + k], state[P11 + k], state[UX + k], state[UY + k],
     state[SX + k], state[SY + k], state[OPEN + k], state[WHOLE + k], cx, cy, s) = stack_level(
        state[P00 + k], state[P01 + k], state[P10 + k], state[P11 + k], state[UX + k], state[UY + k],
        state[SX + k], state[SY + k], state[OPEN + k], state[WHOLE + k], state[VM + k], j00, j01, j10,
        j11, vx, vy, projection)
    return cx, cy, s


@kernel(inline="always")
def stack_rows(w, state, projection, free):
    """The instance in the ``J`` and ``V`` rows added to each of the first ``w`` vessels' stacks.

    One loop over rows, which the compiler turns into SIMD code: the helper
    takes scalars and the rows are written out here (an array handed to a
    helper inside the loop stops the vectoriser). With ``free`` (a stack
    whose set-based avoidance reads it), a second such loop adds the level
    to the free plan; without, the free plan's rows are not touched (about a
    fifth of a large fleet's step).
    """
    for k in range(min(w, BLOCK)):
        p00, p01, p10, p11, ux, uy, sx, sy, open_, whole, cx, cy, s = stack_level(
            state[P00 + k], state[P01 + k], state[P10 + k], state[P11 + k], state[UX + k], state[UY + k],
            state[SX + k], state[SY + k], state[OPEN + k], state[WHOLE + k], state[VM + k], state[J00 + k],
            state[J01 + k], state[J10 + k], state[J11 + k], state[VX + k], state[VY + k], projection)
        state[P00 + k], state[P01 + k], state[P10 + k], state[P11 + k] = p00, p01, p10, p11
        state[UX + k], state[UY + k], state[SX + k], state[SY + k] = ux, uy, sx, sy
        state[OPEN + k], state[WHOLE + k] = open_, whole
        state[CX + k], state[CY + k], state[SCALE + k] = cx, cy, s
    if not free:
        return
    for k in range(min(w, BLOCK)):
        q00, q01, q10, q11, fx, fy = free_level(
            state[Q00 + k], state[Q01 + k], state[Q10 + k], state[Q11 + k], state[FX + k], state[FY + k],
            state[J00 + k], state[J01 + k], state[J10 + k], state[J11 + k], state[VX + k], state[VY + k],
            projection)
        state[Q00 + k], state[Q01 + k], state[Q10 + k], state[Q11 + k] = q00, q01, q10, q11
        state[FX + k], state[FY + k] = fx, fy


@kernel(inline="always")
def record_level(k, index, rec, col, vx, vy, cx, cy, s):
    """Keep what a level did to vessel ``k`` (dense column ``col``) for the diagnostics.

    ``rec`` is the block's ``(columns, velocities, contributions, factors)``
    (:func:`musv.engine.plan.scratch`).
    """
    rec_col, rec_vel, rec_contrib, rec_scale = rec
    q = index[LEVELS + k]
    rec_col[k, q] = col
    rec_vel[k, q, 0], rec_vel[k, q, 1] = vx, vy
    rec_contrib[k, q, 0], rec_contrib[k, q, 1] = cx, cy
    rec_scale[k, q] = s
    index[LEVELS + k] = q + 1
