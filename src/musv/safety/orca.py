"""ORCA half-planes and the exact 2-D program that filters one vessel's velocity.

Reciprocal velocity obstacles after van den Berg, Guy, Lin and Manocha,
"Reciprocal n-body collision avoidance" (Robotics Research, STAR 70, 2011),
"ORCA" below, and its reference implementation RVO2 (repository
``snape/RVO2``, ``src/Agent.cpp``: ``Agent::computeNewVelocity`` for the
half-planes, ``linearProgram1``, ``linearProgram2`` and ``linearProgram3``
for the program), in float64 and compiled.

**Lines.** A constraint is a directed line, a row ``(px, py, dx, dy)`` of an
``(L, 4)`` array (:data:`PX`, :data:`PY`, :data:`DX`, :data:`DY`): a point
``p`` [m/s] and a unit direction ``d``; the allowed velocities are those on
its left, ``det(d, v - p) >= 0``, i.e. ``(v - p) . n >= 0`` with
``n = (-dy, dx)``, ``d`` turned by +90 degrees (to starboard of ``d`` in
musv's frame, x north, y east). This is RVO2's ``Line``.

**Vessel-vessel half-plane** (ORCA section 4, RVO2's agent loop):
:func:`orca_line`. With ``r = p_j - p_i`` and the relative velocity
``w = v_i - v_j`` of the two vessels' current ("optimal") velocities, the
velocity obstacle of ``j`` for horizon ``tau`` is
``VO = {w : |r - w t| < R for some t in [0, tau]}`` (``R`` the separation,
the sum of the two radii), a cone truncated by the disc ``D(r / tau, R / tau)``
(a convex set). ``u`` is the shortest vector from ``w`` to VO's boundary and
``n`` its outward normal there; vessel ``i`` keeps
``{v : (v - (v_i + s u)) . n >= 0}`` with its share ``s``: 1/2 against a
vessel that runs the filter too (ORCA eq. 6), 1 against one that does not (a
ship, a moving obstacle). If both vessels keep their half-plane, their new
relative velocity is outside VO: at constant velocities they stay at least
``R`` apart for ``tau``. Already closer than ``R`` (the collision case), RVO2's
cut-off disc of one step is used, ``D(r / dt, R / dt)``, so the pair is ``R``
apart again after one step. Two things differ from RVO2, both documented at
:func:`orca_line`: a pair within :data:`TOUCH` of ``R`` (floating-point
rounding of a pair that slid along its half-plane) is taken as touching, not
colliding, and an exact head-on tie goes to starboard.

**Fixed circular obstacle.** The velocity obstacle of a disc of centre ``c``
and radius ``R_o`` (the obstacle's radius plus a margin) is the same
truncated cone, with ``r = c - p_i``, the obstacle's velocity 0, its own
horizon ``tau_o`` and share 1 (it does not move aside): :func:`orca_line`
with those arguments. This is RVO2's obstacle handling for one convex vertex
of radius ``R_o`` (the "cut-off circle" and "legs" cases of its obstacle
loop), with a circle in place of a polygon's vertices and edges. The line is
tangent to that cone where it is nearest the vessel's current velocity, so
it keeps every velocity that stays out of the disc for ``tau_o`` and
contains ``v = 0`` (a vessel outside an obstacle can always stop).

**Moving circle** (a ship in traffic, or any circle with a velocity ``v_o``):
the half-plane of a neighbour that does not run the filter and keeps its
velocity, with ``r = c - p_i``, ``w = v_i - v_o``, its own horizon
``tau_ship`` (a ship is fast: the vessel must give way early) and share 1.
It is soft, as a neighbour's is: ``v = 0`` need not be out of its way, so
the fallback may give it up.

**The program** (:func:`solve_velocity`): the velocity nearest the desired
one, ``min |v - v_des|`` subject to every line and ``|v| <= v_max``, solved
exactly by RVO2's incremental algorithm: the optimum of the first ``k``
constraints is kept; when line ``k + 1`` cuts it off, the new optimum lies on
that line (the objective is strictly convex and the set convex), a 1-D
problem solved in closed form against the previous lines and the speed disc
(:func:`linear_program1`, :func:`linear_program2`). The lines are taken in
the given order, not shuffled: with the few lines of one vessel (obstacles
plus at most a neighbour cap) the worst case, ``O(L^2)``, is cheap, and the
result does not depend on a random draw (it is the unique minimiser either
way). When the lines and the disc have no common point the vessel takes the
*safest velocity*, :func:`linear_program3`: the obstacles' lines kept hard,
the velocity of at most ``v_max`` that minimises the largest violation of the
vessel lines (a 3-D linear program, solved as RVO2 does by 2-D programs on
the bisectors), and the status says so (:class:`Status`).

Everything here allocates nothing and keeps no state: the caller passes the
line buffers, one pair per thread.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

from musv.compiled import kernel
from musv.traffic import (
    CROSSING_GIVE_WAY,
    CROSSING_STAND_ON,
    HEAD_ON,
    EncounterCriteria,
    bearings,
    encounter_code,
)


class Status(IntEnum):
    """What the filter did to a vessel's velocity this step."""

    #: Every half-plane and the speed bound hold: the least change to the desired velocity.
    FEASIBLE = 0
    #: No velocity meets them all: the safest velocity (:func:`linear_program3`); report the step.
    INFEASIBLE_SAFEST = 1
    #: Not filtered: a row that does not run the filter (a ship), its desired velocity returned.
    PASSED = 2


