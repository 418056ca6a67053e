"""Scenario: the frozen, validated content of one scenario file.

Units are SI and angles radians here; the TOML file uses ``*_m``, ``*_s``,
``*_mps`` and ``*_deg`` keys (see :mod:`musv.scenario.load` and
``docs/scenario-format.md``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from musv.disturbances import Disturbance
from musv.dynamics.nomoto import NomotoParams, steady_yaw_rate
from musv.formations import SHAPES, assign_slots, centred, to_inertial
from musv.geometry import FloatArray, heading_of
from musv.obstacles import Obstacle as ObstacleSpec
from musv.paths import PathTable, ellipse, path_nearest, polyline
from musv.traffic import Ship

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
        nomoto: the vessel's eq. 6 parameters and actuator limits when the
            simulation runs the Nomoto model (Dolphin-I by default).
    """

    name: str
    position: tuple[float, float]
    heading: float = 0.0
    v_max: float = 1.5
    nomoto: NomotoParams = NomotoParams()


@dataclass(frozen=True)
class FormationSpec:
    """The formation's shape.

    Attributes:
        shape: a name in :data:`musv.formations.SHAPES` or ``"custom"``.
        size: shape size [m]: the circumradius of a polygon, the half-diagonal
            of a diamond, the spacing of a line abreast, column or wedge.
        orientation: heading of the formation's x axis [rad]; ``None`` means
            along the course, the bearing from the fleet's initial centre to the target.
        offsets: for ``"custom"``, (N, 2) [m] offsets in the formation frame.
        assignment: ``"optimal"``: each vessel takes the slot of least total
            distance from the start; ``"fixed"``: vessel ``k`` takes slot ``k``.
    """

    shape: str = "polygon"
    size: float = 15.0
    orientation: float | None = None
    offsets: tuple[tuple[float, float], ...] | None = None
    assignment: str = "optimal"


@dataclass(frozen=True)
class LegSpec:
    """One leg of a mission before the final target.

    Attributes:
        waypoint: ``(x, y)`` [m] the formation centre sails to.
        arrival_radius: the leg is done when the formation centre is this close [m].
        formation: the formation for this leg (``None``: the mission's).
    """

    waypoint: tuple[float, float]
    arrival_radius: float = 10.0
    formation: FormationSpec | None = None


#: The kinds of ``[path]``.
PATH_KINDS = ("polyline", "ellipse")


@dataclass(frozen=True)
class PathSpec:
    """``[mission.path]``: a path for the fleet's centre instead of a target (:mod:`musv.paths`).

    The centre follows it by line-of-sight guidance (:mod:`musv.tasks.barycentre`);
    the mission's target is where it ends.

    Attributes:
        kind: ``"polyline"`` or ``"ellipse"``.
        points: a polyline's points [m].
        closed: a polyline that joins its last point to its first.
        turn_radius: [m] the radius of the arcs that round a polyline's corners.
        centre: an ellipse's centre [m]; semi_axes: its ``(a, b)`` [m].
        orientation: [rad] the heading of the ellipse's ``a`` axis.
        start: [rad] the ellipse's parameter at the path's first point.
        clockwise: the ellipse's sense of travel, seen from above.
        laps: how often the centre sails round a closed path, from where it
            joins it (the point nearest the fleet's initial centre) back to there.
        lookahead: ``Delta`` [m] of the line-of-sight guidance.
        speed: [m/s] the centre's speed along the path; ``None``: the fleet's
            slowest ``v_max``.
    """

    kind: str
    points: tuple[tuple[float, float], ...] = ()
    closed: bool = False
    turn_radius: float = 20.0
    centre: tuple[float, float] = (0.0, 0.0)
    semi_axes: tuple[float, float] = (1.0, 1.0)
    orientation: float = 0.0
    start: float = 0.0
    clockwise: bool = True
    laps: int = 1
    lookahead: float = 10.0
    speed: float | None = None

    @property
    def is_closed(self) -> bool:
        """Whether the path is a loop (an ellipse, a closed polyline)."""
        return self.kind == "ellipse" or self.closed

    def table(self) -> PathTable:
        """The sampled path (:class:`musv.paths.PathTable`)."""
        return _path_table(self)

    def progress(self, centre: FloatArray) -> tuple[float, float]:
        """``(start, end)`` [m] the arc lengths where a fleet centred at ``centre`` joins the path and ends.

        It joins at the point nearest ``centre`` (2,); an open path ends at its
        end, a closed one ``laps`` lengths on from the join.
        """
        table = self.table()
        start = float(path_nearest(table.points, table.s, len(table.s), table.closed, float(centre[0]),
                                   float(centre[1]), 0.0, table.length))
        return start, (start + self.laps * table.length if self.is_closed else table.length)


