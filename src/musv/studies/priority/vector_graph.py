"""The paper's vector-graph priority method (II.B, Figs. 2-3), computed at sampled states.

Two fusions are compared for every priority order, from the *same* fleet state
and guidance memory (sampled along a reference run of the scenario's own order):

``"vector_graph"`` (the paper's construction, Figs. 2-3)
    Each behaviour is seen only through its velocity vector ``v_k``; a lower
    behaviour is projected into the null space of the *vectors* above it,
    ``N(v) = I - v v^T / |v|^2`` (the line normal to ``v``), down the stack as
    in eq. 4: ``v = v_1 + N(v_1) (v_2 + N(v_2) (v_3 + ...))``. This is what the
    figures draw: in Fig. 2 the target-reaching velocity is projected normal to
    the formation velocity, in Fig. 3 the other way round. No speed bound.
``"engine"``
    What the vessel is actually told: :meth:`musv.guidance.Guidance.step` with
    the order, i.e. eq. 4 with the tasks' own Jacobians and, under ANSB, the
    top-down speed bound.

For the rank-1 tasks (target reaching, collision avoidance) the Jacobian is a
unit row along the task's own velocity, so both fusions project identically.
They differ for cooperative formation: its task ``sigma_f = p_i - c`` has
``J_f = I`` (rank 2, ``docs/theory.md``), so in the engine nothing passes below
it, while the vector graph leaves the direction normal to ``v_f`` free. Hence
the engine's "formation above target reaching" plan points straight at the
desired formation point but never toward the target; the whole-run analysis
(:mod:`musv.studies.priority.analysis`) shows what that order does over a mission.

Angles are unsigned, in degrees, in ``[0, 180]``; NaN where the fused velocity
or the distance to the point is zero (no direction).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from musv.fleet import FleetState
from musv.geometry import TINY, FloatArray
from musv.guidance import Guidance, GuidanceMemory, GuidanceOutput
from musv.log import SimLog
from musv.nsb import FusionResult, fuse
from musv.scenario import Scenario
from musv.studies.priority.orders import Candidate
from musv.tasks import formation_centre

#: The two fusions compared at each sampled state (see the module docstring).
FUSIONS = ("vector_graph", "engine")


def angle_deg(a: FloatArray, b: FloatArray) -> FloatArray:
    """Unsigned angle between vectors ``a`` and ``b`` (..., 2), in degrees.

    Returns:
        (...) [deg] in ``[0, 180]``; NaN where either vector is shorter than
        :data:`musv.geometry.TINY` (no direction).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = np.sum(a * b, axis=-1)
    ok = (np.hypot(a[..., 0], a[..., 1]) > TINY) & (np.hypot(b[..., 0], b[..., 1]) > TINY)
    # atan2(|a x b|, a . b) is accurate at 0 and 180 degrees, where acos is not.
    return np.where(ok, np.degrees(np.arctan2(np.abs(cross), dot)), np.nan)


def vector_graph_fusion(task_velocity: FloatArray, active: np.ndarray) -> FusionResult:
    """Fuse levels as the paper's vector graphs do: null space of each higher *velocity*.

    Each level's Jacobian is replaced by the unit row of its own velocity,
    ``J_k = v_k^T / |v_k|``, so ``N_k = I - J_k^+ J_k`` is the line normal to
    ``v_k`` (Figs. 2-3); a level without a velocity (inactive, or met)
    constrains nothing (``J_k = 0``, ``N_k = I``). The levels are then fused
    by eq. 4 down the stack (:func:`musv.nsb.fuse`, ``"successive"``).

    Args:
        task_velocity: (N, L, 2) [m/s] each level's own velocity (eq. 8),
            highest priority first.
        active: (N, L) bool, which levels act.

    Returns:
        The contributions (N, L, 2) [m/s] and the fused velocity (N, 2) [m/s], unbounded.
    """
    v = np.asarray(task_velocity, dtype=float)
    speed = np.hypot(v[..., 0], v[..., 1])
    has_direction = np.asarray(active, dtype=bool) & (speed > TINY)
    safe = np.where(has_direction, speed, 1.0)
    rows = np.where(has_direction[..., None], v / safe[..., None], 0.0)
    jacobians = [rows[:, k, None, :] for k in range(v.shape[1])]
    velocities = [v[:, k] for k in range(v.shape[1])]
    return fuse(jacobians, velocities, "successive")