#: :class:`Status` as plain integers for compiled code.
FEASIBLE, INFEASIBLE_SAFEST, PASSED = int(Status.FEASIBLE), int(Status.INFEASIBLE_SAFEST), int(Status.PASSED)

#: Columns of a line: its point [m/s] and unit direction.
PX, PY, DX, DY = 0, 1, 2, 3

#: Columns of an obstacle row ``(cx, cy, r, vx, vy)``: its velocity's (zero for a fixed circle).
OVX, OVY = 3, 4

#: Lines whose directions' cross product is at most this are parallel (RVO2's ``RVO_EPSILON``, float64).
PARALLEL = 1e-12
#: A pair less than ``TOUCH R`` inside its separation ``R`` is touching, not colliding (:func:`orca_line`).
TOUCH = 1e-9
#: Below this a length [m or m/s] is zero.
TINY = 1e-12

#: DNV's encounter limits (:class:`musv.traffic.EncounterCriteria`'s defaults) [rad].
_DNV = EncounterCriteria()
OVERTAKING_LIMIT, HEAD_ON_LIMIT, CROSSING_LIMIT, ABAFT_BEAM = (
    _DNV.overtaking, _DNV.head_on, _DNV.crossing, _DNV.abaft_beam)


@kernel(inline="always")
def closes_within(rx: float, ry: float, wx: float, wy: float, radius: float, horizon: float) -> bool:
    """Whether a circle at ``r`` comes within ``radius`` in ``[0, horizon]`` at relative velocity ``w``.

    ``w = v - v_o``, the vessel's velocity less the circle's: the circle is at
    ``r - t w`` after ``t``.
    """
    ww = wx * wx + wy * wy
    t = 0.0 if ww <= 0.0 else min(max((rx * wx + ry * wy) / ww, 0.0), horizon)
    cx, cy = rx - t * wx, ry - t * wy
    return cx * cx + cy * cy < radius * radius


@kernel(inline="always")
def turn_to_starboard(lines: np.ndarray, k: int, vx: float, vy: float) -> tuple[float, float]:
    """``v`` turned to starboard, at its speed, by the least angle that puts it beyond line ``k``.

    Giving way, a vessel alters course, substantially (rule 8(b): an
    alteration of course alone may be the most effective action) rather than
    creeping to the line as the least change would, slowing and turning a
    little: the program then starts from the turned velocity. Unchanged
    where ``v`` is beyond the line already, or no turn of up to 180 degrees
    at its speed reaches it (the program's least change then decides).
    """
    px, py, dx, dy = lines[k, PX], lines[k, PY], lines[k, DX], lines[k, DY]
    if det(dx, dy, vx - px, vy - py) >= 0.0:
        return vx, vy
    speed = math.sqrt(vx * vx + vy * vy)
    # Beyond the line: n . v >= n . p with n = (-dy, dx), i.e. speed cos(psi + theta - eta) >= k.
    need = -dy * px + dx * py
    if speed <= TINY or need > speed:
        return vx, vy
    eta = math.atan2(dx, -dy)
    psi = math.atan2(vy, vx)
    theta = (-math.acos(need / speed) - (psi - eta)) % (2.0 * math.pi)
    if theta > math.pi:
        return vx, vy
    # A hair further, so that rounding leaves it on the allowed side.
    theta = min(theta + 1e-9, math.pi)
    return speed * math.cos(psi + theta), speed * math.sin(psi + theta)