@functools.lru_cache(maxsize=64)
def _path_table(spec: PathSpec) -> PathTable:
    """:meth:`PathSpec.table`, sampled once per spec."""
    if spec.kind == "ellipse":
        return ellipse(np.asarray(spec.centre, dtype=float), spec.semi_axes, orientation=spec.orientation,
                       start=spec.start, clockwise=spec.clockwise)
    return polyline(np.asarray(spec.points, dtype=float), turn_radius=spec.turn_radius, closed=spec.closed)


#: The readings of the formation (``[guidance] task_set``).
TASK_SETS = ("per-vessel", "barycentre")
#: The per-vessel tasks that the barycentre reading replaces, and what replaces them.
PER_VESSEL_FORMATION = ("target_reaching", "formation")
BARYCENTRE_FORMATION = "barycentre_formation"


@dataclass(frozen=True)
class SafetyFilterSpec:
    """``[guidance.safety_filter]``: the safety filter after the fusion (:mod:`musv.safety`).

    Attributes:
        enabled: filter every plan (off by default: the guidance as published).
        separation: ``R`` [m], the distance two vessels keep, centre to centre
            (the loader's default: collision avoidance's vessel safe distance).
        horizon: ``tau`` [s], the vessels' time horizon (at least the plan's step).
        obstacle_horizon: [s] the fixed obstacles' horizon (the loader's default: ``horizon``).
        ship_horizon: [s] the moving circles' (ships') horizon: long, so that a
            vessel gives way to a fast ship while it still can.
        colregs: give way to a ship met head-on or crossing by altering to
            starboard (COLREG rules 14 and 15), not by ORCA's nearer side.
        max_neighbours: the nearest vessels each one's program takes.
        obstacle_margin: [m] added to every fixed circle's radius.
        kind: which filter (:data:`SAFETY_FILTERS`): ``"musv"``, musv's own,
            compiled in the engine; or a comparison method, run by a Python
            loop on the kinematic model (:mod:`musv.safety.baselines`):
            ``"pyrvo"``, RVO2's ORCA through ``pyrvo``, or ``"cbf-qp"``, the
            barrier certificate of Wang, Ames and Egerstedt solved by Clarabel.
        barrier_gain: [1/s] the CBF-QP's class-K gain ``gamma`` (``dh/dt >=
            -gamma h``); None: ``1 / (2 dt)`` of the plan's step (any gain up to
            ``1 / dt`` keeps the separation from step to step).
    """

    enabled: bool = False
    separation: float = 5.0
    horizon: float = 5.0
    obstacle_horizon: float = 5.0
    ship_horizon: float = 60.0
    colregs: bool = True
    max_neighbours: int = 16
    obstacle_margin: float = 0.0
    kind: str = "musv"
    barrier_gain: float | None = None


