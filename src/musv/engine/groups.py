"""The engine's data, in named groups: what travels together is one argument.

Each group is a :class:`typing.NamedTuple` of arrays, which Numba passes to
compiled code as one value and whose fields compiled code reads by name, so
that no two arrays of one type can be swapped by position. Shapes are for a
batch of B fleets of N vessels with M obstacles.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np


class World(NamedTuple):
    """The fleets and the obstacles at this instant (what changes from step to step).

    Attributes:
        pos: (B, N, 2) [m] positions, NED-like frame (x forward, y starboard).
        head: (B, N) [rad] headings; spd: (B, N) [m/s] speeds (they feed the
            moving-vessel compensation of collision avoidance).
        shapes: (M,) obstacle shape codes (:mod:`musv.obstacles`).
        circles: (B, M, 4) [m] ``(cx, cy, radius, safe distance)`` now.
        obs_vel: (B, M, 2) [m/s] obstacle velocities now.
        poly: (B, V, 2) [m] polygon outlines; poly_index: (M + 1,) obstacle
            ``k``'s vertices are ``poly[:, poly_index[k]:poly_index[k + 1]]``.
    """

    pos: np.ndarray
    head: np.ndarray
    spd: np.ndarray
    shapes: np.ndarray
    circles: np.ndarray
    obs_vel: np.ndarray
    poly: np.ndarray
    poly_index: np.ndarray


class Grid(NamedTuple):
    """Each fleet's neighbour grid (:mod:`musv.neighbours`) and its vessels' candidate obstacles.

    Attributes:
        start: (B, T + 1) where each bucket's vessels begin in ``order``.
        order: (B, N) the vessels bucket by bucket (empty for small fleets).
        frame: (B, FRAME_SIZE) the grid's frame; ``frame[b, BUILT]`` 0 without a grid.
        cand: (B, N, C) each vessel's candidate obstacles; n_cand: (B, N) how
            many (-1: check every obstacle).
        velocity: (B, N, 2) [m/s] each vessel's current velocity,
            ``spd (cos head, sin head)``, for the safety filter (:class:`Safety`;
            (B, 0, 2) with the filter off).
        circles: (B, M', 5) [m, m/s] the circles ``(cx, cy, r, vx, vy)`` the
            filter keeps out of, the first ``n_circles[b]`` of fleet ``b``'s: the
            fixed ones (zero velocity) by their radius, the moving ones (a ship)
            by their safe distance ((B, 0, 5) with the filter off).
        n_circles: (B,) how many.
    """

    start: np.ndarray
    order: np.ndarray
    frame: np.ndarray
    cand: np.ndarray
    n_cand: np.ndarray
    velocity: np.ndarray
    circles: np.ndarray
    n_circles: np.ndarray


class Memory(NamedTuple):
    """What the engine carries between steps, for B fleets of N vessels (K memory slots).

    Attributes:
        heading: (B, N) [rad] the last heading command (held when the plan is too slow).
        instance: (B, N, K) the instances acting on each vessel, behaviour by
            behaviour in its own slots (:meth:`musv.tasks.base.Task.n_slots`),
            each under the behaviour's own numbering; a behaviour's slots in
            use end at the first -1.
        onset: (B, N, K) their onset errors ``d - D_a0`` (eq. 13).
        free: (B, N, 2) [m/s] the last step's free plan, what the vessel was
            asked for by every level but the avoidance (:mod:`musv.nsb.stack`):
            a set-based avoidance lets go of an obstacle only once it points
            away from it (:mod:`musv.tasks.avoidance`); NaN before the first
            step, and always for a stack that no behaviour reads it in
            (:attr:`Stack.free_plan`).
    """

    heading: np.ndarray
    instance: np.ndarray
    onset: np.ndarray
    free: np.ndarray

    @classmethod
    def initial(cls, batch: Any, headings: np.ndarray) -> Memory:
        """Nothing active yet; headings as the fleets' own (B, N) [rad].

        Shaped for ``batch`` (a :class:`musv.engine.batch.Batch`): every
        slot's instance -1 and its onset NaN.
        """
        b, n, k = batch.n_batch, batch.n_vessels, batch.slots
        return cls(heading=np.array(np.broadcast_to(headings, (b, n)), dtype=float),
                   instance=np.full((b, n, k), -1, dtype=np.int64), onset=np.full((b, n, k), np.nan),
                   free=np.full((b, n, 2), np.nan))

    def tidy(self, ranges: Sequence[tuple[int, int]] | None = None) -> Memory:
        """A copy with the unused slots cleared (-1, NaN): for reading and comparing.

        Args:
            ranges: each behaviour's slots ``(first, end)``
                (:attr:`musv.engine.batch.Batch.slot_ranges`); by default all
                K slots are one behaviour's.
        """
        used = np.zeros(self.instance.shape, dtype=bool)
        for first, end in ranges or ((0, self.instance.shape[-1]),):
            used[..., first:end] = np.cumprod(self.instance[..., first:end] >= 0, axis=-1) > 0
        return Memory(heading=self.heading.copy(), instance=np.where(used, self.instance, -1),
                      onset=np.where(used, self.onset, np.nan), free=self.free.copy())


class Output(NamedTuple):
    """One step's plan (B fleets, N vessels).

    Attributes:
        velocity: (B, N, 2) [m/s] planned (fused, bounded) velocity.
        heading: (B, N) [rad] expected heading, eq. 7.
        speed: (B, N) [m/s] ``|velocity|``.
        unbounded: (B, N, 2) [m/s] the fused velocity before the speed bound.
        left_out: (B, N) instances left out for want of slots.
        formation: (B, N, 2) [m] each vessel's formation slot (its desired
            offset from the fleet's centre) this step, where a behaviour sets it
            (the barycentre's frame turns on a path); NaN where none does.
            (B, 0, 2) where nobody reads it (one fleet's step from Python).
        filter_status: (B, N) int8, what the safety filter did to each plan
            (:class:`musv.safety.Status`: FEASIBLE, INFEASIBLE_SAFEST; PASSED,
            2, where it did not run, as with the filter off).
    """

    velocity: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    unbounded: np.ndarray
    left_out: np.ndarray
    formation: np.ndarray
    filter_status: np.ndarray


class Diagnostics(NamedTuple):
    """Every dense level of every vessel (L levels; L = 0: none asked for).

    Attributes:
        task: (B, N, L, 2) [m/s] each level's own velocity (eq. 8).
        contrib: (B, N, L, 2) [m/s] what it adds to the plan.
        active: (B, N, L) whether it acts.
        scale: (B, N, L) its speed-bound factor.
    """

    task: np.ndarray
    contrib: np.ndarray
    active: np.ndarray
    scale: np.ndarray


class Safety(NamedTuple):
    """The safety filter after the fusion (:mod:`musv.safety`), as the engine runs it.

    Off (``enabled`` False), the planner never reads the rest.

    Attributes:
        enabled: filter every vessel's plan.
        separation: ``R`` [m], the distance two vessels keep centre to centre.
        tau: [s] the vessels' time horizon; tau_obstacle: [s] the fixed
            circles'; tau_ship: [s] the moving circles' (ships').
        colregs: give way to ships to starboard (head-on, crossing).
        dt: [s] how long each plan is held (the guarantee's step).
        obstacle_margin: [m] added to every fixed circle's radius.
        max_neighbours: K, the nearest vessels each one's program takes.
        reach: [m] ``separation + 2 tau max(v_max)``, the farthest neighbour
            range (``separation + tau (v_max_i + v_max_j)``) of any pair: the
            grid's cells cover it.
        n_lines: the lines one vessel's program may hold (obstacles and K).
        reciprocal: (B, N) bool, which vessels run the filter (every one).
    """

    enabled: bool
    separation: float
    tau: float
    tau_obstacle: float
    tau_ship: float
    colregs: bool
    dt: float
    obstacle_margin: float
    max_neighbours: int
    reach: float
    n_lines: int
    reciprocal: np.ndarray


class Stack(NamedTuple):
    """The priority stack of a batch: its behaviours and how they are fused.

    Attributes:
        behaviours: each behaviour's ``Data`` (:mod:`musv.tasks.base`), in registry order.
        order: (T,) which of ``behaviours`` each level is, highest priority first.
        dense: (T,) each level's first dense column; slot: (T,) its first memory slot.
        first_slot: (len(behaviours),) each behaviour's first memory slot (its ``prepare``'s).
        projection: the projection's code (:data:`musv.nsb.fusion.PROJECTIONS`).
        bounded: enforce the ANSB speed bound.
        hold_speed: [m/s] plans slower than this hold the last heading (eq. 7).
        max_levels: the most levels one vessel's stack can hold.
        max_neighbours: vessel instances a vessel carries at once.
        v_max: (B, N) [m/s] each vessel's speed limit.
        obstacle_margin: [m] how far past an obstacle's safe distance a
            behaviour may act (:meth:`musv.tasks.base.Task.obstacle_margin`).
        free_plan: whether a behaviour reads the free plan
            (:attr:`musv.tasks.base.Task.reads_free_plan`): only then is it
            computed and kept in the memory (else the memory's ``free`` is left as it was).
        safety: the safety filter after the fusion (:class:`Safety`).
    """

    behaviours: tuple
    order: np.ndarray
    dense: np.ndarray
    slot: np.ndarray
    first_slot: np.ndarray
    projection: int
    bounded: bool
    hold_speed: float
    max_levels: int
    max_neighbours: int
    v_max: np.ndarray
    obstacle_margin: float
    free_plan: bool
    safety: Safety


class Block(NamedTuple):
    """What a behaviour's ``level`` sees of the block of vessels being planned.

    Built by the engine for each block (:mod:`musv.nsb.stack`).

    Attributes:
        w: the block's vessels (at most BLOCK).
        state, index_rows: the block's float and integer rows (:mod:`musv.nsb.stack`).
        world, grid: as above.
        memory_in, memory_out: the slots of the last step and of this one.
        projection: the projection's code; record: whether diagnostics are kept.
        rec: the block's level records ``(columns, velocities, contributions, factors)``.
        near: the block's neighbour lists ``(numbers, distances, Jacobian rows, counts)``.
    """

    w: int
    state: np.ndarray
    index_rows: np.ndarray
    world: World
    grid: Grid
    memory_in: Memory
    memory_out: Memory
    projection: int
    record: bool
    rec: tuple
    near: tuple
