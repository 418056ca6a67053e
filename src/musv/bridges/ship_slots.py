"""Ships sensed during a live session (AIS), avoided without rebuilding the guidance.

A ship heard on AIS appears, moves and is gone while the fleet sails. The
guidance's stack has one collision-avoidance level per obstacle, and its
memory one instance per level, so a new stack for every change of the
traffic picture would forget every avoidance under way (eq. 13's onset
errors, the side a set-based avoidance keeps). Instead the live guidance is
built once with a fixed number of **ship slots**: moving circles after the
scenario's obstacles, parked far away while empty. Each tick, the nearest
ships take slots (a ship keeps its slot while it is among the nearest), and
every slot is placed where its ship is, at its velocity and size
(:meth:`musv.guidance.Guidance.move_circle`), which collision avoidance and
the safety filter then read as they read a ``[[traffic]]`` ship: the hull's
circle, the safe domain as its safe distance, a ship that keeps its course
and speed (moving circles are not given way by, they give none).

A slot that a ship leaves stays parked for one tick before another ship
takes it, so that the avoidance instance of the ship gone is released (its
circle far away) before the next one is met in the same level.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Hashable, Mapping
from typing import Any

import numpy as np

from musv.guidance import Guidance
from musv.obstacles import Obstacle
from musv.scenario.schema import Scenario
from musv.traffic import Ship

#: Where an empty slot waits: this far north of the fleet's start [m], 1 km apart.
PARK_RANGE_M = 1.0e6
PARK_SPACING_M = 1.0e3


@dataclasses.dataclass
class _Seen:
    """What the session keeps of one ship: its size, its track and the closest approach."""

    key: Hashable
    ship: Ship
    track: list[tuple[float, float, float]] = dataclasses.field(default_factory=list)
    closest: float = math.inf
    closest_vessel: str = ""
    closest_t: float = math.nan
    inside_domain_s: float = 0.0


class ShipSlots:
    """The ships the live guidance avoids: ``n_slots`` moving circles after the scenario's obstacles.

    Attributes:
        n_slots: how many ships are avoided at once (the nearest).
        first: the first slot's obstacle index in the guidance.
        period: [s] the guidance period (time spent inside a domain counts in ticks).
    """

    def __init__(self, scenario: Scenario, n_slots: int, period: float) -> None:
        """Slots for ``scenario`` (its obstacles first, then the slots, parked)."""
        self.n_slots = n_slots
        self.first = len(scenario.obstacles)
        self.period = period
        centre = scenario.initial_positions().mean(axis=0)
        self._park = [(float(centre[0]) + PARK_RANGE_M, float(centre[1]) + PARK_SPACING_M * k)
                      for k in range(n_slots)]
        self._occupant: list[Hashable | None] = [None] * n_slots
        self._freed_at: list[int] = [-1] * n_slots  # the tick each slot was left
        self._tick = 0
        self._seen: dict[Hashable, _Seen] = {}
        self._left_out = 0
        #: ``(slot, ship)`` of the ships in the slots at the last :meth:`update`.
        self.current: list[tuple[int, Ship]] = []

    def guided(self, scenario: Scenario) -> Scenario:
        """``scenario`` with the slots added after its obstacles, parked (what the guidance is built on)."""
        parked = tuple(Obstacle(centre=p, radius=1.0, influence_radius=0.0) for p in self._park)
        return dataclasses.replace(scenario, obstacles=tuple(scenario.obstacles) + parked)

    def update(self, ships: Mapping[Hashable, Ship], positions: np.ndarray, names: list[str],
               t: float) -> list[str]:
        """Give the nearest ships slots at fleet time ``t``; the operator's lines for what changed.

        Args:
            ships: the traffic picture now, by a key of each ship (its MMSI).
            positions: (N, 2) [m] the vessels in the formation (none: slots kept).
            names: their names.
            t: [s] fleet time.
        """
        self._tick += 1
        events = []
        # Each ship's range to every vessel, once: the ranking and the closest approach read it.
        gaps = {key: np.hypot(positions[:, 0] - ship.position[0], positions[:, 1] - ship.position[1])
                for key, ship in ships.items()} if len(positions) else {}
        if len(positions):
            # Nearest first: range to the nearest vessel less the ship's safe domain.
            ranked = sorted(ships, key=lambda key: (float(gaps[key].min()) - ships[key].domain, str(key)))
        else:
            ranked = [key for key in self._occupant if key is not None and key in ships]
        wanted = set(ranked[:self.n_slots])
        for k, key in enumerate(self._occupant):
            if key is not None and key not in wanted:
                gone = "out of the picture" if key not in ships else "no longer among the nearest"
                events.append(f"AIS: {self._seen[key].ship.name} {gone}, slot {k + 1} free")
                self._occupant[k], self._freed_at[k] = None, self._tick
        for key in ranked[:self.n_slots]:
            if key in self._occupant:
                continue
            free = [k for k, o in enumerate(self._occupant) if o is None and self._freed_at[k] < self._tick]
            if not free:
                continue  # a slot left this tick: the ship takes one next tick
            k = free[0]
            self._occupant[k] = key
            ship = ships[key]
            if key not in self._seen:
                self._seen[key] = _Seen(key=key, ship=ship)
            events.append(f"AIS: {ship.name} avoided as slot {k + 1} (length {ship.length:g} m, safe "
                          f"domain {ship.domain:g} m, {ship.speed:.1f} m/s on "
                          f"{math.degrees(ship.course) % 360.0:.0f} deg)")
        left_out = max(len(ships) - self.n_slots, 0)
        if left_out != self._left_out:
            if left_out:
                events.append(f"AIS: {len(ships)} ships heard, the {left_out} farthest not avoided "
                              f"(ais_slots = {self.n_slots})")
            self._left_out = left_out
        self.current = []
        for k, key in enumerate(self._occupant):
            if key is None:
                continue
            ship, seen = ships[key], self._seen[key]
            seen.ship = ship
            self.current.append((k, ship))
            seen.track.append((t, float(ship.position[0]), float(ship.position[1])))
            if len(positions):
                i = int(np.argmin(gaps[key]))
                nearest = float(gaps[key][i])
                if nearest < seen.closest:
                    seen.closest, seen.closest_vessel, seen.closest_t = nearest, names[i], t
                if nearest < ship.domain:
                    seen.inside_domain_s += self.period
        return events

    def place(self, guidance: Guidance, t: float) -> None:
        """Put every slot where its ship is at ``t`` (an empty one parked) in ``guidance``."""
        placed = dict(self.current)
        for k in range(self.n_slots):
            ship = placed.get(k)
            if ship is None:
                guidance.move_circle(self.first + k, self._park[k], (0.0, 0.0), radius=1.0,
                                     safe_distance=1.0, time=t)
                continue
            velocity = (ship.speed * math.cos(ship.course), ship.speed * math.sin(ship.course))
            # A domain is at least the hull (the AIS picture and [[traffic]] see to it); a
            # source that does not is not let stop the session.
            hull = max(ship.hull_radius, 1e-3)
            guidance.move_circle(self.first + k, ship.position, velocity, radius=hull,
                                 safe_distance=max(ship.domain, hull), time=t)

    def record(self) -> dict[str, Any]:
        """What the session log keeps (``meta["live"]["ais"]``): every ship avoided, with its track."""
        ships = []
        for seen in self._seen.values():
            s = seen.ship
            ships.append({
                "key": str(seen.key), "name": s.name, "length_m": s.length, "beam_m": s.beam,
                "safe_domain_m": s.domain, "hull_radius_m": s.hull_radius,
                "closest_m": seen.closest if math.isfinite(seen.closest) else None,
                "closest_vessel": seen.closest_vessel or None,
                "closest_t_s": seen.closest_t if math.isfinite(seen.closest_t) else None,
                "inside_domain_s": seen.inside_domain_s,
                "track": [list(row) for row in seen.track]})
        return {"slots": self.n_slots, "ships": ships}


def heard_traffic(ais: Mapping[str, Any], time: np.ndarray, positions: np.ndarray,
                  first: int) -> tuple[list[dict[str, Any]], np.ndarray, np.ndarray, list[dict[str, Any]]]:
    """A session's AIS ships as a log's traffic, so that its chart, metrics and report show them.

    Each ship that was avoided becomes a moving circle of its hull's radius
    and its safe domain, sailing the track of its reports (a ``track``
    obstacle, as ``[[traffic]]`` with a timed track), and a traffic record
    naming that obstacle; the encounters are then assessed as an offline
    run's (:func:`musv.encounters.assess_encounters`).

    Only the time the ship was heard is known: outside its first and last
    report its centre is NaN and its distance from every vessel infinite, so
    that no closest approach, encounter or clearance is drawn from where it
    was not.

    Args:
        ais: ``meta["live"]["ais"]`` (:meth:`ShipSlots.record`).
        time: (T,) [s] the session log's sample times.
        positions: (T, N, 2) [m] the vessels' positions at them.
        first: the number of obstacles the log has before the ships.

    Returns:
        ``(specs, centres, distance, traffic)``: the ships' obstacle fields,
        ``(T, S, 2)`` centres, ``(T, N, S)`` distances from each vessel to each
        hull's circle [m], and their traffic records (obstacles ``first`` on).
    """
    specs: list[dict[str, Any]] = []
    traffic: list[dict[str, Any]] = []
    centres, distance = [], []
    for ship in ais.get("ships", ()):
        track = np.asarray(ship["track"], dtype=float).reshape(-1, 3)
        heard = (time >= track[0, 0]) & (time <= track[-1, 0]) if len(track) else np.zeros(time.shape, bool)
        if not heard.any():
            continue  # avoided between two samples of the log: nothing to draw or assess
        hull, domain = float(ship["hull_radius_m"]), float(ship["safe_domain_m"])
        obstacle = Obstacle(centre=(float(track[0, 1]), float(track[0, 2])), radius=hull,
                            influence_radius=max(domain - hull, 0.0),
                            track=tuple((float(t), float(x), float(y)) for t, x, y in track))
        at = obstacle.centre_at(time).T  # (T, 2): the track's interpolation, at every sample at once
        at[~heard] = np.nan
        gap = np.hypot(positions[..., 0] - at[:, None, 0], positions[..., 1] - at[:, None, 1]) - hull
        gap[~heard] = np.inf
        specs.append(dataclasses.asdict(obstacle))
        centres.append(at)
        distance.append(gap)
        traffic.append({"name": ship["name"], "obstacle": first + len(traffic), "length": ship["length_m"],
                        "beam": ship["beam_m"], "domain": domain, "hull_radius": hull, "source": "ais",
                        "key": ship["key"]})
    n, steps = positions.shape[1], time.shape[0]
    return (specs, np.stack(centres, axis=1) if centres else np.zeros((steps, 0, 2)),
            np.stack(distance, axis=2) if distance else np.zeros((steps, n, 0)), traffic)
