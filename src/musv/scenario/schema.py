"""Scenario: the frozen, validated content of one scenario file.

Units are SI and angles radians here; the TOML file uses ``*_m``, ``*_s``,
``*_mps`` and ``*_deg`` keys (see :mod:`musv.scenario.load` and
``docs/scenario-format.md``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from musv.formations import SHAPES, centred, to_inertial
from musv.geometry import FloatArray, heading_of

Method = Literal["ansb", "nsb"]
METHODS: tuple[str, ...] = ("ansb", "nsb")


@dataclass(frozen=True)
class VesselSpec:
    """One vessel: its name, start and limits.

    Attributes:
        name: label used in logs and plots ("USV1").
        position: start ``(x, y)`` [m].
        heading: start heading [rad].
        v_max: maximum speed [m/s] (the ANSB gains and the speed bound use it).
    """

    name: str
    position: tuple[float, float]
    heading: float = 0.0
    v_max: float = 1.5


@dataclass(frozen=True)
class ObstacleSpec:
    """A static circular obstacle.

    Attributes:
        centre: ``(x, y)`` [m].
        radius: ``r`` [m].
        influence_radius: ``r_in`` [m], the margin beyond ``r`` where avoidance acts.
    """

    centre: tuple[float, float]
    radius: float
    influence_radius: float = 0.0

    @property
    def safe_distance(self) -> float:
        """``d = r + r_in`` [m]: avoidance is active closer than this to the centre."""
        return self.radius + self.influence_radius


@dataclass(frozen=True)
class FormationSpec:
    """The formation's shape.

    Attributes:
        shape: a name in :data:`musv.formations.SHAPES` or ``"custom"``.
        size: shape size [m] (the circumradius of a polygon).
        orientation: heading of the formation's x axis [rad]; ``None`` means
            along the course, the bearing from the fleet's initial centre to the target.
        offsets: for ``"custom"``, (N, 2) [m] offsets in the formation frame.
    """

    shape: str = "polygon"
    size: float = 15.0
    orientation: float | None = None
    offsets: tuple[tuple[float, float], ...] | None = None


@dataclass(frozen=True)
class GuidanceSpec:
    """How the behaviours are fused.

    Attributes:
        method: ``"ansb"`` (adaptive gains, speed bound) or ``"nsb"`` (constant gains).
        priority: task kinds, highest priority first.
        projection: ``"successive"`` (eq. 4 as written) or ``"augmented"``.
        speed_bound: enforce ``|v| <= v_max``; ``None`` means on for ANSB, off for NSB.
        params: kind -> that task's ``Params``.
        heading_hold_speed: below this planned speed [m/s] the heading command
            holds its last value instead of ``atan2`` of a vanishing vector.
    """

    method: Method = "ansb"
    priority: tuple[str, ...] = ("collision_avoidance", "target_reaching", "formation")
    projection: str = "successive"
    speed_bound: bool | None = None
    params: Mapping[str, Any] = field(default_factory=dict)
    heading_hold_speed: float = 1e-3

    @property
    def bounded(self) -> bool:
        """Whether the fused speed is bounded by ``v_max`` this run."""
        return self.method == "ansb" if self.speed_bound is None else self.speed_bound


@dataclass(frozen=True)
class SimulationSpec:
    """Time stepping and the end of a run.

    Attributes:
        model: vessel model; ``"kinematic"`` integrates ``p <- p + v dt`` (IV.A).
        dt: step [s].
        max_time: the run stops here if not every vessel has arrived [s].
        arrival_tolerance: a vessel has arrived within this distance of its goal [m].
    """

    model: str = "kinematic"
    dt: float = 1.0
    max_time: float = 20000.0
    arrival_tolerance: float = 3.0


@dataclass(frozen=True)
class Scenario:
    """A whole mission: fleet, target, obstacles, formation, guidance and simulation."""

    name: str
    vessels: tuple[VesselSpec, ...]
    target: tuple[float, float]
    obstacles: tuple[ObstacleSpec, ...] = ()
    formation: FormationSpec = FormationSpec()
    guidance: GuidanceSpec = GuidanceSpec()
    simulation: SimulationSpec = SimulationSpec()
    description: str = ""
    source: str | None = None
    reference: Mapping[str, float] = field(default_factory=dict)

    @property
    def n_vessels(self) -> int:
        """N."""
        return len(self.vessels)

    def initial_positions(self) -> FloatArray:
        """(N, 2) [m] start positions."""
        return np.array([v.position for v in self.vessels], dtype=float)

    def initial_headings(self) -> FloatArray:
        """(N,) [rad] start headings."""
        return np.array([v.heading for v in self.vessels], dtype=float)

    def v_max(self) -> FloatArray:
        """(N,) [m/s] each vessel's maximum speed."""
        return np.array([v.v_max for v in self.vessels], dtype=float)

    def course(self) -> float:
        """[rad] bearing from the fleet's initial centre to the target."""
        centre = self.initial_positions().mean(axis=0)
        return float(heading_of(np.asarray(self.target) - centre))

    def formation_orientation(self) -> float:
        """[rad] heading of the formation frame (along the course unless fixed)."""
        f = self.formation
        return self.course() if f.orientation is None else f.orientation

    def slot_offsets(self) -> FloatArray:
        """(N, 2) [m] each vessel's slot offset from the formation centre, inertial frame."""
        f = self.formation
        if f.shape == "custom":
            body = np.asarray(f.offsets, dtype=float)
        else:
            body = SHAPES[f.shape](self.n_vessels, f.size)
        return to_inertial(centred(body), self.formation_orientation())

    def goals(self) -> FloatArray:
        """(N, 2) [m] each vessel's goal: its slot of the formation placed at the target."""
        return np.asarray(self.target, dtype=float) + self.slot_offsets()

    def with_method(self, method: Method) -> Scenario:
        """The same scenario run with another method (``"ansb"`` or ``"nsb"``)."""
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        return replace(self, guidance=replace(self.guidance, method=method))