@kernel(inline="always")
def starboard_line(rx: float, ry: float, ovx: float, ovy: float,
                   radius: float) -> tuple[float, float, float, float]:
    """Give way to starboard: relative velocities beyond the starboard leg of a ship's velocity obstacle.

    The velocity obstacle of a circle of ``radius`` at ``r`` (outside it) is
    the cone from the origin of relative velocities ``w = v - v_o`` about
    ``r``, of half-angle ``phi = asin(radius / |r|)``. Its starboard leg is
    ``r`` turned by ``+phi``; the half-plane beyond it holds the relative
    velocities that pass the ship with it on the vessel's port side, which
    is what an alteration to starboard does head-on and crossing from
    starboard (COLREG rules 14 and 15; Kuwata et al. 2014). It lies outside the whole cone,
    not only its ``tau`` part: a velocity in it never closes within
    ``radius``. In velocity space the line passes through ``v_o``.

    Returns:
        The line ``(px, py, dx, dy)``: allowed ``det(d, v - p) >= 0``.
    """
    dist = math.sqrt(rx * rx + ry * ry)
    s = radius / dist
    c = math.sqrt(max(1.0 - s * s, 0.0))
    return ovx, ovy, (rx * c - ry * s) / dist, (rx * s + ry * c) / dist


@kernel(inline="always")
def det(ax: float, ay: float, bx: float, by: float) -> float:
    """The cross product ``a x b`` (RVO2's ``det``)."""
    return ax * by - ay * bx


@kernel
def orca_line(rx: float, ry: float, wx: float, wy: float, radius: float, inv_tau: float, inv_dt: float,
              share: float, vx: float, vy: float) -> tuple[float, float, float, float]:
    """ORCA's half-plane for a vessel at velocity ``v`` against one neighbour (RVO2's agent loop).

    After ``Agent::computeNewVelocity`` (``snape/RVO2``, ``src/Agent.cpp``,
    "Create agent ORCA lines"), ORCA section 4. The velocity obstacle is the
    cone from the origin tangent to ``D(r, R)`` truncated by ``D(r / tau, R / tau)``;
    ``u`` runs from ``w`` to its nearest boundary point, on the cut-off circle
    when ``w`` is nearest its front arc, else on the nearer leg; the line
    passes through ``v + share u``, perpendicular to ``u``.

    Two choices differ from RVO2:

    * Touching: ``|r|`` in ``[R (1 - TOUCH), R]`` is taken as touching and the
      velocity obstacle built with ``R = |r|``: the half-plane of relative
      velocities that do not close in (``w . r <= 0``), kept over the whole
      step. Without it a pair that slid along its half-plane and ended
      ``1e-15`` m inside ``R`` would take the one-step collision disc, whose
      chord may cut a few millimetres inside ``R`` during the step.
    * Head-on tie: where ``w`` is exactly along ``r`` (``det(r, w) = 0``) the
      left leg is taken (RVO2 takes the right): the relative velocity turns
      to ``+90`` degrees of ``r``, starboard in musv's frame, for both vessels.

    Args:
        rx: the neighbour's position less the vessel's, ``r`` [m], along x;
        ry: along y.
        wx: the vessel's current velocity less the neighbour's, ``w`` [m/s], along x;
        wy: along y.
        radius: the separation ``R`` [m], the sum of the two radii (> 0).
        inv_tau: ``1 / tau``, the time horizon's inverse [1/s].
        inv_dt: ``1 / dt``, the step's inverse [1/s] (the collision case).
        share: the vessel's share of the avoidance: 1/2 against a vessel
            that runs the filter too, 1 against one that does not or an obstacle.
        vx: the vessel's current velocity ``v`` [m/s], along x;
        vy: along y.

    Returns:
        The line ``(px, py, dx, dy)``: allowed ``det(d, v - p) >= 0``.
    """
    dist_sq = rx * rx + ry * ry
    touch = radius * (1.0 - TOUCH)
    if dist_sq >= touch * touch and dist_sq > TINY * TINY:
        # No collision (or touching: the cone then is the half-plane w . r > 0).
        comb, comb_sq = radius, radius * radius
        if dist_sq < comb_sq:  # touching: R = |r|
            comb, comb_sq = math.sqrt(dist_sq), dist_sq
        # From the cut-off centre r / tau to w.
        cx, cy = wx - inv_tau * rx, wy - inv_tau * ry
        c_sq = cx * cx + cy * cy
        dot1 = cx * rx + cy * ry
        if dot1 < 0.0 and dot1 * dot1 > comb_sq * c_sq:
            # Nearest the front arc of the cut-off circle.
            c_len = math.sqrt(c_sq)
            ux_, uy_ = cx / c_len, cy / c_len
            dx, dy = uy_, -ux_
            s = comb * inv_tau - c_len
            ux, uy = s * ux_, s * uy_
        else:
            # Nearest a leg; |d| = 1 since comb <= dist.
            leg = math.sqrt(max(dist_sq - comb_sq, 0.0))
            inv = 1.0 / dist_sq
            if det(rx, ry, cx, cy) >= 0.0:
                dx, dy = (rx * leg - ry * comb) * inv, (rx * comb + ry * leg) * inv
            else:
                dx, dy = -(rx * leg + ry * comb) * inv, -(-rx * comb + ry * leg) * inv
            dot2 = wx * dx + wy * dy
            ux, uy = dot2 * dx - wx, dot2 * dy - wy
    else:
        # Collision: the cut-off disc of one step, D(r / dt, R / dt).
        dist = math.sqrt(dist_sq)
        cx, cy = wx - inv_dt * rx, wy - inv_dt * ry
        c_len = math.sqrt(cx * cx + cy * cy)
        if c_len > TINY:
            ux_, uy_ = cx / c_len, cy / c_len
        elif dist > TINY:
            ux_, uy_ = -rx / dist, -ry / dist
        else:
            ux_, uy_ = -1.0, 0.0
        dx, dy = uy_, -ux_
        s = radius * inv_dt - c_len
        ux, uy = s * ux_, s * uy_
    return vx + share * ux, vy + share * uy, dx, dy