#: The safety filters ``[guidance.safety_filter] method`` names.
SAFETY_FILTERS = ("musv", "pyrvo", "cbf-qp")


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
        task_set: how the formation is read (:data:`TASK_SETS`): ``"per-vessel"``,
            the paper's target reaching and formation of each vessel (eqs. 9-11,
            15-17); ``"barycentre"``, the fleet's barycentre and formation shape
            (:mod:`musv.tasks.barycentre`), which take the place of those two in
            the stack, with their parameters.
        safety_filter: the safety filter after the fusion (:class:`SafetyFilterSpec`, off by default).
    """

    method: Method = "ansb"
    priority: tuple[str, ...] = ("collision_avoidance", "target_reaching", "formation")
    projection: str = "successive"
    speed_bound: bool | None = None
    params: Mapping[str, Any] = field(default_factory=dict)
    heading_hold_speed: float = 1e-3
    task_set: str = "per-vessel"
    safety_filter: SafetyFilterSpec = SafetyFilterSpec()

    @property
    def stack(self) -> tuple[str, ...]:
        """The behaviours' kinds as the engine stacks them, highest first.

        :attr:`priority` itself, with ``"barycentre"``'s one fleet-level
        behaviour in the place of the first of target reaching and formation
        (and the other left out).
        """
        if self.task_set == "per-vessel":
            return tuple(self.priority)
        out: list[str] = []
        for kind in self.priority:
            if kind in PER_VESSEL_FORMATION:
                if BARYCENTRE_FORMATION not in out:
                    out.append(BARYCENTRE_FORMATION)
            else:
                out.append(kind)
        return tuple(out)

    @property
    def bounded(self) -> bool:
        """Whether the fused speed is bounded by ``v_max`` this run."""
        return self.method == "ansb" if self.speed_bound is None else self.speed_bound


@dataclass(frozen=True)
class SimulationSpec:
    """Time stepping and the end of a run.

    Attributes:
        model: vessel model; ``"kinematic"`` sails the planned velocity,
            ``p <- p + v dt`` (IV.A-C); ``"nomoto"`` is eq. 6 under the PID
            autopilot of eq. 18 (IV.D), integrated with RK4.
        dt: step [s]: the iteration step (kinematic) or control cycle (nomoto).
        max_time: the run stops here if not every vessel has arrived [s].
        arrival_tolerance: a vessel has arrived within this distance of its goal [m].
        guidance_every: the guidance plans every this many steps (1: every
            control cycle, as in IV.D); the autopilot holds the last plan between.
        heading_pid: (Kp, Ki, Kd) of the heading autopilot, rudder per heading error (IV.D).
        speed_pid: (Kp, Ki, Kd) of the speed autopilot, volts per m/s of error (IV.D).
        speed_reference: what the speed autopilot tracks: ``"planned"``, the
            planned speed ``|v|`` (Fig. 5), or ``"projected"``, the planned
            velocity's component along the current heading, ``max(0, |v| cos e)``
            with ``e`` the heading error.
        drift_compensation: each vessel estimates the drift (current, wind)
            from its own track and steers its water-relative velocity so that
            its velocity over ground follows the plan; the guidance itself
            never sees the current.
        drift_time_constant: smoothing of that estimate [s].
        heading_rate_limit: how fast the heading reference handed to the
            autopilot (or to the kinematic vessel) may turn toward eq. 7's
            expected heading (:func:`musv.commands.limit_heading_rate`):
            ``"off"`` (eq. 7 as it is, the paper's), ``"model"`` (each vessel's
            steady yaw rate at full rudder, from its eq. 6 parameters) or
            ``"stated"`` (``heading_rate``).
        heading_rate: [rad/s] the stated turn rate (``heading_rate_limit = "stated"``).
    """

    model: str = "kinematic"
    dt: float = 1.0
    max_time: float = 20000.0
    arrival_tolerance: float = 3.0
    guidance_every: int = 1
    heading_pid: tuple[float, float, float] = (1.0, 0.001, 1.0)
    speed_pid: tuple[float, float, float] = (2.0, 0.001, 0.001)
    speed_reference: str = "planned"
    drift_compensation: bool = True
    drift_time_constant: float = 5.0
    heading_rate_limit: str = "off"
    heading_rate: float = math.inf


#: What ``musv live`` sends each vessel: velocity and yaw, or heading and thrust.
LIVE_COMMANDS: tuple[str, ...] = ("velocity", "attitude")
#: Where ``musv live`` reads positions: LOCAL_POSITION_NED, or GLOBAL_POSITION_INT projected.
LIVE_POSITIONS: tuple[str, ...] = ("local", "global")
#: How a speed becomes SET_ATTITUDE_TARGET's thrust (``docs/live.md``).
LIVE_THRUST_MAPS: tuple[str, ...] = ("rover", "nomoto")


@dataclass(frozen=True)
class LiveSpec:
    """``[live]``: how ``musv live`` reaches the vessels (``docs/live.md``); unused offline.

    Attributes:
        connections: one MAVLink address per vessel, in ``[[vessel]]`` order
            (empty: given on the command line).
        sysids: each vessel's MAVLink system id (empty: 1, 2, ... in vessel order).
        rate_hz: guidance and command rate [Hz, simulated time under ``--speedup``].
        command: ``"velocity"`` (SET_POSITION_TARGET_LOCAL_NED, velocity and
            yaw) or ``"attitude"`` (SET_ATTITUDE_TARGET, heading and thrust).
        position: ``"local"`` (LOCAL_POSITION_NED, every vessel's origin the
            same) or ``"global"`` (GLOBAL_POSITION_INT about ``origin``).
        origin: ``(lat [deg], lon [deg], alt [m])`` of the scenario frame's
            origin, x north and y east (needed by ``"global"``).
        stale_after: telemetry older than this makes a vessel lost [s]; the
            longest a vessel may be silent (``lost_after_missed`` may make it shorter).
        lost_after_missed: a vessel is lost once this many of its own position
            periods have passed without one (the median interval of its last
            positions), if sooner than ``stale_after``; 0: ``stale_after`` only.
        stale_horizon: a lost vessel's radius grows with its last speed for at
            most this long [s].
        fresh_samples: positions a lost vessel must send before it rejoins.
        thrust_map: ``"rover"`` (thrust = speed / cruise speed) or ``"nomoto"``
            (thrust spans the voltage range, the inverse of the speed map).
        cruise_speed: speed at thrust 1 for ``"rover"`` [m/s] (Rover's
            ``WP_SPEED``; ``None``: each vessel's ``v_max``).
        wait: how long to wait for every vessel's heartbeat and position [s, wall clock].
        ground_station: a MAVLink address (``udpout:127.0.0.1:14550``) to which
            every vessel's telemetry is forwarded and the bridge's status sent
            as STATUSTEXT (:mod:`musv.bridges.mavlink.ground_station`); ``None``: none.
        ais_port: the UDP port on which NMEA ``!AIVDM`` sentences (an AIS
            receiver's) are read, each ship heard avoided as a moving circle
            (:mod:`musv.bridges.ais`); ``None``: no AIS. Needs ``origin``.
        ais_slots: how many ships the guidance avoids at once (the nearest).
        ais_max_age: [s] a ship not heard from for longer leaves the picture.
    """

    connections: tuple[str, ...] = ()
    sysids: tuple[int, ...] = ()
    rate_hz: float = 2.0
    command: str = "velocity"
    position: str = "local"
    origin: tuple[float, float, float] | None = None
    stale_after: float = 3.0
    lost_after_missed: int = 8
    stale_horizon: float = 5.0
    fresh_samples: int = 3
    thrust_map: str = "rover"
    cruise_speed: float | None = None
    wait: float = 30.0
    ground_station: str | None = None
    ais_port: int | None = None
    ais_slots: int = 8
    ais_max_age: float = 60.0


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
    environment: Disturbance = Disturbance()
    legs: tuple[LegSpec, ...] = ()
    description: str = ""
    source: str | None = None
    reference: Mapping[str, float | str] = field(default_factory=dict)
    live: LiveSpec = LiveSpec()
    path: PathSpec | None = None
    traffic: tuple[Ship, ...] = ()
    traffic_at: int = 0

    def __post_init__(self) -> None:
        """Check that the traffic's ships have their circles among the obstacles."""
        # A ship is sailed as a moving circle (musv.traffic), obstacles[traffic_at + k]
        # for ship k: the avoidance, the plots and the metrics read it there. Obstacles
        # may follow them (a live session's lost vessels) or be changed (a sweep's margin).
        if self.traffic and not 0 <= self.traffic_at <= len(self.obstacles) - len(self.traffic):
            raise ValueError(f"a scenario's {len(self.traffic)} traffic ships must be obstacles "
                             f"{self.traffic_at} on of its {len(self.obstacles)}, as "
                             "musv.traffic.with_traffic puts them")

    @property
    def n_vessels(self) -> int:
        """N."""
        return len(self.vessels)

    def traffic_obstacles(self) -> tuple[int, ...]:
        """Where each ship of :attr:`traffic` is in :attr:`obstacles` (from :attr:`traffic_at` on)."""
        return tuple(range(self.traffic_at, self.traffic_at + len(self.traffic)))

    def initial_positions(self) -> FloatArray:
        """(N, 2) [m] start positions."""
        return np.array([v.position for v in self.vessels], dtype=float)

    def initial_headings(self) -> FloatArray:
        """(N,) [rad] start headings."""
        return np.array([v.heading for v in self.vessels], dtype=float)

    def v_max(self) -> FloatArray:
        """(N,) [m/s] each vessel's maximum speed."""
        return np.array([v.v_max for v in self.vessels], dtype=float)

    def heading_rates(self) -> FloatArray:
        """(N,) [rad/s] how fast each vessel's heading reference may turn (inf: no limit).

        ``[simulation] heading_rate_limit``: ``"model"`` takes each vessel's
        steady yaw rate at full rudder from its eq. 6 parameters (its
        ``[vessels.nomoto]``, Dolphin-I's by default; 7.0 deg/s for
        Dolphin-I), whichever model the run steps.
        """
        sim = self.simulation
        if sim.heading_rate_limit == "model":
            return np.array([float(steady_yaw_rate(v.nomoto, v.nomoto.rudder_limit)) for v in self.vessels])
        rate = sim.heading_rate if sim.heading_rate_limit == "stated" else math.inf
        return np.full(self.n_vessels, rate)

    def course(self) -> float:
        """[rad] bearing from the fleet's initial centre to the target."""
        centre = self.initial_positions().mean(axis=0)
        return float(heading_of(np.asarray(self.target) - centre))

    def formation_orientation(self) -> float:
        """[rad] heading of the formation frame at the target (along the course unless fixed).

        On a path, along the path's tangent where it ends.
        """
        f = self.formation
        if f.orientation is not None:
            return f.orientation
        if self.path is not None:
            return self.path.table().at(self.path_progress()[1])[1]
        return self.course()

    def path_progress(self) -> tuple[float, float]:
        """``(start, end)`` [m] the arc lengths where the fleet joins its path and where it ends.

        It joins where the path is nearest its initial centre
        (:meth:`PathSpec.progress`); the mission's target is the path's point at ``end``.
        """
        if self.path is None:
            raise ValueError(f"scenario {self.name!r} has no path")
        return self.path.progress(self.initial_positions().mean(axis=0))

    def formation_turns(self) -> bool:
        """Whether the formation frame turns with the path's tangent (a path, no fixed orientation)."""
        return self.path is not None and self.formation.orientation is None

    def formation_body(self) -> FloatArray:
        """(N, 2) [m] each vessel's slot in the formation's own frame (x along its heading).

        For a formation that turns with a path, the slots are assigned where
        the fleet joins the path, in the frame of its tangent there.
        """
        if not self.formation_turns():
            return to_inertial(self.slot_offsets(), -self.formation_orientation())
        assert self.path is not None
        table = self.path.table()
        here = table.at(self.path_progress()[0])[1]
        body = self._shape_offsets()
        if self.formation.assignment == "optimal":
            body = to_inertial(assign_slots(self.initial_positions(), to_inertial(body, here)), -here)
        return body

    def _shape_offsets(self) -> FloatArray:
        """(N, 2) [m] the formation's slots in its own frame, centred, before any assignment."""
        f = self.formation
        if f.shape == "custom":
            return centred(np.asarray(f.offsets, dtype=float))
        # A shape is defined up to a translation: centre it without a warning.
        body = SHAPES[f.shape](self.n_vessels, f.size)
        return body - body.mean(axis=0)

    @property
    def n_legs(self) -> int:
        """Legs of the mission: the waypoints, then the final target."""
        return len(self.legs) + 1

    def waypoints(self) -> FloatArray:
        """(L, 2) [m] every leg's end: the waypoints, then the target."""
        return np.array([leg.waypoint for leg in self.legs] + [self.target], dtype=float)

    def leg_scenario(self, k: int) -> Scenario:
        """The mission's leg ``k`` as a one-leg scenario: its end as the target, its formation.

        The formation is oriented along the leg's course (from the previous
        waypoint, or the fleet's start centre, to the leg's end) unless it
        fixes its own orientation.
        """
        if not self.legs:
            return self
        ends = self.waypoints()
        start = self.initial_positions().mean(axis=0) if k == 0 else ends[k - 1]
        f = self.formation if k == len(self.legs) else (self.legs[k].formation or self.formation)
        if f.orientation is None:
            f = replace(f, orientation=float(heading_of(ends[k] - start)))
        return replace(self, target=tuple(ends[k]), formation=f, legs=())

    def slot_offsets(self) -> FloatArray:
        """(N, 2) [m] each vessel's slot offset from the formation centre at the final target."""
        if self.legs:
            return self.leg_scenario(len(self.legs)).slot_offsets()
        f = self.formation
        if self.formation_turns():
            return to_inertial(self.formation_body(), self.formation_orientation())
        body = self._shape_offsets()
        offsets = to_inertial(body, self.formation_orientation())
        if f.assignment == "optimal":
            offsets = assign_slots(self.initial_positions(), offsets)
        return offsets

    def goals(self) -> FloatArray:
        """(N, 2) [m] each vessel's goal: its slot of the formation placed at the target."""
        if self.legs:
            return self.leg_scenario(len(self.legs)).goals()
        return np.asarray(self.target, dtype=float) + self.slot_offsets()

    def with_safety_filter(self, kind: str) -> Scenario:
        """The same scenario with its safety filter ``"off"`` or on, of a kind of :data:`SAFETY_FILTERS`."""
        if kind not in ("off", *SAFETY_FILTERS):
            raise ValueError(f"safety filter must be one of {('off', *SAFETY_FILTERS)}, got {kind!r}")
        f = self.guidance.safety_filter
        f = replace(f, enabled=False) if kind == "off" else replace(f, enabled=True, kind=kind)
        return replace(self, guidance=replace(self.guidance, safety_filter=f))

    def with_method(self, method: Method) -> Scenario:
        """The same scenario run with another method (``"ansb"`` or ``"nsb"``)."""
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        return replace(self, guidance=replace(self.guidance, method=method))