@dataclass(frozen=True)
class InstantFusion:
    """One priority order fused at one sampled state, for every vessel.

    Per-behaviour arrays sum the behaviour's instances (collision avoidance
    has one level per obstacle and per other vessel; see ``docs/theory.md``).

    Attributes:
        candidate: the order (or the weighted-sum baseline).
        fusion: ``"vector_graph"`` or ``"engine"`` (module docstring).
        sample: index of the state in the reference run's log.
        time_s: [s] time of that state.
        kinds: the behaviours, in ``candidate.order``.
        positions: (N, 2) [m] the vessels.
        formation_points: (N, 2) [m] desired formation points ``x_f = c + delta_f,d`` (eq. 17).
        goals: (N, 2) [m] target-reaching goals (each vessel's slot at the target, or at
            the end of the leg being sailed on a multi-leg mission).
        own: (N, k, 2) [m/s] each behaviour's own velocity (eq. 8).
        contribution: (N, k, 2) [m/s] what it adds after projection into the
            null space above it (and, for ``"engine"``, after the speed bound).
        active: (N, k) bool, whether any of the behaviour's levels acts.
        fused: (N, 2) [m/s] the fused velocity (the sum of the contributions).
        bound_applied: (N,) bool, whether the speed bound scaled a contribution
            (always False for ``"vector_graph"``).
    """

    candidate: Candidate
    fusion: str
    sample: int
    time_s: float
    kinds: tuple[str, ...]
    positions: FloatArray
    formation_points: FloatArray
    goals: FloatArray
    own: FloatArray
    contribution: FloatArray
    active: np.ndarray
    fused: FloatArray
    bound_applied: np.ndarray

    @property
    def speed_mps(self) -> FloatArray:
        """(N,) [m/s] fused speed."""
        return np.hypot(self.fused[:, 0], self.fused[:, 1])

    @property
    def angle_to_formation_point_deg(self) -> FloatArray:
        """(N,) [deg] between the fused velocity and the direction to the desired formation point."""
        return angle_deg(self.fused, self.formation_points - self.positions)

    @property
    def angle_to_goal_deg(self) -> FloatArray:
        """(N,) [deg] between the fused velocity and the direction to the vessel's goal."""
        return angle_deg(self.fused, self.goals - self.positions)


def level_kinds(guidance: Guidance) -> tuple[str, ...]:
    """The behaviour kind of each stack level (a task with K instances fills K levels)."""
    return tuple(task.kind for task in guidance.tasks for _ in range(task.n_instances))


def _per_behaviour(values: FloatArray, levels: tuple[str, ...], kinds: tuple[str, ...]) -> FloatArray:
    """Sum (N, L, ...) level values into (N, k, ...) behaviour values."""
    return np.stack([values[:, [lv == kind for lv in levels]].sum(axis=1) for kind in kinds], axis=1)


def order_memory(memory: GuidanceMemory, reference: Sequence[str],
                 order: Sequence[str]) -> GuidanceMemory:
    """The reference run's memory for another order of the same behaviours.

    The memory holds the avoidance onset errors (eq. 13's ``d - D_a0``), keyed
    by obstacle and by vessel, the last heading command and the mission leg;
    none depends on where avoidance sits in the stack, so it carries over
    whole. (A set-based avoidance also keeps the free plan, which the order
    of the other levels shapes: it carries over as the reference run's, one
    step's approximation.) ``reference`` and ``order`` must name the same behaviours.
    """
    if sorted(reference) != sorted(order):
        raise ValueError(f"orders {tuple(reference)} and {tuple(order)} name different behaviours")
    return memory


def sample_indices(log: SimLog, n_samples: int, every: int = 1) -> tuple[int, ...]:
    """Evenly spaced states of ``log`` (always the first), on guidance steps.

    Args:
        log: the reference run.
        n_samples: how many states (at least 1).
        every: the guidance plans every this many steps (``simulation.guidance_every``).
    """
    last = (log.n_steps - 1) // every * every
    raw = np.round(np.linspace(0, last, max(1, n_samples))).astype(int) // every * every
    return tuple(int(k) for k in np.unique(raw))