@kernel
def linear_program1(lines: np.ndarray, line_no: int, radius: float, optx: float, opty: float,
                    direction_opt: bool) -> tuple[bool, float, float]:
    """The optimum on line ``line_no`` subject to lines ``0 .. line_no - 1`` and ``|v| <= radius``.

    RVO2's ``linearProgram1`` (``snape/RVO2``, ``src/Agent.cpp``): the chord
    of the speed disc on the line, cut by every earlier line, then the point
    of it nearest ``opt`` (or, with ``direction_opt``, its end furthest along
    the unit vector ``opt``).

    Returns:
        ``(found, x, y)``; ``found`` False when the chord is empty.
    """
    px, py, dx, dy = lines[line_no, PX], lines[line_no, PY], lines[line_no, DX], lines[line_no, DY]
    dot = px * dx + py * dy
    # RVO2 takes dot^2 + r^2 - |p|^2; with a point far out (|p| >> r) that
    # difference cancels and the chord's ends land outside the disc by
    # eps |p|^2 / r^2 (1.4e-12 of v_max^2 with |p| = 2.7 m/s, r = 0.125 m/s).
    # The distance of the line from the origin, det(d, p), gives the same
    # chord with an error of eps |p| / r.
    offset = det(dx, dy, px, py)
    discriminant = radius * radius - offset * offset
    if discriminant < 0.0:
        return False, 0.0, 0.0
    root = math.sqrt(discriminant)
    t_left, t_right = -dot - root, -dot + root
    for i in range(line_no):
        qx, qy, ex, ey = lines[i, PX], lines[i, PY], lines[i, DX], lines[i, DY]
        denominator = det(dx, dy, ex, ey)
        numerator = det(ex, ey, px - qx, py - qy)
        if abs(denominator) <= PARALLEL:
            # Parallel: line i holds all along this one or nowhere on it. RVO2 tests
            # numerator < 0; a tolerance of TINY keeps two coincident lines
            # (numerator -1e-17 by rounding) from being taken for disjoint ones.
            if numerator < -TINY:
                return False, 0.0, 0.0
            continue
        t = numerator / denominator
        if denominator >= 0.0:
            t_right = min(t_right, t)
        else:
            t_left = max(t_left, t)
        if t_left > t_right:
            return False, 0.0, 0.0
    if direction_opt:
        t = t_right if optx * dx + opty * dy > 0.0 else t_left
    else:
        t = min(max(dx * (optx - px) + dy * (opty - py), t_left), t_right)
    return True, px + t * dx, py + t * dy


@kernel
def linear_program2(lines: np.ndarray, n_lines: int, radius: float, optx: float, opty: float,
                    direction_opt: bool) -> tuple[int, float, float]:
    """The optimum subject to lines ``0 .. n_lines - 1`` and ``|v| <= radius``, incrementally.

    RVO2's ``linearProgram2`` (``snape/RVO2``, ``src/Agent.cpp``): start from
    the optimum of the disc alone (``opt`` clipped to it, or ``radius opt``
    with ``direction_opt``), and whenever a line cuts off the current optimum
    move it onto that line (:func:`linear_program1`).

    Returns:
        ``(failed, x, y)``: ``failed`` is ``n_lines`` when every line holds,
        else the first line that no point of the disc and the earlier lines
        meets, with ``(x, y)`` the optimum of the lines before it.
    """
    if direction_opt:
        x, y = optx * radius, opty * radius
    else:
        norm_sq = optx * optx + opty * opty
        if norm_sq > radius * radius:
            scale = radius / math.sqrt(norm_sq)
            x, y = optx * scale, opty * scale
        else:
            x, y = optx, opty
    for i in range(n_lines):
        if det(lines[i, DX], lines[i, DY], lines[i, PX] - x, lines[i, PY] - y) > 0.0:
            found, nx, ny = linear_program1(lines, i, radius, optx, opty, direction_opt)
            if not found:
                return i, x, y
            x, y = nx, ny
    return n_lines, x, y


