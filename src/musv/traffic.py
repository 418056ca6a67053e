"""Ships in traffic: their motion, the closest point of approach, and each encounter's COLREG class.

A ship is not part of the fleet and does not run its guidance. musv sails it
as a moving circle (:class:`musv.obstacles.Obstacle`): the circle that holds
its hull (radius ``hypot(length, beam) / 2``) with the rest of its *safe
domain* as the circle's influence margin, so the collision avoidance and the
plots treat it as they treat any moving obstacle. What this module adds is
the navigator's view of it:

* :func:`closest_point_of_approach`: DCPA and TCPA of two constant velocities,
  what a radar's ARPA or an AIS display gives;
* :func:`relative_bearings` and :func:`classify`: the encounter's class under
  the COLREGs (rules 13-15) by the definitions of DNV's open
  ship-traffic-generator (``trafficgen.encounter.determine_colreg`` and its
  ``encounter_settings.json``); :class:`EncounterCriteria` holds its limits;
* :func:`vessel_action`: what a vessel did about it (turned to starboard or
  port, slowed, or held its course).

:mod:`musv.encounters` applies these to a logged run: for each ship and
vessel, when the risk of collision began, the class then, the action, the
closest approach and the breaches (``traffic_encounters`` in ``metrics.json``).

Frame: musv's (x forward along the initial course, y to starboard, headings
from x toward y, as north and east in NED), so a bearing is ``atan2(dy, dx)``
as the traffic generator's ``atan2(east, north)``. Angles are radians here;
the ``_deg`` fields of the encounter records are for people.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from musv.compiled import kernel
from musv.geometry import FloatArray
from musv.obstacles import Obstacle

if TYPE_CHECKING:
    from musv.scenario.schema import Scenario

#: A vessel has acted (altered course) when its heading left the one it had
#: when the risk of collision began by more than this [rad] before the closest
#: approach; less is "held course" (rule 17(a)(i), the stand-on vessel's duty).
ACTION_TURN = math.radians(10.0)

#: A vessel has slowed when its speed fell below this share of its speed at
#: the onset (rule 8(e): slacken speed, stop or reverse).
ACTION_SLOWED = 0.5

#: Headings more than this [rad] from the one at the onset are the vessel
#: backing (a kinematic vessel's heading is its velocity's), not a turn.
REVERSED = math.radians(90.0)


class Encounter(IntEnum):
    """The COLREG class of an encounter, seen from the fleet's vessel (the own ship)."""

    NO_RISK = 0
    HEAD_ON = 1
    OVERTAKING_GIVE_WAY = 2  # the vessel overtakes the ship (rule 13): it keeps out of the way
    OVERTAKING_STAND_ON = 3  # the ship overtakes the vessel: the vessel stands on (rule 17)
    CROSSING_GIVE_WAY = 4  # the ship is on the vessel's starboard side (rule 15)
    CROSSING_STAND_ON = 5  # the ship is on the vessel's port side: the vessel stands on

    @property
    def label(self) -> str:
        """The class as the traffic generator names it: ``"crossing-give-way"``, ``"no-risk"``..."""
        return self.name.lower().replace("_", "-")

    @property
    def gives_way(self) -> bool:
        """Whether the vessel must keep out of the ship's way (head-on: both do, rule 14)."""
        return self in (Encounter.HEAD_ON, Encounter.OVERTAKING_GIVE_WAY, Encounter.CROSSING_GIVE_WAY)


#: :class:`Encounter` as plain integers for compiled code.
NO_RISK, HEAD_ON, OVERTAKING_GIVE_WAY, OVERTAKING_STAND_ON, CROSSING_GIVE_WAY, CROSSING_STAND_ON = (
    int(e) for e in Encounter)


@dataclass(frozen=True)
class EncounterCriteria:
    """The limits of :func:`classify` [rad]; the defaults are DNV's (``encounter_settings.json``).

    Attributes:
        overtaking: ``theta13_criteria``, 67.5 deg: how far off the bow of the
            ship being overtaken the overtaking one may be seen from it while
            "coming up with" it.
        head_on: ``theta14_criteria``, 5 deg: each sees the other this close to
            right ahead ("reciprocal or nearly reciprocal courses").
        crossing: ``theta15_criteria``, 5 deg: the crossing aspect limit, how far
            to port of a vessel's bow the other may be and still be a crossing
            rather than a head-on.
        abaft_beam: ``theta15``'s first limit, 112.5 deg: 22.5 deg abaft the beam,
            where rule 13's overtaking sector begins (it ends at ``2 pi -
            abaft_beam``).
    """

    overtaking: float = math.radians(67.5)
    head_on: float = math.radians(5.0)
    crossing: float = math.radians(5.0)
    abaft_beam: float = math.radians(112.5)
    risk_horizon: float = 120.0


