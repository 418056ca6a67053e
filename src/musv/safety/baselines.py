"""Comparison methods for the safety filter: ORCA through ``pyrvo`` and the CBF-QP barrier certificate.

musv's own filter (:mod:`musv.safety.orca`) is compiled into the engine. To
compare it with what others use, two well-known methods filter the same
fused plans in the same runs (``[guidance.safety_filter] method``):

``"pyrvo"``
    RVO2's ORCA (van den Berg, Guy, Lin and Manocha 2011) as the ``pyrvo``
    package runs it (the ``baselines`` extra): every vessel an agent of
    radius ``R / 2`` (two touch at the separation ``R``) whose preferred
    velocity is its fused plan, with the filter's horizons, its speed bound
    and its neighbour count; each fixed circle the regular 16-gon whose
    sides touch it (RVO2 takes polygons); each moving circle (a ship) an
    agent at its centre and velocity, of radius ``r_s - R / 2`` so that a
    vessel keeps its safe distance ``r_s``, each vessel's neighbour range
    widened to reach it (``r_s + tau (v_max + |v_s|)``: RVO2 ranges centres,
    and a 40 m domain would be inside before a 15 m range saw it); the
    agents' one horizon ``tau`` serves against ships too. RVO2 makes every agent take half
    of each avoidance, a ship included, which does not give way: that is
    the method as published, not a flaw of the comparison.
``"cbf-qp"``
    the safety barrier certificate of Wang, Ames and Egerstedt, "Safety
    barrier certificates for collisions-free multirobot systems" (IEEE T-RO
    2017), as the Robotarium's ``rps`` applies it to single integrators
    (``create_single_integrator_barrier_certificate``): one quadratic program
    for the whole fleet each plan, ``min sum |u_i - u_des,i|^2`` subject to
    ``dh/dt >= -gamma h`` for every pair (``h = |p_i - p_j|^2 - R^2``), every
    fixed circle (``h = |p_i - c|^2 - (r + margin)^2``) and every moving circle
    (``h = |p_i - c|^2 - r_s^2``, the circle's velocity in ``dh/dt``). Two
    departures from ``rps``: the class-K function is linear, ``gamma h``,
    where ``rps`` takes ``gamma h^3`` for its 0.17 m robots (in metres of a
    boat's scale ``h^3`` makes the constraint act only at contact); and the
    speed bound ``|u_i| <= v_max`` is in the program as a second-order cone,
    where ``rps`` scales the inputs before it. Solved by Clarabel (an
    interior-point solver for cone programs, from PyPI). For a vessel that
    sails its velocity over the step ``dt``, ``h`` after the step is
    ``h + dt dh/dt + dt^2 |w|^2 >= (1 - gamma dt) h``, so any ``gamma <=
    1 / dt`` keeps every pair and circle outside its set from step to step
    while every program is feasible; the default is ``1 / (2 dt)``.

Both run on the kinematic model only, in the Python loop of
:func:`musv.sim.baseline.simulate_baseline`; neither is in the engine (so
:meth:`musv.guidance.Guidance.step` does not run them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from musv.exceptions import MusvError
from musv.geometry import FloatArray
from musv.safety import Status

#: Sides of the polygon RVO2 is given for a circle (its sides touch the circle).
POLYGON_SIDES = 16


class BaselineUnavailable(MusvError, RuntimeError):
    """A comparison method's package is not installed (``pip install 'musv[baselines]'``)."""


@dataclass(frozen=True)
class BaselineParameters:
    """What a comparison filter takes, as ``[guidance.safety_filter]`` gives it.

    Attributes:
        separation: ``R`` [m] between vessels' centres.
        dt: [s] the plan's step.
        tau: [s] ORCA's horizon between vessels.
        tau_obstacle: [s] ORCA's horizon against obstacles.
        max_neighbours: ORCA's neighbour count.
        obstacle_margin: [m] added to every fixed circle's radius.
        barrier_gain: [1/s] the CBF's ``gamma``.
    """

    separation: float
    dt: float
    tau: float = 5.0
    tau_obstacle: float = 5.0
    max_neighbours: int = 16
    obstacle_margin: float = 0.0
    barrier_gain: float = 0.5