@kernel
def linear_program3(lines: np.ndarray, n_hard: int, n_lines: int, begin: int, radius: float, x: float,
                    y: float, proj: np.ndarray) -> tuple[float, float]:
    """The safest velocity: lines ``0 .. n_hard - 1`` hard, the largest violation of the rest least.

    RVO2's ``linearProgram3`` (``snape/RVO2``, ``src/Agent.cpp``): the 3-D
    linear program in ``(v, delta)``, minimise ``delta`` subject to every soft
    line's signed distance to ``v`` being at least ``-delta``, the hard lines
    and ``|v| <= radius``, solved incrementally from line ``begin`` (the one
    :func:`linear_program2` failed at) with ``(x, y)`` its result so far: a
    line violated by more than the current ``delta`` puts the optimum where
    its violation is ``delta``, a 2-D program over the bisectors with the
    earlier soft lines, maximising the distance into it.

    Args:
        lines: (L, 4).
        n_hard: the first ``n_hard`` lines are hard (the obstacles).
        n_lines: lines used.
        begin: the line :func:`linear_program2` failed at.
        radius: the speed bound [m/s].
        x: :func:`linear_program2`'s result [m/s], along x;
        y: along y.
        proj: (L, 4) scratch for the bisectors.

    Returns:
        The velocity ``(x, y)``.
    """
    distance = 0.0
    for i in range(begin, n_lines):
        px, py, dx, dy = lines[i, PX], lines[i, PY], lines[i, DX], lines[i, DY]
        if det(dx, dy, px - x, py - y) > distance:
            m = 0
            for j in range(n_hard):
                proj[m, PX], proj[m, PY], proj[m, DX], proj[m, DY] = \
                    lines[j, PX], lines[j, PY], lines[j, DX], lines[j, DY]
                m += 1
            for j in range(n_hard, i):
                qx, qy, ex, ey = lines[j, PX], lines[j, PY], lines[j, DX], lines[j, DY]
                determinant = det(dx, dy, ex, ey)
                if abs(determinant) <= PARALLEL:
                    if dx * ex + dy * ey > 0.0:
                        continue  # parallel, the same way: line j holds wherever line i does
                    bx, by = 0.5 * (px + qx), 0.5 * (py + qy)
                else:
                    t = det(ex, ey, px - qx, py - qy) / determinant
                    bx, by = px + t * dx, py + t * dy
                gx, gy = ex - dx, ey - dy
                g = math.sqrt(gx * gx + gy * gy)
                proj[m, PX], proj[m, PY], proj[m, DX], proj[m, DY] = bx, by, gx / g, gy / g
                m += 1
            failed, nx, ny = linear_program2(proj, m, radius, -dy, dx, True)
            # Failing here is floating-point rounding only (the current velocity
            # is feasible for this program by construction): keep it, as RVO2 does.
            if failed == m:
                x, y = nx, ny
            distance = det(dx, dy, px - x, py - y)
    return x, y


@kernel
def solve_velocity(lines: np.ndarray, n_hard: int, n_lines: int, v_max: float, desired_x: float,
                   desired_y: float, proj: np.ndarray) -> tuple[float, float, int]:
    """The velocity nearest ``desired`` within every line and ``|v| <= v_max``, or the safest.

    RVO2's ``computeNewVelocity`` ending: :func:`linear_program2` with the
    desired velocity, and :func:`linear_program3` from where it failed.

    Args:
        lines: (L, 4).
        n_hard: the first ``n_hard`` lines (the obstacles) are kept hard if
            the program is infeasible.
        n_lines: lines ``0 .. n_lines - 1`` are used.
        v_max: the speed bound [m/s] (>= 0).
        desired_x: the desired (fused) velocity [m/s], along x;
        desired_y: along y.
        proj: (L, 4) scratch.

    Returns:
        ``(vx, vy, status)``: :data:`FEASIBLE` or :data:`INFEASIBLE_SAFEST`.
    """
    failed, x, y = linear_program2(lines, n_lines, v_max, desired_x, desired_y, False)
    if failed < n_lines:
        x, y = linear_program3(lines, n_hard, n_lines, failed, v_max, x, y, proj)
        return x, y, INFEASIBLE_SAFEST
    return x, y, FEASIBLE