def hull_radius(length: float, beam: float) -> float:
    """[m] the radius of the circle about a ship's centre that holds a hull ``length`` by ``beam`` [m]."""
    return 0.5 * math.hypot(length, beam)


@dataclass(frozen=True)
class Ship:
    """One ship in traffic, as a ``[[traffic]]`` table gives it.

    Attributes:
        name: how reports name it.
        length: length over all [m].
        beam: beam [m].
        domain: radius of its safe domain about its centre [m], at least the
            hull's radius; the fleet's vessels are to keep out of it.
        position: where it is at ``t = 0`` ``(x, y)`` [m].
        course: its course over ground [rad] (a constant-velocity ship).
        speed: its speed over ground [m/s] (a constant-velocity ship).
        track: timed waypoints ``((t, x, y), ...)`` [s, m], straight between
            them and held after the last; replaces position, course and speed.
    """

    name: str
    length: float
    beam: float
    domain: float
    position: tuple[float, float] = (0.0, 0.0)
    course: float = 0.0
    speed: float = 0.0
    track: tuple[tuple[float, float, float], ...] = ()

    @property
    def hull_radius(self) -> float:
        """[m] the radius of the circle about the ship's centre that holds its hull."""
        return hull_radius(self.length, self.beam)

    def obstacle(self) -> Obstacle:
        """The moving circle that musv sails for it: the hull's circle, the rest of the domain its margin."""
        margin = max(self.domain - self.hull_radius, 0.0)
        if self.track:
            return Obstacle(centre=self.track[0][1:], radius=self.hull_radius, influence_radius=margin,
                            track=self.track)
        velocity = (self.speed * math.cos(self.course), self.speed * math.sin(self.course))
        return Obstacle(centre=self.position, radius=self.hull_radius, influence_radius=margin,
                        velocity=velocity)


    def record(self, obstacle: int) -> dict[str, Any]:
        """What a run's log keeps of the ship: its name, size, domain and which obstacle sails it."""
        return {"name": self.name, "obstacle": obstacle, "length": self.length, "beam": self.beam,
                "domain": self.domain, "hull_radius": self.hull_radius}


def with_traffic(scenario: Scenario, ships: tuple[Ship, ...]) -> Scenario:
    """``scenario`` with ``ships`` added to its traffic, each sailed as a moving circle after its ships'."""
    circles = tuple(s.obstacle() for s in ships)
    if not scenario.traffic:
        return dataclasses.replace(scenario, obstacles=scenario.obstacles + circles, traffic=tuple(ships),
                                   traffic_at=len(scenario.obstacles))
    end = scenario.traffic_at + len(scenario.traffic)
    obstacles = scenario.obstacles[:end] + circles + scenario.obstacles[end:]
    return dataclasses.replace(scenario, obstacles=obstacles, traffic=scenario.traffic + tuple(ships))


def traffic_records(scenario: Scenario) -> tuple[dict[str, Any], ...]:
    """The log's ``traffic``: :meth:`Ship.record` of each ship, with its obstacle's index."""
    where = scenario.traffic_obstacles()
    return tuple(ship.record(k) for ship, k in zip(scenario.traffic, where, strict=True))


def closest_point_of_approach(rel_position: FloatArray,
                              rel_velocity: FloatArray) -> tuple[FloatArray, FloatArray]:
    """DCPA and TCPA of a ship at ``rel_position`` moving at ``rel_velocity``, both relative to the own ship.

    At constant velocities the range is ``|r + t w|``, least at
    ``TCPA = -(r . w) / |w|^2``; ``DCPA = |r + TCPA w|``. A negative TCPA
    means the closest approach is past (the two are opening). With no
    relative motion the range never changes: TCPA 0 and DCPA the range.

    Args:
        rel_position: (..., 2) ``r``, the ship's position less the own ship's [m].
        rel_velocity: (..., 2) ``w``, the ship's velocity less the own ship's [m/s].

    Returns:
        ``(dcpa, tcpa)`` [m], [s], each (...).
    """
    r = np.asarray(rel_position, dtype=float)
    w = np.asarray(rel_velocity, dtype=float)
    ww = np.sum(w * w, axis=-1)
    moving = ww > 0.0
    tcpa = np.where(moving, -np.sum(r * w, axis=-1) / np.where(moving, ww, 1.0), 0.0)
    closest = r + tcpa[..., None] * w
    return np.hypot(closest[..., 0], closest[..., 1]), tcpa


