"""Collision avoidance (section III.B, eqs. 12-14) and the logical-priority rule.

Task, per obstacle or other vessel: the distance to it,
``sigma_a = D_a = |p_i - p_a|`` (eq. 14), desired value the safe distance
``d``; Jacobian ``J_a = (p_i - p_a)^T / D_a``. Eq. 8 gives eq. 12,
``v_a = lambda_a (d - D_a) (p_i - p_a) / D_a``: straight away from the obstacle.
An instance is active only while ``D_a < d``; its onset error ``d - D_a0`` is
taken when it becomes active and released when it ends (the caller keeps it,
see :class:`musv.guidance.GuidanceMemory`).

Safe distances: for a circular obstacle of radius ``r`` and influence radius
``r_in`` (IV.A: ``r_in = 0.2 r``) ``d = r + r_in`` from its centre; between
vessels ``d`` is the scenario's inter-vessel safe distance. A polygonal
obstacle has no centre: its task is the signed distance to its nearest
boundary point, desired value ``r_in``, Jacobian the outward normal there
(:mod:`musv.obstacles`). A moving obstacle is compensated like a moving vessel
(below).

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

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

from musv.compiled import kernel
from musv.geometry import TINY
from musv.obstacles import Obstacle
from musv.tasks.base import Task
from musv.tasks.gains import GainLaw, OnsetGain, method_gain

if TYPE_CHECKING:
    from musv.scenario.schema import Scenario

INTER_VESSEL_RULES = ("logical", "symmetric")
#: Engine codes of :data:`INTER_VESSEL_RULES`, in that order.
LOGICAL, SYMMETRIC = 0, 1
#: Engine code of collision avoidance.
CODE = 1


@kernel(inline="always")
def avoids(i: int, j: int, rule: int) -> bool:
    """Whether vessel ``i`` treats vessel ``j`` as an obstacle under ``rule``."""
    if rule == LOGICAL:
        return j < i
    return j != i


@kernel
def vessel_distance(pix: float, piy: float, pjx: float, pjy: float, i: int,
                    j: int) -> tuple[float, float, float]:
    """``(D_a, J_a)`` of eq. 14 for vessel ``i`` avoiding vessel ``j``.

    Returns:
        ``(D_a, ux, uy)``: the distance [m] and the Jacobian row, the unit
        vector from ``j`` to ``i``. Two vessels on one point push apart: the
        higher-numbered one along +x and the other along -x.
    """
    rx, ry = pix - pjx, piy - pjy
    d = math.sqrt(rx * rx + ry * ry)
    if d > TINY:
        inv = 1.0 / d
        return d, rx * inv, ry * inv
    return d, (1.0 if i >= j else -1.0), 0.0


@kernel(inline="always")
def closing_speed(ux: float, uy: float, vx: float, vy: float) -> float:
    """Speed [m/s] at which a vessel or obstacle moving at ``(vx, vy)`` closes in along ``u``.

    Another vessel j (or a moving obstacle) changes ``D_a`` by ``-u . v_j`` on
    its own (``u`` the unit vector from it to i). Where it closes in
    (``u . v_j > 0``) vessel i adds that speed to its escape; one moving away
    is not followed.
    """
    return max(ux * vx + uy * vy, 0.0)


@dataclass(frozen=True)
class CollisionAvoidance(Task):
    """Keep each vessel outside the safe distance of obstacles and other vessels (eqs. 12-14).

    Attributes:
        obstacles: the M obstacles (circles, polygons, fixed or moving).
        vessel_safe_distance: [m] ``d`` between two vessels.
        n_vessels: N, the fleet's size (one instance per other vessel).
        rule: which vessels each vessel avoids (:data:`INTER_VESSEL_RULES`).
        gain_law: constant (NSB) or :class:`OnsetGain` (ANSB).
        compensate_vessel_motion: add the closing speed of moving vessels and
            obstacles to the escape rate.
    """

    kind = "collision_avoidance"
    code = CODE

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

    obstacles: tuple[Obstacle, ...]
    vessel_safe_distance: float
    n_vessels: int
    gain_law: GainLaw
    rule: str = "logical"
    compensate_vessel_motion: bool = True

    def __post_init__(self) -> None:
        if self.rule not in INTER_VESSEL_RULES:
            raise ValueError(f"inter-vessel rule must be one of {INTER_VESSEL_RULES}, "
                             f"got {self.rule!r}")

    @classmethod
    def from_scenario(cls, scenario: Scenario, params: CollisionAvoidance.Params) -> CollisionAvoidance:
        return cls(
            obstacles=tuple(scenario.obstacles),
            vessel_safe_distance=params.vessel_safe_distance_m,
            n_vessels=len(scenario.vessels),
            rule=params.inter_vessel_rule,
            gain_law=method_gain(scenario.guidance.method, params.gain_per_s, OnsetGain()),
            compensate_vessel_motion=params.compensate_vessel_motion,
        )

    @property
    def rule_code(self) -> int:
        """The engine code of :attr:`rule`."""
        return INTER_VESSEL_RULES.index(self.rule)

    @property
    def n_obstacles(self) -> int:
        """M, the number of obstacles."""
        return len(self.obstacles)

    @property
    def n_instances(self) -> int:
        return self.n_obstacles + self.n_vessels

    def labels(self) -> tuple[str, ...]:
        obstacles = tuple(f"avoid_obstacle_{k + 1}" for k in range(self.n_obstacles))
        return obstacles + tuple(f"avoid_usv_{j + 1}" for j in range(self.n_vessels))