@kernel
def vessel_lines(i: int, positions: np.ndarray, velocities: np.ndarray, desired: np.ndarray,
                 v_max: np.ndarray, reciprocal: np.ndarray, neighbours: np.ndarray, first: int,
                 n_neighbours: int, obstacles: np.ndarray,
                 separation: float, tau: float, tau_obstacle: float, tau_ship: float, dt: float,
                 obstacle_margin: float, colregs: bool, lines: np.ndarray) -> tuple[int, int, int]:
    """Write vessel ``i``'s lines into ``lines``: fixed circles' (hard), moving ones', neighbours'.

    A fixed circle is left out when even ``v_max`` cannot reach its velocity
    obstacle, ``|c - p_i| - R_o >= tau_obstacle v_max_i`` (RVO2's obstacle
    range, ``Agent::computeNeighbors``): its line could not cut the speed disc.
    A moving circle (a nonzero velocity) is a ship that keeps its velocity:
    the half-plane of a neighbour that does not run the filter (share 1, its
    own horizon ``tau_ship``), soft as a neighbour's (``v = 0`` need not be
    safe from it), left out beyond ``R_o + tau_ship (v_max_i + |v_o|)``.
    With ``colregs``, the encounter's class (:func:`musv.traffic.encounter_code`,
    from the vessel's desired course and the ship's course) decides:

    * head-on, crossing from starboard (the vessel gives way, rules 14 and
      15) or from port (it stands on, but a ship sailed by musv never gives
      way, so it must act, rule 17(b), and not to port, 17(c)):
      :func:`starboard_line` while the desired velocity would bring the
      vessel inside ``R_o`` within ``tau_ship`` (:func:`closes_within`);
    * otherwise (overtaking, being overtaken, no risk) ORCA's line.

    A starboard line is taken only where some velocity within ``v_max``
    lies beyond it (a ship too fast to pass astern of keeps ORCA's line).

    Args:
        i: the vessel.
        positions: (N, 2) [m], every vessel's.
        velocities: (N, 2) [m/s], every vessel's current velocity (ORCA's
            "optimal" velocities).
        desired: (N, 2) [m/s], every vessel's desired velocity (its course
            decides the COLREG class of an encounter with a ship).
        v_max: (N,) [m/s].
        reciprocal: (N,) bool: whether each vessel runs the filter (share
            1/2 against it, else 1).
        neighbours: int, a flat list in which the vessels ``i`` avoids are
            ``neighbours[first : first + n_neighbours]`` (``i`` itself is
            skipped): one row of an (N, K) table flattened (``first = i K``),
            or a compressed list (``first`` the row's start), with no view taken.
        first: where vessel ``i``'s neighbours begin in ``neighbours``.
        n_neighbours: how many there are.
        obstacles: (M, 5) circles ``(cx, cy, r, vx, vy)`` [m, m/s]: fixed
            where the velocity is zero, else moving at that velocity.
        separation: ``R`` [m].
        tau: the vessels' time horizon [s] (``>= dt``).
        tau_obstacle: the fixed circles' time horizon [s] (``>= dt``).
        tau_ship: the moving circles' time horizon [s] (``>= dt``).
        dt: the step [s].
        obstacle_margin: [m], added to each obstacle's radius.
        colregs: give way to ships to starboard (head-on, crossing).
        lines: (L, 4) out, ``L >= M + n_neighbours`` (more lines are dropped).

    Returns:
        ``(n_hard, n_lines, n_starboard)``: the fixed circles' lines are
        ``lines[:n_hard]``, the starboard lines ``lines[n_hard:n_hard + n_starboard]``.
    """
    px, py = positions[i, 0], positions[i, 1]
    vx, vy = velocities[i, 0], velocities[i, 1]
    capacity = lines.shape[0]
    inv_tau, inv_tau_o, inv_tau_s, inv_dt = 1.0 / tau, 1.0 / tau_obstacle, 1.0 / tau_ship, 1.0 / dt
    reach = tau_obstacle * v_max[i]
    n = 0
    for q in range(obstacles.shape[0]):  # the fixed circles: hard
        if obstacles[q, OVX] != 0.0 or obstacles[q, OVY] != 0.0:
            continue
        rx, ry = obstacles[q, 0] - px, obstacles[q, 1] - py
        r_o = obstacles[q, 2] + obstacle_margin
        if rx * rx + ry * ry >= (r_o + reach) * (r_o + reach) or n >= capacity:
            continue
        lines[n, PX], lines[n, PY], lines[n, DX], lines[n, DY] = \
            orca_line(rx, ry, vx, vy, r_o, inv_tau_o, inv_dt, 1.0, vx, vy)
        n += 1
    n_hard = n
    n_starboard = 0
    for q in range(obstacles.shape[0]):  # the moving ones: a ship that does not give way, share 1
        ovx, ovy = obstacles[q, OVX], obstacles[q, OVY]
        if ovx == 0.0 and ovy == 0.0:
            continue
        rx, ry = obstacles[q, 0] - px, obstacles[q, 1] - py
        r_o = obstacles[q, 2] + obstacle_margin
        limit = r_o + tau_ship * (v_max[i] + math.sqrt(ovx * ovx + ovy * ovy))
        if rx * rx + ry * ry >= limit * limit or n >= capacity:
            continue
        if colregs and rx * rx + ry * ry > r_o * r_o:
            dvx, dvy = desired[i, 0], desired[i, 1]
            # The vessel's course: where it wants to go, else where it is going.
            if dvx * dvx + dvy * dvy > TINY * TINY:
                course = math.atan2(dvy, dvx)
            else:
                course = math.atan2(vy, vx)
            beta, alpha = bearings(rx, ry, course, math.atan2(ovy, ovx))
            kind = encounter_code(beta, alpha, OVERTAKING_LIMIT, HEAD_ON_LIMIT, CROSSING_LIMIT, ABAFT_BEAM)
            # Rules 14, 15 and 17(c): alter to starboard, where the vessel can make it.
            if ((kind == HEAD_ON or kind == CROSSING_GIVE_WAY or kind == CROSSING_STAND_ON)
                    and closes_within(rx, ry, dvx - ovx, dvy - ovy, r_o, tau_ship)):
                lpx, lpy, ldx, ldy = starboard_line(rx, ry, ovx, ovy, r_o)
                if det(ldx, ldy, lpx, lpy) <= v_max[i]:
                    # Kept together after the hard lines: the first soft line there moves to n.
                    first_soft = n_hard + n_starboard
                    lines[n, PX], lines[n, PY] = lines[first_soft, PX], lines[first_soft, PY]
                    lines[n, DX], lines[n, DY] = lines[first_soft, DX], lines[first_soft, DY]
                    lines[first_soft, PX], lines[first_soft, PY] = lpx, lpy
                    lines[first_soft, DX], lines[first_soft, DY] = ldx, ldy
                    n_starboard += 1
                    n += 1
                    continue
        lines[n, PX], lines[n, PY], lines[n, DX], lines[n, DY] = \
            orca_line(rx, ry, vx - ovx, vy - ovy, r_o, inv_tau_s, inv_dt, 1.0, vx, vy)
        n += 1
    for k in range(n_neighbours):
        j = neighbours[first + k]
        if j == i or n >= capacity:
            continue
        share = 0.5 if reciprocal[j] else 1.0
        lines[n, PX], lines[n, PY], lines[n, DX], lines[n, DY] = \
            orca_line(positions[j, 0] - px, positions[j, 1] - py, vx - velocities[j, 0],
                      vy - velocities[j, 1], separation, inv_tau, inv_dt, share, vx, vy)
        n += 1
    return n_hard, n, n_starboard