def replay(scenario: Scenario, log: SimLog,
           indices: Sequence[int]) -> dict[int, tuple[FleetState, GuidanceMemory]]:
    """The fleet state and guidance memory of the reference run at ``indices``.

    The log holds the states the guidance saw (positions, headings and speeds
    measured at each sample) but not its memory; :meth:`Guidance.step` is pure,
    so stepping it along the logged states rebuilds the memory exactly. Each
    replayed plan is checked against the logged one.

    Args:
        scenario: the reference run's scenario (its own priority order).
        log: that run's log.
        indices: samples wanted, on guidance steps.

    Returns:
        ``{index: (fleet state, memory before the step at that index)}``.
    """
    guidance = Guidance.from_scenario(scenario)
    every = scenario.simulation.guidance_every
    wanted = set(indices)
    out: dict[int, tuple[FleetState, GuidanceMemory]] = {}
    memory: GuidanceMemory | None = None
    for k in range(max(wanted) + 1):
        if k % every:
            continue
        fleet = FleetState(log.positions[k], log.actual_heading[k], log.actual_speed[k],
                           time=float(log.time[k]))
        if memory is None:
            memory = guidance.initial_memory(fleet)
        if k in wanted:
            out[k] = (fleet, memory)
        plan, memory = guidance.step(fleet, memory)
        if not np.allclose(plan.velocity, log.velocity[k], rtol=0.0, atol=1e-9):
            raise RuntimeError(f"replaying the reference run diverged from its log at sample {k}")
    return out


def fuse_at(scenario: Scenario, candidate: Candidate, fleet: FleetState, memory: GuidanceMemory,
            sample: int) -> tuple[InstantFusion, ...]:
    """Fuse the behaviours in ``candidate``'s order at one state, both ways.

    Args:
        scenario: the scenario (any order; its priority is replaced).
        candidate: the order (or the baseline: only its ``"engine"`` fusion is returned).
        fleet: the state, from the reference run.
        memory: the reference run's memory at that state (its own task order).
        sample: the state's index in the reference log.

    Returns:
        ``(vector_graph, engine)`` for an order; ``(engine,)`` for the baseline.
    """
    ref_kinds = scenario.guidance.priority
    s = replace(scenario, guidance=replace(scenario.guidance, priority=candidate.order,
                                           projection=candidate.projection))
    guidance = Guidance.from_scenario(s)
    out: GuidanceOutput
    out, _ = guidance.step(fleet, order_memory(memory, ref_kinds, candidate.order), levels=True)
    levels = level_kinds(guidance)
    kinds = candidate.order
    # On a multi-leg mission the formation and the goals are those of the leg being sailed.
    leg = getattr(memory, "leg", 0)
    here = scenario.leg_scenario(leg) if hasattr(scenario, "leg_scenario") else scenario
    common = {
        "candidate": candidate, "sample": int(sample), "time_s": float(fleet.time), "kinds": kinds,
        "positions": fleet.positions,
        "formation_points": formation_centre(fleet.positions) + here.slot_offsets(),
        "goals": here.goals(),
        "own": _per_behaviour(out.task_velocity, levels, kinds),
        "active": _per_behaviour(out.active.astype(int), levels, kinds) > 0,
    }
    engine = InstantFusion(fusion="engine", contribution=_per_behaviour(out.contribution, levels, kinds),
                           fused=out.velocity, bound_applied=np.any(out.scale < 1.0, axis=1),
                           **common)
    if candidate.baseline:
        return (engine,)
    graph = vector_graph_fusion(out.task_velocity, out.active)
    vg = InstantFusion(fusion="vector_graph",
                       contribution=_per_behaviour(graph.contributions, levels, kinds),
                       fused=graph.velocity, bound_applied=np.zeros(fleet.n_vessels, dtype=bool),
                       **common)
    return (vg, engine)


def instantaneous(scenario: Scenario, log: SimLog, cands: Sequence[Candidate],
                  n_samples: int) -> tuple[InstantFusion, ...]:
    """Every candidate fused at states sampled along the reference run.

    Args:
        scenario: the reference scenario (its own order), as simulated into ``log``.
        log: the reference run.
        cands: the orders (and baseline) to compare.
        n_samples: number of evenly spaced states, the first at the start.

    Returns:
        For each sample (in time order), each candidate (in the given order),
        its fusions (``"vector_graph"`` then ``"engine"``).
    """
    indices = sample_indices(log, n_samples, scenario.simulation.guidance_every)
    states = replay(scenario, log, indices)
    return tuple(f for k in indices for c in cands for f in fuse_at(scenario, c, *states[k], k))