class PyrvoFilter:
    """ORCA as ``pyrvo`` (RVO2) runs it, filtering one fleet's plans step after step."""

    def __init__(self, params: BaselineParameters, v_max: FloatArray, fixed: FloatArray,
                 n_moving: int) -> None:
        """An RVO2 simulator for ``len(v_max)`` vessels, the fixed circles and ``n_moving`` ships.

        Args:
            params: the filter's settings.
            v_max: (N,) [m/s] each vessel's speed bound.
            fixed: (F, 3) fixed circles ``(cx, cy, r)`` [m].
            n_moving: how many moving circles (ships) the runs have.
        """
        try:
            import pyrvo
        except ImportError:
            raise BaselineUnavailable('method = "pyrvo" needs the pyrvo package: '
                                      "pip install 'musv[baselines]'") from None
        self.params = params
        self.n = len(v_max)
        self.v_max = np.asarray(v_max, dtype=float)
        reach = params.separation + 2.0 * params.tau * float(np.max(v_max, initial=0.0))
        sim = pyrvo.RVOSimulator(params.dt, reach, params.max_neighbours, params.tau, params.tau_obstacle,
                                 0.5 * params.separation, float(np.max(v_max, initial=0.0)))
        for i in range(self.n):
            sim.add_agent((0.0, 0.0))
            sim.set_agent_max_speed(i, float(v_max[i]))
        for _ in range(n_moving):
            k = sim.add_agent((1.0e9, 1.0e9))
            sim.set_agent_max_speed(k, 1.0e3)
        angles = 2.0 * np.pi * np.arange(POLYGON_SIDES) / POLYGON_SIDES  # counter-clockwise
        for cx, cy, r in np.asarray(fixed, dtype=float).reshape(-1, 3):
            outer = (r + params.obstacle_margin) / math.cos(math.pi / POLYGON_SIDES)
            sim.add_obstacle([(float(cx + outer * math.cos(a)), float(cy + outer * math.sin(a)))
                              for a in angles])
        if len(fixed):
            sim.process_obstacles()
        self._sim = sim

    def __call__(self, positions: FloatArray, current: FloatArray, desired: FloatArray,
                 moving: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """The filtered velocities (N, 2) and each vessel's status (all ``FEASIBLE``: RVO2 says no more).

        Args:
            positions: (N, 2) [m].
            current: (N, 2) [m/s] the velocities the vessels sail now.
            desired: (N, 2) [m/s] the fused plans.
            moving: (S, 5) the ships now ``(cx, cy, safe distance, vx, vy)``.
        """
        sim, n, half = self._sim, self.n, 0.5 * self.params.separation
        ships = np.asarray(moving, dtype=float).reshape(-1, 5)
        # RVO2 looks for neighbours within a range of centres: wide enough for each ship's
        # domain, as musv's filter reaches a ship (its safe distance and the horizon's travel).
        reach = self.params.separation + 2.0 * self.params.tau * self.v_max
        for _, _, safe, vx, vy in ships:
            reach = np.maximum(reach, safe + self.params.tau * (self.v_max + math.hypot(vx, vy)))
        for i in range(n):
            sim.set_agent_neighbor_dist(i, float(reach[i]))
            sim.set_agent_position(i, (float(positions[i, 0]), float(positions[i, 1])))
            sim.set_agent_velocity(i, (float(current[i, 0]), float(current[i, 1])))
            sim.set_agent_pref_velocity(i, (float(desired[i, 0]), float(desired[i, 1])))
        for s, (cx, cy, safe, vx, vy) in enumerate(ships):
            k = n + s
            sim.set_agent_position(k, (float(cx), float(cy)))
            sim.set_agent_velocity(k, (float(vx), float(vy)))
            sim.set_agent_pref_velocity(k, (float(vx), float(vy)))
            sim.set_agent_radius(k, max(float(safe) - half, 1e-3))
        sim.do_step()
        out = np.array([sim.get_agent_velocity(i).to_tuple() for i in range(n)], dtype=float).reshape(n, 2)
        # RVO2 computes in float (32 bits): its speeds exceed the bound by up to ~1e-7 relative.
        return within(out, self.v_max), np.full(n, Status.FEASIBLE, dtype=np.int8)


class CbfQpFilter:
    """The fleet's barrier-certificate program, solved by Clarabel once a plan."""

    def __init__(self, params: BaselineParameters, v_max: FloatArray, fixed: FloatArray) -> None:
        """The program's fixed parts for ``len(v_max)`` vessels and the fixed circles ``(cx, cy, r)``."""
        try:
            import clarabel
            from scipy import sparse
        except ImportError:
            raise BaselineUnavailable('method = "cbf-qp" needs the clarabel package: '
                                      "pip install 'musv[baselines]'") from None
        self._clarabel, self._sparse = clarabel, sparse
        self.params = params
        self.v_max = np.asarray(v_max, dtype=float)
        self.fixed = np.asarray(fixed, dtype=float).reshape(-1, 3)
        n = len(self.v_max)
        self.n = n
        # The speed cones: (v_max_i, u_i) in the second-order cone, s = b - A u.
        rows, cols = [], []
        for i in range(n):
            rows += [3 * i + 1, 3 * i + 2]
            cols += [2 * i, 2 * i + 1]
        self._cone_a = sparse.csc_matrix((-np.ones(2 * n), (rows, cols)), shape=(3 * n, 2 * n))
        self._cone_b = np.zeros(3 * n)
        self._cone_b[0::3] = self.v_max
        self._p = sparse.csc_matrix(2.0 * sparse.identity(2 * n, format="csc"))
        self._settings = clarabel.DefaultSettings()
        self._settings.verbose = False

    def rows(self, positions: FloatArray, moving: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The barrier rows ``A u <= b`` of this instant: pairs, fixed circles, moving circles.

        A pair's row is ``-2 e . u_i + 2 e . u_j <= gamma h`` (``e = p_i - p_j``);
        a circle's, for each vessel, ``-2 e . u_i <= gamma h - 2 e . v_c``
        (``e = p_i - c``, ``v_c`` zero for a fixed one).
        """
        p, n, gamma = np.asarray(positions, dtype=float), self.n, self.params.barrier_gain
        i, j = np.triu_indices(n, 1)  # every pair once, i < j, in the order of i then j
        e = p[i] - p[j]
        pairs = np.zeros((len(i), 2 * n))
        r = np.arange(len(i))
        pairs[r, 2 * i], pairs[r, 2 * i + 1] = -2.0 * e[:, 0], -2.0 * e[:, 1]
        pairs[r, 2 * j], pairs[r, 2 * j + 1] = 2.0 * e[:, 0], 2.0 * e[:, 1]
        b_pairs = gamma * (np.sum(e * e, axis=1) - self.params.separation ** 2)
        # The fixed circles (radius and margin, at rest) and then the moving ones (their safe distance).
        fixed = self.fixed
        at_rest = np.column_stack([fixed[:, :2], fixed[:, 2] + self.params.obstacle_margin,
                                   np.zeros((len(fixed), 2))])
        circles = np.concatenate([at_rest, np.asarray(moving, dtype=float).reshape(-1, 5)])
        e = (p[None, :, :] - circles[:, None, :2]).reshape(-1, 2)  # circle by circle, vessel by vessel
        vessel = np.tile(np.arange(n), len(circles))
        around = np.zeros((len(e), 2 * n))
        r = np.arange(len(e))
        around[r, 2 * vessel], around[r, 2 * vessel + 1] = -2.0 * e[:, 0], -2.0 * e[:, 1]
        radius, velocity = np.repeat(circles[:, 2], n), np.repeat(circles[:, 3:], n, axis=0)
        # dh/dt = 2 e . (u_i - v_c) >= -gamma h
        b_around = gamma * (np.sum(e * e, axis=1) - radius * radius) - 2.0 * np.sum(e * velocity, axis=1)
        return np.concatenate([pairs, around]), np.concatenate([b_pairs, b_around])

    def __call__(self, positions: FloatArray, current: FloatArray, desired: FloatArray,
                 moving: FloatArray) -> tuple[FloatArray, np.ndarray]:
        """The filtered velocities (N, 2) and each vessel's status.

        ``INFEASIBLE_SAFEST`` for every vessel when the program with the speed
        bounds has no solution (some pair or circle already inside its set):
        the program is solved again without them and each velocity cut to
        its bound, or, failing that, the vessels stop.
        """
        del current  # the barrier conditions read positions only
        a, b = self.rows(positions, moving)
        q = -2.0 * np.asarray(desired, dtype=float).reshape(-1)
        u, solved = self._solve(a, b, q, cones=True)
        if solved:
            # The interior point keeps the cones to about 1e-9 relative: onto the disc exactly.
            return within(u.reshape(self.n, 2), self.v_max), np.full(self.n, Status.FEASIBLE, dtype=np.int8)
        u, solved = self._solve(a, b, q, cones=False)
        u = u.reshape(self.n, 2) if solved else np.zeros((self.n, 2))
        return within(u, self.v_max), np.full(self.n, Status.INFEASIBLE_SAFEST, dtype=np.int8)

    def _solve(self, a: FloatArray, b: FloatArray, q: FloatArray, *, cones: bool) -> tuple[FloatArray, bool]:
        clarabel, sparse = self._clarabel, self._sparse
        cone_list: list[Any] = [clarabel.NonnegativeConeT(len(b))] if len(b) else []
        blocks = [sparse.csc_matrix(a)] if len(b) else []
        rhs = [b] if len(b) else []
        if cones:
            cone_list += [clarabel.SecondOrderConeT(3) for _ in range(self.n)]
            blocks.append(self._cone_a)
            rhs.append(self._cone_b)
        if not blocks:
            return -0.5 * q, True
        a_all = sparse.csc_matrix(sparse.vstack(blocks))
        solver = clarabel.DefaultSolver(self._p, q, a_all, np.concatenate(rhs), cone_list, self._settings)
        solution = solver.solve()
        ok = solution.status in (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved)
        return np.asarray(solution.x, dtype=float), ok


def within(velocity: FloatArray, v_max: FloatArray) -> FloatArray:
    """``velocity`` (N, 2) with every speed above its ``v_max`` (N,) cut to it, along its direction."""
    speed = np.linalg.norm(velocity, axis=1)
    scale = np.where(speed > v_max, v_max / np.where(speed > 0.0, speed, 1.0), 1.0)
    return velocity * scale[:, None]