@kernel
def filter_vessel(i: int, positions: np.ndarray, velocities: np.ndarray, desired: np.ndarray,
                  v_max: np.ndarray, reciprocal: np.ndarray, neighbours: np.ndarray, first: int,
                  n_neighbours: int, obstacles: np.ndarray, separation: float, tau: float,
                  tau_obstacle: float, tau_ship: float, dt: float, obstacle_margin: float,
                  colregs: bool, lines: np.ndarray, proj: np.ndarray) -> tuple[float, float, int]:
    """Vessel ``i``'s filtered velocity: :func:`vessel_lines` then :func:`solve_velocity`.

    The per-vessel kernel, apart from any neighbour search: the engine calls
    it with its own neighbour lists and one ``lines``/``proj`` pair per thread
    (the arguments are those of :func:`vessel_lines`; ``desired`` (N, 2) the
    fused velocities [m/s]). A vessel that does not run the filter
    (``reciprocal[i]`` False) gets its desired velocity back, :data:`PASSED`.

    Returns:
        ``(vx, vy, status)``.
    """
    if not reciprocal[i]:
        return desired[i, 0], desired[i, 1], PASSED
    n_hard, n, n_starboard = vessel_lines(i, positions, velocities, desired, v_max, reciprocal, neighbours,
                                          first, n_neighbours, obstacles, separation, tau, tau_obstacle,
                                          tau_ship, dt, obstacle_margin, colregs, lines)
    want_x, want_y = desired[i, 0], desired[i, 1]
    for k in range(n_hard, n_hard + n_starboard):
        want_x, want_y = turn_to_starboard(lines, k, want_x, want_y)
    return solve_velocity(lines, n_hard, n, v_max[i], want_x, want_y, proj)


