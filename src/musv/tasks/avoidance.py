"""Collision avoidance (section III.B, eqs. 12-14) and the logical-priority rule.

Task, per obstacle or other vessel: the distance to it,
``sigma_a = D_a = |p_i - p_a|`` (eq. 14), desired value the safe distance
``d``; Jacobian ``J_a = (p_i - p_a)^T / D_a``. Eq. 8 gives eq. 12,
``v_a = lambda_a (d - D_a) (p_i - p_a) / D_a``: straight away from the obstacle.
An instance is active only while ``D_a < d``; its onset error ``d - D_a0`` is
taken when it becomes active and released when it ends (the caller keeps it,
see :class:`musv.guidance.GuidanceMemory`).

Safe distances: for an obstacle of radius ``r`` and influence radius
``r_in`` (IV.A: ``r_in = 0.2 r``) ``d = r + r_in``; between vessels ``d`` is
the scenario's inter-vessel safe distance.

Other vessels move. Eq. 12 is written for a fixed obstacle: the avoiding
vessel removes only its *own* approach, so a vessel that does not avoid back
(the lower-numbered one under the logical rule) can still close in and run
into it; with the NSB gain (0.025 1/s) the escape speed is centimetres per
second. Treating the other vessel as a moving obstacle, as task-priority
control does for any time-varying task, adds the speed at which it closes in
to the escape rate: ``sigma_dot = lambda (d - D_a)`` then holds for the
distance itself. Under ANSB the total escape rate stays capped at ``v_max``.
The compensation uses the other vessel's velocity from the fleet state
(heading and speed: telemetry on a real fleet, the last plan in the
kinematic simulation) and can be switched off with
``compensate_vessel_motion = false`` for the literal eq. 12.

Stack order among simultaneous avoidances: every active instance is a level
of its own, so an obstacle and two vessels at once are all in the stack, each
acting in the null space of the ones above it, in this fixed order: the
obstacles in scenario order (a fixed obstacle is the harder constraint), then
the other vessels by ascending number (the logical rule's own ranking).

Inter-vessel rules:

``"logical"`` (the paper's, III.B and Fig. 6)
    vessel ``i`` treats only vessels with smaller numbers as obstacles; USV 1
    reacts to no vessel, so two vessels never both swerve for each other.
``"symmetric"``
    every vessel avoids every other (the baseline "without collision
    avoidance strategy" of IV.D).

Gains: NSB, a constant ``lambda_a`` (IV.A: 0.025 1/s); ANSB, eq. 13,
``lambda_a = v_max / (d - D_a0)``, so ``|v_a| = v_max`` at onset and 0 at ``d``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from musv.fleet import FleetState
from musv.geometry import FloatArray, norm, unit
from musv.tasks.base import Task
from musv.tasks.gains import GainLaw, OnsetGain, method_gain

if TYPE_CHECKING:
    from musv.scenario.schema import Scenario

INTER_VESSEL_RULES = ("logical", "symmetric")


def avoidance_mask(n_vessels: int, rule: str) -> np.ndarray:
    """(N, N) bool: ``mask[i, j]`` if vessel ``i`` treats vessel ``j`` as an obstacle."""
    i, j = np.indices((n_vessels, n_vessels))
    if rule == "logical":
        return j < i
    if rule == "symmetric":
        return j != i
    raise ValueError(f"inter-vessel rule must be one of {INTER_VESSEL_RULES}, got {rule!r}")


@dataclass(frozen=True)
class CollisionAvoidance(Task):
    """Keep each vessel outside the safe distance of obstacles and other vessels (eqs. 12-14).

    Attributes:
        obstacle_centres: (M, 2) [m].
        obstacle_safe_distances: (M,) [m] ``d = r + r_in``.
        vessel_safe_distance: [m] ``d`` between two vessels.
        mask: (N, N) which vessels each vessel avoids (:func:`avoidance_mask`).
        gain_law: constant (NSB) or :class:`OnsetGain` (ANSB).
    """

    kind = "collision_avoidance"

    @dataclass(frozen=True)
    class Params:
        """``[guidance.collision_avoidance]`` of a scenario file."""

        gain_per_s: float = 0.025
        """NSB gain ``lambda_a`` [1/s] (IV.A)."""
        vessel_safe_distance_m: float = 5.0
        """Safe distance ``d`` between two vessels [m]."""
        inter_vessel_rule: Literal["logical", "symmetric"] = "logical"
        """Which vessels each vessel avoids (III.B)."""
        compensate_vessel_motion: bool = True
        """Also move away at the speed another vessel closes in (see the module docstring)."""

    obstacle_centres: FloatArray
    obstacle_safe_distances: FloatArray
    vessel_safe_distance: float
    mask: np.ndarray
    gain_law: GainLaw
    compensate_vessel_motion: bool = True

    @classmethod
    def from_scenario(cls, scenario: Scenario, params: CollisionAvoidance.Params) -> CollisionAvoidance:
        obstacles = scenario.obstacles
        law = method_gain(scenario.guidance.method, params.gain_per_s, OnsetGain())
        return cls(
            obstacle_centres=np.array([o.centre for o in obstacles], dtype=float).reshape(-1, 2),
            obstacle_safe_distances=np.array([o.safe_distance for o in obstacles], dtype=float),
            vessel_safe_distance=params.vessel_safe_distance_m,
            mask=avoidance_mask(len(scenario.vessels), params.inter_vessel_rule),
            gain_law=law,
            compensate_vessel_motion=params.compensate_vessel_motion,
        )

    @property
    def n_obstacles(self) -> int:
        """M, the number of static obstacles."""
        return int(self.obstacle_centres.shape[0])

    @property
    def n_instances(self) -> int:
        return self.n_obstacles + int(self.mask.shape[0])

    def labels(self) -> tuple[str, ...]:
        obstacles = tuple(f"avoid_obstacle_{k + 1}" for k in range(self.n_obstacles))
        return obstacles + tuple(f"avoid_usv_{j + 1}" for j in range(self.mask.shape[0]))

    def _offsets(self, fleet: FleetState) -> FloatArray:
        """(N, K, 2) [m] ``p_i - p_a`` for every obstacle, then every vessel."""
        p = fleet.positions
        to_obstacles = p[:, None, :] - self.obstacle_centres[None, :, :]
        to_vessels = p[:, None, :] - p[None, :, :]
        return np.concatenate([to_obstacles, to_vessels], axis=1)

    def _safe_distances(self, n: int) -> FloatArray:
        """(1, K) [m] ``d`` of every instance."""
        vessels = np.full(n, self.vessel_safe_distance)
        return np.concatenate([self.obstacle_safe_distances, vessels])[None, :]

    def sigma(self, fleet: FleetState) -> FloatArray:
        # eq. 14: D_a = |p_a - p_i|
        return norm(self._offsets(fleet))[..., None]

    def jacobian(self, fleet: FleetState) -> FloatArray:
        n = fleet.n_vessels
        # Degenerate geometry needs a direction: on an obstacle's centre, push
        # along +x; two vessels on one point push apart, the higher-numbered one
        # along +x and the other along -x, so the pair separates.
        fallback = np.zeros((n, self.n_instances, 2))
        fallback[:, : self.n_obstacles, 0] = 1.0
        i, j = np.indices((n, n))
        fallback[:, self.n_obstacles :, 0] = np.where(i >= j, 1.0, -1.0)
        return unit(self._offsets(fleet), fallback)[:, :, None, :]

    def desired(self, fleet: FleetState) -> FloatArray:
        n = fleet.n_vessels
        return np.broadcast_to(self._safe_distances(n)[..., None], (n, self.n_instances, 1)).copy()

    def feedforward(self, fleet: FleetState) -> FloatArray | None:
        if not self.compensate_vessel_motion:
            return None
        # Another vessel j is a moving obstacle: D_a changes by -u . v_j on its
        # own (u the unit vector from j to i). Where j closes in (u . v_j > 0),
        # vessel i adds that closing speed to its escape; a vessel moving away
        # is not followed.
        n = fleet.n_vessels
        v_other = fleet.speeds[:, None] * np.column_stack(
            [np.cos(fleet.headings), np.sin(fleet.headings)]
        )
        u = self.jacobian(fleet)[:, self.n_obstacles :, 0, :]  # (N, N, 2)
        closing = np.maximum(np.einsum("ijk,jk->ij", u, v_other), 0.0)
        ff = np.zeros((n, self.n_instances, 1))
        ff[:, self.n_obstacles :, 0] = closing
        return ff

    def active(self, fleet: FleetState) -> np.ndarray:
        n = fleet.n_vessels
        inside = norm(self._offsets(fleet)) < self._safe_distances(n)
        allowed = np.concatenate([np.ones((n, self.n_obstacles), dtype=bool), self.mask], axis=1)
        return inside & allowed
