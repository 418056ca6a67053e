"""The behaviours of section III as tasks (eqs. 8-17), written from the paper and the docs.

Each behaviour of vessel ``i`` is a task value ``sigma``, its Jacobian
``J = d sigma / d p_i``, a desired value ``sigma_d`` and a gain ``lambda``; its
velocity is eq. 8, ``v = J^+ lambda (sigma_d - sigma)``, with ``J^+`` from the
SVD (:func:`reference.linalg.pinv`). A level is one task instance for every
vessel of the fleet at once: its Jacobians are stacked ``(N, m, 2)`` and its
velocities ``(N, 2)``. An instance that does not act for a vessel enters its
stack with ``J = 0`` and ``v = 0``.

Conventions taken from ``docs/theory.md`` and the task modules' docstrings:

* target reaching (eqs. 9-11): ``sigma = D_c = |p_t - p_i|``, ``sigma_d = 0``,
  ``J = -(p_t - p_i)^T / D_c`` (the zero row on the goal itself); the goal
  ``p_t`` is the vessel's own slot at the target, ``Scenario.goals()``;
* collision avoidance (eqs. 12-14): ``sigma = D_a``, ``sigma_d = d``,
  ``J = (p_i - p_a)^T / D_a``, acting while ``D_a < d``; a polygon's
  ``sigma`` is the signed distance to its nearest boundary point and
  ``sigma_d`` its influence radius, ``J`` the outward normal there (the edge's
  normal on the outline); vessel ``i`` avoids vessel ``j`` if ``j < i``
  ("logical") or ``j != i`` ("symmetric"); on an obstacle's centre ``J = +x``,
  and of two vessels on one point the higher-numbered is pushed along ``+x``,
  the other along ``-x``; a moving vessel or obstacle that closes in adds its
  closing speed ``max(0, J v_a)`` to the rate (capped at ``v_max`` under ANSB);
* cooperative formation (eqs. 15-17): ``sigma = p_i - c`` with ``c`` the mean
  of the positions, ``sigma_d`` the slot offset, ``J = I`` (the sign of eq. 15
  taken toward the slot);
* gains: NSB constants; ANSB eq. 10 and 16, ``v_max / sqrt(e^2 + r^2)``, and
  eq. 13, ``v_max / max(e0, e)`` with ``e0`` the error when avoidance started;
* set-based avoidance (``activation = "set-based"``, docs/theory.md): with
  ``F`` the last step's free plan (every level but the avoidance) and ``v_a``
  the velocity of what is avoided, an instance acts unless ``J (F - v_a) >= 0``,
  and then only if it acted last step and
  ``D_a < d + margin``, or ``D_a < d``; its error is ``max(d - D_a, 0)``, its
  ANSB gain ``v_max / max(h, e)``. It goes round on a side chosen at onset and
  kept: that of the relative free plan's component along the circle's
  tangent when that is more than a tenth of the plan's speed, else starboard
  of the approach; along that tangent ``t`` it adds
  ``max(0, -J r - t . r)`` (``r`` the relative free plan), nothing before a first step.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np
import shapely

from musv.obstacles import merge_overlapping
from reference.linalg import pinv

#: Distances at or below this count as zero where a direction is needed [m] (docs/theory.md).
TINY = 1e-12
#: Closer than this to a polygon's outline counts as on it: the edge's normal is used [m].
ON_OUTLINE = 1e-9

#: Parameters of each behaviour when a scenario gives none (the documented defaults).
DEFAULTS: dict[str, dict[str, Any]] = {
    "target_reaching": {"gain_per_s": 0.001, "regulation_radius_m": 40.0},
    "formation": {"gain_per_s": 0.020, "threshold_m": 10.0},
    "collision_avoidance": {"gain_per_s": 0.025, "vessel_safe_distance_m": 5.0,
                            "inter_vessel_rule": "logical", "compensate_vessel_motion": True,
                            "activation": "paper", "release_margin_m": 1.0, "push_depth_m": 2.0,
                            "merge_overlapping_obstacles": True},
}

#: An avoidance instance: ``("obstacle", k)`` or ``("vessel", j)``.
Instance = tuple[str, int]


@dataclass(frozen=True)
class Level:
    """One level of every vessel's priority stack.

    Attributes:
        label: its name in the logs (``"target_reaching"``, ``"avoid_obstacle_1"``, ``"avoid_usv_2"``).
        jacobian: (N, m, 2) each vessel's task Jacobian (zero where the level does not act).
        velocity: (N, 2) [m/s] each vessel's task velocity, eq. 8 (zero where it does not act).
        active: (N,) whether the level acts on each vessel.
        instance: the avoidance instance, or None for target reaching and formation.
        error: (N,) error norm ``|sigma_d - sigma|`` where active (NaN elsewhere).
        kept: (N,) what an acting avoidance instance keeps in the memory: its
            onset error (eq. 13), or under set-based activation the side it goes
            round on (+1 port, -1 starboard of the approach).
        gain: (N,) [1/s] an avoidance instance's gain ``lambda_a`` where active (0
            elsewhere): how much its task velocity moves per metre of error.
        lever: (N,) [m] the distance its direction ``u`` is taken over where active
            (to a circle's centre, a polygon's nearest point, the other vessel; inf
            elsewhere): ``u`` turns by about (an error in position) / ``lever``.
    """

    label: str
    jacobian: np.ndarray
    velocity: np.ndarray
    active: np.ndarray
    instance: Instance | None = None
    error: np.ndarray | None = None
    kept: np.ndarray | None = None
    gain: np.ndarray | None = None
    lever: np.ndarray | None = None


def task_params(scenario: Any, kind: str) -> SimpleNamespace:
    """The ``[guidance.<kind>]`` parameters of ``scenario``, the documented defaults filled in."""
    given = scenario.guidance.params.get(kind)
    values = dict(DEFAULTS[kind])
    for key in values:
        if given is not None and hasattr(given, key):
            values[key] = getattr(given, key)
    return SimpleNamespace(**values)


def eq8(jacobian: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """Eq. 8 for a stack of vessels: ``J^+ r``, ``J`` (N, m, 2), ``r = lambda (sigma_d - sigma)`` (N, m)."""
    return (pinv(jacobian) @ rate[..., None])[..., 0]


def soft_saturation(v_max: np.ndarray, e: np.ndarray, r: float) -> np.ndarray:
    """ANSB gain of eqs. 10 and 16, ``v_max / sqrt(e^2 + r^2)`` [1/s]."""
    return v_max / np.sqrt(e * e + r * r)


def target_level(method: str, params: SimpleNamespace, positions: np.ndarray, goals: np.ndarray,
                 v_max: np.ndarray) -> Level:
    """Target reaching, eqs. 9-11."""
    to_goal = goals - positions
    dist = np.linalg.norm(to_goal, axis=1)
    far = dist > TINY
    jac = np.zeros((len(positions), 1, 2))
    jac[far, 0] = -to_goal[far] / dist[far, None]
    error = (0.0 - dist)[:, None]  # sigma_d - sigma
    if method == "nsb":
        lam = np.full(len(positions), params.gain_per_s)
    else:
        lam = soft_saturation(v_max, dist, params.regulation_radius_m)
    return Level("target_reaching", jac, eq8(jac, lam[:, None] * error), np.ones(len(positions), bool))


def formation_level(method: str, params: SimpleNamespace, positions: np.ndarray, offsets: np.ndarray,
                    v_max: np.ndarray) -> Level:
    """Cooperative formation, eqs. 15-17 (the sign of eq. 15 toward the slot)."""
    centre = positions.mean(axis=0)
    error = offsets - (positions - centre)  # delta_f,d - delta_f = x_f - p_i
    d_f = np.linalg.norm(error, axis=1)
    jac = np.broadcast_to(np.eye(2), (len(positions), 2, 2))
    if method == "nsb":
        lam = np.full(len(positions), params.gain_per_s)
    else:
        lam = soft_saturation(v_max, d_f, params.threshold_m)
    return Level("formation", jac, eq8(jac, lam[:, None] * error), np.ones(len(positions), bool))


def obstacle_motion(obstacle: Any, t: float) -> tuple[np.ndarray, np.ndarray]:
    """``(centre, velocity)`` of a circular obstacle at time ``t`` [s].

    A constant velocity moves the centre linearly; a track of timed
    waypoints ``(t, x, y)`` is followed linearly between them and held before
    the first and after the last, its velocity that of the segment in hand
    (zero outside the track's span).
    """
    if obstacle.track:
        track = np.asarray(obstacle.track, dtype=float)
        times, xy = track[:, 0], track[:, 1:]
        centre = np.array([np.interp(t, times, xy[:, 0]), np.interp(t, times, xy[:, 1])])
        velocity = np.zeros(2)
        for k in range(len(times) - 1):
            if times[k] <= t < times[k + 1]:
                velocity = (xy[k + 1] - xy[k]) / (times[k + 1] - times[k])
        return centre, velocity
    velocity = np.asarray(obstacle.velocity, dtype=float)
    return np.asarray(obstacle.centre, dtype=float) + t * velocity, velocity


def polygon_distance(points: np.ndarray, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance from each point to a polygon's boundary and the outward unit normal.

    Args:
        points: (N, 2) [m].
        vertices: (V, 2) [m] the outline, not repeated at the end.

    Returns:
        ``(distance, normal)``: (N,) [m], negative inside; (N, 2) the direction
        from the nearest boundary point to the point, reversed inside; on the
        outline (within :data:`ON_OUTLINE`) the nearest edge's outward normal.
    """
    a = vertices
    edge = np.roll(vertices, -1, axis=0) - a
    rel = points[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("nvk,vk->nv", rel, edge) / np.einsum("vk,vk->v", edge, edge), 0.0, 1.0)
    gap = rel - t[..., None] * edge[None]  # point minus its nearest point on each edge
    dist = np.linalg.norm(gap, axis=-1)
    nearest = np.argmin(dist, axis=1)
    rows = np.arange(len(points))
    best, away = dist[rows, nearest], gap[rows, nearest]
    inside = shapely.contains_xy(shapely.Polygon(vertices), points[:, 0], points[:, 1])
    sign = np.where(inside, -1.0, 1.0)
    on = best <= ON_OUTLINE
    normal = np.zeros_like(points)
    np.divide(sign[:, None] * away, best[:, None], out=normal, where=~on[:, None])
    # The outward normal of an edge: to its right for an anticlockwise outline (positive shoelace area).
    ccw = np.sum(a[:, 0] * np.roll(a[:, 1], -1) - np.roll(a[:, 0], -1) * a[:, 1]) > 0.0
    e = edge[nearest]
    out = np.column_stack([e[:, 1], -e[:, 0]]) * (1.0 if ccw else -1.0)
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    normal[on] = out[on]
    return np.where(on, best, sign * best), normal


def obstacle_geometry(obstacle: Any, positions: np.ndarray, t: float
                      ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """``(sigma, u, sigma_d, velocity)`` of one obstacle for every vessel (eq. 14).

    ``sigma`` (N,) [m] and the Jacobian rows ``u`` (N, 2); ``sigma_d`` [m] the
    safe distance; the obstacle's velocity (2,) [m/s] (zero for a polygon).
    """
    if obstacle.shape == "polygon":
        sigma, u = polygon_distance(positions, np.asarray(obstacle.vertices, dtype=float))
        return sigma, u, float(obstacle.influence_radius), np.zeros(2)
    centre, velocity = obstacle_motion(obstacle, t)
    rel = positions - centre
    dist = np.linalg.norm(rel, axis=1)
    u = np.tile([1.0, 0.0], (len(positions), 1))  # +x on the centre
    far = dist > TINY
    u[far] = rel[far] / dist[far, None]
    return dist, u, float(obstacle.radius + obstacle.influence_radius), velocity


def vessel_geometry(positions: np.ndarray, j: int) -> tuple[np.ndarray, np.ndarray]:
    """``(D_a, u)`` of every vessel seen from vessel ``j`` as an obstacle (eq. 14): (N,), (N, 2)."""
    rel = positions - positions[j]
    dist = np.linalg.norm(rel, axis=1)
    numbers = np.arange(len(positions))
    u = np.zeros_like(positions)
    u[:, 0] = np.where(numbers >= j, 1.0, -1.0)  # on one point: the higher number along +x
    far = dist > TINY
    u[far] = rel[far] / dist[far, None]
    return dist, u


def avoids(rule: str, i: np.ndarray, j: int) -> np.ndarray:
    """Whether vessels ``i`` treat vessel ``j`` as an obstacle under the inter-vessel ``rule``."""
    return (j < i) if rule == "logical" else (j != i)


def would_act(params: SimpleNamespace, instance: Instance, sigma: np.ndarray, u: np.ndarray, safe: float,
              free: np.ndarray, other_velocity: np.ndarray,
              onset: Mapping[tuple[int, Instance], float]) -> np.ndarray:
    """(N,) whether each vessel's instance acts, before any cap on how many may.

    The paper's activation: inside the safe distance. The set-based one (the
    module docstring) from the last step's free plan ``free`` (N, 2), NaN
    before a first step, relative to the velocity of what is avoided
    ``other_velocity`` (N, 2), and whether the instance acted then (a key of ``onset``).
    """
    if params.activation != "set-based":
        return sigma < safe
    with np.errstate(invalid="ignore"):
        leaving = np.sum(u * (free - other_velocity), axis=1) >= 0.0  # NaN: False
    was = np.array([(i, instance) in onset for i in range(len(sigma))], dtype=bool)
    return ~leaving & ((was & (sigma < safe + params.release_margin_m)) | (sigma < safe))


def avoidance_level(label: str, instance: Instance, method: str, params: SimpleNamespace,
                    sigma: np.ndarray, u: np.ndarray, safe: float, acting: np.ndarray,
                    other_velocity: np.ndarray, v_max: np.ndarray,
                    onset: Mapping[tuple[int, Instance], float], free: np.ndarray) -> Level:
    """One avoidance instance for every vessel, eqs. 12-14 and its onset gain (eq. 13).

    Args:
        sigma: (N,) [m] the task value ``D_a``; ``safe`` its desired value ``d``.
        u: (N, 2) the Jacobian rows.
        acting: (N,) which vessels act on this instance (:func:`would_act`, within the caps).
        other_velocity: (N, 2) [m/s] the velocity of what is avoided (for the feed-forward).
        onset: the memory's onset errors ``e0 = d - D_a0``, by ``(vessel, instance)``
            (under set-based activation, the sides gone round on).
        free: (N, 2) [m/s] the last step's free plan (NaN before a first step).
    """
    n = len(sigma)
    active = acting
    error = np.where(active, np.maximum(safe - sigma, 0.0), np.nan)
    jac = np.zeros((n, 1, 2))
    rate = np.zeros((n, 1))
    kept = error.copy()
    gains = np.zeros(n)
    extra = np.zeros((n, 2))
    for i in np.flatnonzero(active):
        key = (int(i), instance)
        if params.activation == "set-based":
            kept[i], extra[i] = go_round(onset.get(key, np.nan), u[i], free[i] - other_velocity[i])
        else:
            kept[i] = onset.get(key, error[i])
        e = error[i]
        jac[i, 0] = u[i]
        if method == "nsb":
            lam = params.gain_per_s
        elif params.activation == "set-based":
            lam = v_max[i] / max(params.push_depth_m, e, TINY)
        else:
            e0 = onset.get((int(i), instance), e)
            lam = v_max[i] / max(e0, e)
        gains[i] = lam
        r = lam * e
        if params.compensate_vessel_motion:
            r += max(0.0, float(u[i] @ other_velocity[i]))
            if method == "ansb":
                r = min(r, v_max[i])  # an ANSB law promises |v_a| <= v_max, feed-forward included
        rate[i, 0] = r
    lever = np.where(active, np.abs(sigma), np.inf)
    return Level(label, jac, eq8(jac, rate) + extra, active, instance, error, kept, gains, lever)


def go_round(side: float, u: np.ndarray, r: np.ndarray) -> tuple[float, np.ndarray]:
    """The side kept (+1 port, -1 starboard of the approach ``-u``) and the velocity along its tangent."""
    port = np.array([-u[1], u[0]])  # u turned +90 degrees: to port of the approach -u
    if np.isnan(r).any():
        return (-1.0 if np.isnan(side) else side), np.zeros(2)
    if np.isnan(side):
        slide = float(port @ r)
        side = float(np.sign(slide)) if abs(slide) > 0.1 * float(np.linalg.norm(r)) else -1.0
    tangent = side * port
    return side, max(0.0, -float(u @ r) - float(tangent @ r)) * tangent


def stack_levels(scenario: Any, leg: Any, positions: np.ndarray, headings: np.ndarray,
                 speeds: np.ndarray, t: float, onset: Mapping[tuple[int, Instance], float],
                 free: np.ndarray | None = None, max_obstacles: int = 16,
                 max_neighbours: int = 16) -> tuple[list[Level], np.ndarray]:
    """Every level of the priority stack, highest first, for the fleet at ``positions``.

    Args:
        scenario: the mission (method, priority, parameters, obstacles, ``v_max``).
        leg: the one-leg scenario being sailed (its goals and slot offsets).
        positions: (N, 2) [m]; headings (N,) [rad] and speeds (N,) [m/s] of the vessels.
        t: time [s] (moving obstacles).
        onset: the onset errors of eq. 13 carried from the previous step
            (its keys: the instances acting then).
        free: (N, 2) [m/s] the previous step's free plan (NaN or None before a first step).
        max_obstacles, max_neighbours: at most this many obstacle and vessel
            avoidance instances act on one vessel at once, the first in stack
            order (docs/theory.md); the others are left out.

    Returns:
        The levels and (N,) how many avoidance instances each vessel left out.
    """
    spec = scenario.guidance
    v_max = scenario.v_max()
    n = len(positions)
    numbers = np.arange(n)
    left_out = np.zeros(n, dtype=int)
    free = np.full((n, 2), np.nan) if free is None else np.asarray(free, dtype=float)
    levels: list[Level] = []
    for kind in spec.priority:
        params = task_params(scenario, kind)
        if kind == "target_reaching":
            levels.append(target_level(spec.method, params, positions, leg.goals(), v_max))
        elif kind == "formation":
            levels.append(formation_level(spec.method, params, positions, leg.slot_offsets(), v_max))
        elif kind == "collision_avoidance":
            met = tuple(scenario.obstacles)
            if params.merge_overlapping_obstacles:
                # Fixed circles whose safe circles overlap, met as one (the grouping is
                # musv.obstacles.merge_overlapping's, a property-tested preprocessing step).
                met = merge_overlapping(met, np.concatenate([leg.initial_positions(), leg.goals()]))
            # An obstacle met through the first of its group never acts of its own.
            never = (np.full(n, np.inf), np.zeros((n, 2)), 0.0, np.zeros(2))
            geometry = [never if o is None else obstacle_geometry(o, positions, t) for o in met]
            acting = np.zeros((n, len(geometry)), dtype=bool)  # (N, M): vessel i acting on obstacle k
            for k, (sigma, u, safe, velocity) in enumerate(geometry):
                acting[:, k] = would_act(params, ("obstacle", k), sigma, u, safe, free,
                                         np.broadcast_to(velocity, (n, 2)), onset)
            kept = acting & (np.cumsum(acting, axis=1) <= max_obstacles)
            left_out += (acting & ~kept).sum(axis=1)
            for k, (sigma, u, safe, velocity) in enumerate(geometry):
                levels.append(avoidance_level(
                    f"avoid_obstacle_{k + 1}", ("obstacle", k), spec.method, params, sigma, u, safe,
                    kept[:, k], np.broadcast_to(velocity, (n, 2)), v_max, onset, free))
            safe = float(params.vessel_safe_distance_m)
            pairs = [vessel_geometry(positions, j) for j in range(n)]
            own = speeds[:, None] * np.column_stack([np.cos(headings), np.sin(headings)])
            # The vessels each one considers: the lowest-numbered max_neighbours it avoids
            # within reach (the safe distance, plus the release margin when set-based:
            # where an instance may act at all); the others within reach are left out.
            reach = safe + (params.release_margin_m if params.activation == "set-based" else 0.0)
            within = np.array([avoids(params.inter_vessel_rule, numbers, j) & (pairs[j][0] < reach)
                               for j in range(n)]).T  # (N, N): vessel j within vessel i's reach
            considered = within & (np.cumsum(within, axis=1) <= max_neighbours)
            left_out += (within & ~considered).sum(axis=1)
            kept = considered & np.array([
                would_act(params, ("vessel", j), pairs[j][0], pairs[j][1], safe, free,
                          np.broadcast_to(own[j], (n, 2)), onset) for j in range(n)]).T
            for j, (dist, u) in enumerate(pairs):
                levels.append(avoidance_level(
                    f"avoid_usv_{j + 1}", ("vessel", j), spec.method, params, dist, u, safe, kept[:, j],
                    np.broadcast_to(own[j], (n, 2)), v_max, onset, free))
        else:
            raise ValueError(f"the reference knows no behaviour {kind!r}")
    return levels, left_out