@kernel
def nearest_neighbours(positions: np.ndarray, neighbour_range: float, neighbours: np.ndarray,
                       counts: np.ndarray, dist_sq: np.ndarray) -> None:
    """Every vessel's nearest others within ``neighbour_range``, by brute force, nearest first.

    ``O(N^2)`` pair tests plus ``O(N K)`` insertions (RVO2's
    ``Agent::insertAgentNeighbor``, which keeps the ``K`` nearest): fine up to a
    few hundred vessels; the engine has its own grid (:mod:`musv.neighbours`).

    Args:
        positions: (N, 2) [m].
        neighbour_range: [m], strict (``|p_j - p_i| < range``).
        neighbours: (N, K) int out: vessel ``i``'s first ``counts[i]`` entries.
        counts: (N,) int out.
        dist_sq: (N, K) float scratch.
    """
    n_vessels, cap = neighbours.shape[0], neighbours.shape[1]
    range_sq = neighbour_range * neighbour_range
    for i in range(n_vessels):
        count = 0
        limit = range_sq
        for j in range(n_vessels):
            if j == i:
                continue
            rx, ry = positions[j, 0] - positions[i, 0], positions[j, 1] - positions[i, 1]
            d = rx * rx + ry * ry
            if d >= limit or cap == 0:
                continue
            if count < cap:
                count += 1
            k = count - 1
            while k > 0 and d < dist_sq[i, k - 1]:
                dist_sq[i, k], neighbours[i, k] = dist_sq[i, k - 1], neighbours[i, k - 1]
                k -= 1
            dist_sq[i, k], neighbours[i, k] = d, j
            if count == cap:
                limit = dist_sq[i, cap - 1]
        counts[i] = count


@kernel
def filter_listed(positions: np.ndarray, velocities: np.ndarray, desired: np.ndarray, v_max: np.ndarray,
                  reciprocal: np.ndarray, neighbours: np.ndarray, counts: np.ndarray, obstacles: np.ndarray,
                  separation: float, tau: float, tau_obstacle: float, tau_ship: float, dt: float,
                  obstacle_margin: float, colregs: bool, lines: np.ndarray, proj: np.ndarray,
                  out: np.ndarray, status: np.ndarray) -> None:
    """Filter every vessel given its neighbour list: :func:`filter_vessel` in a loop.

    ``O(N (M + K^2))`` (``K^2`` the worst case of the incremental program).

    Args:
        positions: (N, 2) [m].
        velocities: (N, 2) [m/s], the current velocities.
        desired: (N, 2) [m/s], the fused velocities.
        v_max: (N,) [m/s].
        reciprocal: (N,) bool, whether each vessel runs the filter.
        neighbours: (N, K) int, C-contiguous, vessel ``i``'s neighbours its
            first ``counts[i]`` entries.
        counts: (N,) int.
        obstacles: (M, 5) ``(cx, cy, r, vx, vy)`` [m, m/s] (:func:`vessel_lines`).
        separation: ``R`` [m].
        tau: [s].
        tau_obstacle: [s].
        tau_ship: [s].
        dt: [s].
        obstacle_margin: [m].
        colregs: give way to ships to starboard (:func:`vessel_lines`).
        lines: (L, 4) scratch, ``L >= M + K``.
        proj: (L, 4) scratch.
        out: (N, 2) out, the filtered velocities [m/s].
        status: (N,) int out (:class:`Status`).
    """
    flat = neighbours.reshape(-1)  # C-contiguous (N, K): one view, row i from i K
    width = neighbours.shape[1]
    for i in range(positions.shape[0]):
        vx, vy, st = filter_vessel(i, positions, velocities, desired, v_max, reciprocal, flat, i * width,
                                   counts[i], obstacles, separation, tau, tau_obstacle, tau_ship, dt,
                                   obstacle_margin, colregs, lines, proj)
        out[i, 0], out[i, 1], status[i] = vx, vy, st


@kernel
def filter_fleet(positions: np.ndarray, velocities: np.ndarray, desired: np.ndarray, v_max: np.ndarray,
                 reciprocal: np.ndarray, obstacles: np.ndarray, separation: float, tau: float,
                 tau_obstacle: float, tau_ship: float, dt: float, obstacle_margin: float, colregs: bool,
                 neighbour_range: float, max_neighbours: int, out: np.ndarray, status: np.ndarray) -> None:
    """Filter a fleet: :func:`nearest_neighbours` by brute force, then :func:`filter_listed`.

    ``O(N^2)`` for the search, ``O(N (M + K^2))`` for the programs; the
    arguments as :func:`filter_listed`, ``max_neighbours`` the cap ``K``.
    """
    n = positions.shape[0]
    cap = max(max_neighbours, 0)
    neighbours = np.empty((n, cap), dtype=np.int64)
    counts = np.empty(n, dtype=np.int64)
    dist_sq = np.empty((n, cap), dtype=np.float64)
    nearest_neighbours(positions, neighbour_range, neighbours, counts, dist_sq)
    lines = np.empty((obstacles.shape[0] + cap, 4), dtype=np.float64)
    proj = np.empty_like(lines)
    filter_listed(positions, velocities, desired, v_max, reciprocal, neighbours, counts, obstacles,
                  separation, tau, tau_obstacle, tau_ship, dt, obstacle_margin, colregs, lines, proj, out,
                  status)