def relative_bearings(own_position: FloatArray, own_heading: float, ship_position: FloatArray,
                      ship_heading: float) -> tuple[float, float]:
    """``(beta, alpha)`` [rad]: the ship's bearing off the own ship's bow, and the own ship's off the ship's.

    ``beta`` in ``[0, 2 pi)`` (clockwise from the bow: to starboard first) and
    ``alpha`` in ``[-pi, pi)``, as the traffic generator's
    ``calculate_relative_bearing`` returns them (:func:`bearings`).
    """
    dx, dy = (np.asarray(ship_position, dtype=float) - np.asarray(own_position, dtype=float)).tolist()
    beta, alpha = bearings(dx, dy, own_heading, ship_heading)
    return float(beta), float(alpha)


@kernel(inline="always")
def bearings(dx: float, dy: float, own_heading: float, ship_heading: float) -> tuple[float, float]:
    """:func:`relative_bearings` of a ship at ``(dx, dy)`` [m] from the own ship, compiled."""
    two_pi = 2.0 * math.pi
    bearing = math.atan2(dy, dx)  # from the own ship to the ship
    beta = (bearing - own_heading) % two_pi
    alpha = (bearing + math.pi - ship_heading + math.pi) % two_pi - math.pi
    # x % 2 pi is 2 pi itself for a tiny negative x: keep each in its half-open range.
    if beta >= two_pi:
        beta = 0.0
    if alpha >= math.pi:
        alpha = -math.pi
    return beta, alpha


def classify(beta: float, alpha: float, criteria: EncounterCriteria = EncounterCriteria()) -> Encounter:
    """The encounter's class from the two relative bearings (:func:`relative_bearings`).

    DNV's ``determine_colreg``, in radians, tested in the same order (the
    first that holds): the ship overtaking (it is more than 22.5 deg abaft the
    vessel's beam, and the vessel within ``overtaking`` of its bow), the
    vessel overtaking, head-on, crossing with the ship to starboard (give
    way), crossing with it to port (stand on); otherwise no risk.
    """
    c = criteria
    return Encounter(encounter_code(beta, alpha, c.overtaking, c.head_on, c.crossing, c.abaft_beam))


#: The generator's slack on its "<=" limits [rad].
SLACK = 0.001


@kernel(inline="always")
def encounter_code(beta: float, alpha: float, overtaking: float, head_on: float, crossing: float,
                   abaft: float) -> int:
    """:func:`classify` as an :class:`Encounter` code, compiled (limits as in :class:`EncounterCriteria`)."""
    two_pi = 2.0 * math.pi
    alpha_0_2pi = alpha if alpha >= 0.0 else alpha + two_pi
    beta_pm = beta if beta <= math.pi else beta - two_pi
    if abaft < beta < two_pi - abaft and abs(alpha) <= overtaking + SLACK:
        return OVERTAKING_STAND_ON
    if abaft < alpha_0_2pi < two_pi - abaft and abs(beta_pm) <= overtaking + SLACK:
        return OVERTAKING_GIVE_WAY
    if abs(beta_pm) <= head_on + SLACK and abs(alpha) <= head_on + SLACK:
        return HEAD_ON
    if 0.0 < beta < abaft and -abaft < alpha <= crossing + SLACK:
        return CROSSING_GIVE_WAY
    if 0.0 < alpha_0_2pi < abaft and -abaft < beta_pm <= crossing + SLACK:
        return CROSSING_STAND_ON
    return NO_RISK


def vessel_action(heading: FloatArray, speed: FloatArray) -> tuple[str, float]:
    """What a vessel did from the onset (``heading[0]``, ``speed[0]``) to the closest approach.

    The action is the vessel's first manoeuvre, not its return to its course
    after it: ``("starboard" | "port", turn)`` when, under way (at least
    :data:`ACTION_SLOWED` of its speed at the onset) and heading forward
    (within :data:`REVERSED` of its onset heading), it turned by more than
    :data:`ACTION_TURN`; the side is that of the first such turn, ``turn``
    the largest turn to that side (positive to starboard) [rad]. Else
    ``("slowed", 0)`` when its speed fell below that share or it backed;
    else ``("held course", largest turn)``.
    """
    turn = np.angle(np.exp(1j * (np.asarray(heading, dtype=float) - heading[0])))
    under_way = np.asarray(speed, dtype=float) >= ACTION_SLOWED * speed[0]
    forward = under_way & (np.abs(turn) <= REVERSED)
    acted = np.flatnonzero(forward & (np.abs(turn) > ACTION_TURN))
    if acted.size:
        if turn[acted[0]] > 0.0:
            return "starboard", float(turn[forward].max())
        return "port", float(turn[forward].min())
    if not under_way.all() or np.any(under_way & ~forward):
        return "slowed", 0.0
    right = float(turn[forward].max(initial=0.0))
    left = float(-turn[forward].min(initial=0.0))
    return "held course", right if right >= left else -left
