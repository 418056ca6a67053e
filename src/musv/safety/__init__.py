"""A safety filter after the fusion: the least change to each vessel's velocity that keeps it safe.

Each vessel's fused (desired) velocity is replaced by the velocity nearest it
that satisfies ORCA's half-planes against every vessel within range and every
circular obstacle within reach (fixed, or moving at a constant velocity: a
ship), and ``|v| <= v_max``: a 2-D quadratic program solved exactly in
compiled code (:mod:`musv.safety.orca`). When the half-planes leave no
velocity, the vessel takes the safest one and its status says so. What this
guarantees, and under which assumptions, is ``docs/safety.md``.

The engine runs it after the fusion (``[guidance.safety_filter]``);
:func:`filter_velocities` filters a fleet's arrays outside it; the compiled
per-vessel kernel (:func:`musv.safety.orca.filter_vessel`) takes any
neighbour lists.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from musv.geometry import FloatArray
from musv.safety.orca import Status, filter_fleet, filter_listed


@dataclass(frozen=True)
class FilterParameters:
    """The safety filter's parameters.

    Attributes:
        separation: ``R`` [m]: the distance two vessels keep, centre to centre
            (the sum of their radii).
        dt: the step [s]: each filtered velocity is held for ``dt``.
        tau: the time horizon [s] of vessel-vessel half-planes (``>= dt``):
            a pair is kept apart for ``tau`` at the current velocities.
        tau_obstacle: the time horizon [s] against fixed obstacles (``>= dt``).
        tau_ship: the time horizon [s] against moving circles (ships, ``>= dt``):
            long, so that a vessel gives way to a fast ship while it still can.
        colregs: give way to a moving circle met head-on or crossing to
            starboard (COLREG rules 14 and 15): beyond its velocity
            obstacle's starboard leg (:func:`musv.safety.orca.starboard_line`).
        neighbour_range: [m]: the vessels each one avoids are those nearer
            than this. The guarantee needs at least ``separation + dt (v_i + v_j)``
            for every pair; RVO2's usual ``separation + 2 tau v_max`` reacts earlier.
        max_neighbours: at most this many (the nearest) are avoided.
        obstacle_margin: [m] added to every obstacle's radius (the vessel's own
            radius: an obstacle's centre is kept ``r + margin`` away).
    """

    separation: float
    dt: float
    tau: float = 5.0
    tau_obstacle: float = 5.0
    tau_ship: float = 60.0
    colregs: bool = True
    neighbour_range: float = 30.0
    max_neighbours: int = 16
    obstacle_margin: float = 0.0

    def __post_init__(self) -> None:
        """Check the values (a horizon shorter than the step voids the guarantee)."""
        if not self.separation > 0.0:
            raise ValueError(f"separation must be > 0 m, got {self.separation}")
        if not self.dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {self.dt}")
        for name in ("tau", "tau_obstacle", "tau_ship"):
            if not getattr(self, name) >= self.dt:
                raise ValueError(f"{name} must be at least the step dt = {self.dt} s, "
                                 f"got {getattr(self, name)}")
        if not self.neighbour_range >= 0.0 or self.max_neighbours < 0 or not self.obstacle_margin >= 0.0:
            raise ValueError("neighbour_range, max_neighbours and obstacle_margin must be >= 0")


def filter_velocities(positions: ArrayLike, velocities: ArrayLike, desired: ArrayLike, v_max: ArrayLike,
                      parameters: FilterParameters, obstacles: ArrayLike | None = None,
                      reciprocal: ArrayLike | None = None, neighbours: ArrayLike | None = None,
                      counts: ArrayLike | None = None) -> tuple[FloatArray, NDArray[np.int64]]:
    """Filter a fleet's desired velocities for one step.

    Args:
        positions: (N, 2) [m].
        velocities: (N, 2) [m/s], the current velocities (ORCA's "optimal"
            velocities: every vessel must see the same ones).
        desired: (N, 2) [m/s], the fused velocities to change least.
        v_max: (N,) [m/s] (or a scalar).
        parameters: :class:`FilterParameters`.
        obstacles: (M, 3) fixed circles ``(cx, cy, r)`` [m], or (M, 5) circles
            ``(cx, cy, r, vx, vy)`` [m, m/s], each moving at its velocity
            (a ship that keeps it; zero: fixed); none by default.
        reciprocal: (N,) bool, whether each vessel runs the filter (default
            all). One that does not (a ship) is avoided with share 1 and
            returned unchanged, :attr:`Status.PASSED`.
        neighbours: (N, K) int, each vessel's neighbours (the first
            ``counts[i]`` of row ``i``), e.g. from a grid; by default every
            vessel within ``neighbour_range``, the ``max_neighbours``
            nearest, by brute force (``O(N^2)``).
        counts: (N,) int (default: every row full).

    Returns:
        ``(filtered, status)``: (N, 2) [m/s] and (N,) :class:`Status` codes.
    """
    pos = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 2)
    n = pos.shape[0]
    vel = np.ascontiguousarray(velocities, dtype=np.float64).reshape(n, 2)
    want = np.ascontiguousarray(desired, dtype=np.float64).reshape(n, 2)
    vmax = np.ascontiguousarray(np.broadcast_to(np.asarray(v_max, dtype=np.float64), (n,)))
    if np.any(vmax < 0.0):
        raise ValueError("v_max must be >= 0")
    obs = np.zeros((0, 5))
    if obstacles is not None:
        given = np.asarray(obstacles, dtype=np.float64)
        if given.ndim != 2 or given.shape[1] not in (3, 5):
            raise ValueError(f"obstacles must be (M, 3) or (M, 5), got shape {given.shape}")
        obs = np.zeros((given.shape[0], 5))
        obs[:, :given.shape[1]] = given
    rec = (np.ones(n, dtype=np.bool_) if reciprocal is None
           else np.ascontiguousarray(reciprocal, dtype=np.bool_).reshape(n))
    p = parameters
    out = np.empty((n, 2))
    status = np.empty(n, dtype=np.int64)
    if neighbours is None:
        filter_fleet(pos, vel, want, vmax, rec, obs, p.separation, p.tau, p.tau_obstacle, p.tau_ship, p.dt,
                     p.obstacle_margin, p.colregs, p.neighbour_range, p.max_neighbours, out, status)
        return out, status
    lists = np.ascontiguousarray(neighbours, dtype=np.int64).reshape(n, -1)
    count = (np.full(n, lists.shape[1], dtype=np.int64) if counts is None
             else np.ascontiguousarray(counts, dtype=np.int64).reshape(n))
    if np.any(count > lists.shape[1]) or np.any(count < 0):
        raise ValueError("counts must be between 0 and the neighbour lists' width")
    used = lists[np.arange(lists.shape[1]) < count[:, None]]
    if used.size and (used.min() < 0 or used.max() >= n):
        raise ValueError("neighbours must be vessel numbers 0 .. N - 1")
    lines = np.empty((obs.shape[0] + lists.shape[1], 4))
    filter_listed(pos, vel, want, vmax, rec, lists, count, obs, p.separation, p.tau, p.tau_obstacle,
                  p.tau_ship, p.dt, p.obstacle_margin, p.colregs, lines, np.empty_like(lines), out, status)
    return out, status


__all__ = ["FilterParameters", "Status", "filter_velocities"]
