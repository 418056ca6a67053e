"""Ships placed while the guidance runs (``Guidance.move_circle``, ``musv.bridges.ship_slots``).

A circle placed where a ship is plans as the scenario's own ``[[traffic]]``
ship does, and the live bridge avoids the ships of an AIS picture without
building a new guidance.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from musv.fleet import FleetState
from musv.guidance import Guidance
from musv.obstacles import Obstacle
from musv.scenario import load_scenario
from musv.traffic import Ship, with_traffic

ROOT = Path(__file__).resolve().parents[1]
CROSSING = ROOT / "scenarios" / "examples" / "crossing-vessel.toml"
#: Crossing the fleet's course from port to starboard, to meet it about 200 s out (the
#: fleet makes about 0.36 m/s along x under NSB and 0.9 m/s under ANSB).
SHIPS = {method: Ship(name="MV Test", length=7.5, beam=2.8, domain=16.0, position=(x, 140.0),
                      course=-math.pi / 2, speed=0.7) for method, x in (("nsb", 72.0), ("ansb", 190.0))}


def _without_traffic(scenario):  # noqa: ANN001, ANN202
    """The example's fleet and obstacles, without its ship (it is added back as a Ship)."""
    keep = tuple(o for k, o in enumerate(scenario.obstacles) if k not in scenario.traffic_obstacles())
    return dataclasses.replace(scenario, obstacles=keep, traffic=(), traffic_at=0)


def _sail(guidance: Guidance, scenario, steps: int, dt: float, *, place=None):  # noqa: ANN001, ANN202
    """A kinematic loop through ``Guidance.step`` (levels on), ``place(t)`` before each step."""
    positions = scenario.initial_positions()
    headings, speeds = scenario.initial_headings(), np.zeros(scenario.n_vessels)
    fleet = FleetState(positions, headings, speeds, time=0.0)
    memory = guidance.initial_memory(fleet)
    plans = []
    for k in range(steps):
        t = k * dt
        if place is not None:
            place(t)
        fleet = FleetState(positions, headings, speeds, time=t)
        out, memory = guidance.step(fleet, memory, levels=k % 2 == 0)
        plans.append(out.velocity)
        headings, speeds = out.heading, out.speed
        positions = positions + dt * speeds[:, None] * np.column_stack([np.cos(headings), np.sin(headings)])
    return np.array(plans), positions


@pytest.mark.parametrize("method", ["nsb", "ansb"])
def test_a_circle_placed_where_the_ship_is_plans_as_the_ship_itself(method: str) -> None:
    """Against the scenario with the ship as ``[[traffic]]``: the same plans, step after step."""
    base = _without_traffic(load_scenario(CROSSING))
    base = dataclasses.replace(base, guidance=dataclasses.replace(base.guidance, method=method))
    ship = SHIPS[method]
    with_ship = with_traffic(base, (ship,))
    q = with_ship.traffic_at
    # The same stack with a parked circle in the ship's place, moved by hand each step.
    parked = dataclasses.replace(with_ship, obstacles=tuple(
        Obstacle(centre=(1.0e6, 0.0), radius=1.0) if k == q else o
        for k, o in enumerate(with_ship.obstacles)))
    reference, placed = Guidance.from_scenario(with_ship), Guidance.from_scenario(parked)
    velocity = (ship.speed * math.cos(ship.course), ship.speed * math.sin(ship.course))

    def place(t: float) -> None:
        # A report every 10 s, each from where the ship is then (as AIS gives it).
        if round(t, 9) % 10.0 == 0.0:
            centre = (ship.position[0] + velocity[0] * t, ship.position[1] + velocity[1] * t)
            placed.move_circle(q, centre, velocity, radius=ship.hull_radius, safe_distance=ship.domain,
                               time=t)

    want, end_want = _sail(reference, with_ship, 400, 1.0)
    got, end_got = _sail(placed, parked, 400, 1.0, place=place)
    # The ship's centre comes out of a different sum (start + v t against the report's
    # place), so the two agree to rounding, not bit for bit.
    assert np.abs(got - want).max() < 1e-9
    assert np.abs(end_got - end_want).max() < 1e-6
    # And the ship was met: some plan differs from the guidance that never saw it.
    unseen, _ = _sail(Guidance.from_scenario(parked), parked, 400, 1.0)
    assert np.abs(unseen - want).max() > 0.1


def test_a_placed_circle_is_refused_when_it_is_not_a_circle_or_its_sizes_are_wrong() -> None:
    s = _without_traffic(load_scenario(CROSSING))
    g = Guidance.from_scenario(s)
    with pytest.raises(ValueError, match="radius <= safe_distance"):
        g.move_circle(0, (0.0, 0.0), (0.0, 0.0), radius=5.0, safe_distance=4.0, time=0.0)
    with pytest.raises(ValueError, match="not a circle"):
        g.move_circle(len(s.obstacles), (0.0, 0.0), (0.0, 0.0), radius=1.0, safe_distance=2.0, time=0.0)


# ---------------------------------------------------------------- the live bridge, with AIS


def _crossing_ship(scenario, meet_at: float = 100.0, speed: float = 2.0) -> Ship:  # noqa: ANN001
    """A ship crossing the fleet's course from starboard to meet its centre about ``meet_at`` s out."""
    centre = scenario.initial_positions().mean(axis=0)
    goal = np.asarray(scenario.target, dtype=float)
    course = math.atan2(*(goal - centre)[::-1])
    meet = centre + (goal - centre) * min(1.0, 1.2 * meet_at / np.linalg.norm(goal - centre))
    starboard = np.array([math.cos(course + math.pi / 2), math.sin(course + math.pi / 2)])
    start = meet + starboard * speed * meet_at
    return Ship(name="MV Crossing", length=20.0, beam=6.0, domain=40.0,
                position=(float(start[0]), float(start[1])), course=course - math.pi / 2, speed=speed)


def test_the_bridge_avoids_a_ship_heard_on_ais_as_the_offline_run_avoids_its_traffic(tmp_path: Path) -> None:
    pyais = pytest.importorskip("pyais")
    from live_support import ORIGIN, closed_loop, short_scenario

    from musv.bridges.ais import KNOT, AisPicture
    from musv.bridges.mavlink.geo import GeoOrigin
    from musv.scenario.schema import LiveSpec
    from musv.simulate import simulate

    s = short_scenario(tmp_path)
    ship = _crossing_ship(s)
    lat, lon, alt = (float(v) for v in ORIGIN.split(","))
    origin = GeoOrigin(lat_deg=lat, lon_deg=lon, alt_m=alt)
    config = LiveSpec(origin=(lat, lon, alt), ais_port=10110, ais_slots=2)
    picture = AisPicture(origin, max_age_s=10.0)
    velocity = np.array([ship.speed * math.cos(ship.course), ship.speed * math.sin(ship.course)])
    sent = {"next": 0.0}
    guidances = set()

    def ships(t: float) -> dict:
        # A class A report every 2 s while the ship is within 400 s of its start, then silence.
        while sent["next"] <= t and sent["next"] <= 400.0:
            north, east = np.asarray(ship.position) + velocity * sent["next"]
            la, lo = origin.to_geodetic(float(north), float(east))
            for line in pyais.encode_dict({"type": 1, "mmsi": 257000009, "lat": la, "lon": lo,
                                           "speed": ship.speed / KNOT,
                                           "course": math.degrees(ship.course) % 360.0, "heading": 511},
                                          sentence_type="VDM"):
                picture.feed(line, sent["next"])
            sent["next"] += 2.0
        return picture.by_mmsi(t)

    def on_tick(bridge, t: float) -> None:  # noqa: ANN001
        guidances.add(id(bridge._plan.guidance))

    result = closed_loop(s, config, t_end=1000.0, ships=ships, on_tick=on_tick)
    bridge = result.bridge
    log = bridge.session_log()
    # One guidance throughout: the ship came and went without a new stack or a fresh memory.
    assert guidances == {id(bridge._full)}
    assert log.completed
    assert "avoid_ais_1" in log.labels and "avoid_ais_2" in log.labels
    texts = [text for _, text in bridge.events]
    assert any("MMSI 257000009 avoided as slot 1" in text for text in texts)
    assert any("MMSI 257000009 out of the picture, slot 1 free" in text for text in texts)
    (record,) = log.meta["live"]["ais"]["ships"]
    assert record["safe_domain_m"] == 40.0 and record["track"][0][0] == pytest.approx(0.0, abs=1.0)
    # What the offline simulation gives with the same ship as [[traffic]]: the closest approach
    # to its centre, within docs/live.md's band for the loopback run (0.5 m on clearances).
    offline = simulate(with_traffic(s, (ship,)))
    k = offline.traffic[0]["obstacle"]
    centres = offline.obstacle_centres[:, k]
    offline_closest = float(np.hypot(*(offline.positions - centres[:, None]).transpose(2, 0, 1)).min())
    assert record["closest_m"] == pytest.approx(offline_closest, abs=0.5)
    # The session's log has the ship as its traffic, as it was heard: its encounters are
    # assessed as the offline run's are (the same class for each vessel, the closest
    # approach within the loopback band), and its chart draws its track.
    from musv.encounters import assess_encounters
    from musv.output.plots import plot_paths

    (heard,) = log.traffic
    assert heard["source"] == "ais" and heard["name"] == record["name"]
    centres_heard = log.obstacle_centres[:, heard["obstacle"]]
    span = (log.time >= record["track"][0][0]) & (log.time <= record["track"][-1][0])
    assert np.isfinite(centres_heard[span]).all() and np.isnan(centres_heard[~span]).all()
    live_encounters, offline_encounters = assess_encounters(log), assess_encounters(offline)
    assert len(live_encounters) == len(offline_encounters) == s.n_vessels
    assert any(e["class"] != "no-risk" for e in offline_encounters)  # a ship in the fleet's way
    for got, expected in zip(live_encounters, offline_encounters, strict=True):
        assert got["class"] == expected["class"]
        assert got["closest_m"] == pytest.approx(expected["closest_m"], abs=0.5)
    fig = plot_paths(log)
    assert f"{record['name']}'s track" in [line.get_label() for line in fig.axes[0].get_lines()]
    # The ship was in the fleet's way: a fleet that does not hear it sails nearer its place.
    unheard = simulate(s)
    times = unheard.time[:, None]
    track = np.asarray(ship.position) + velocity * times
    unheard_closest = float(np.hypot(*(unheard.positions - track[:, None]).transpose(2, 0, 1)).min())
    assert unheard_closest < offline_closest - 5.0


def test_musv_lives_network_loop_reads_ais_on_udp_and_avoids_the_ship(tmp_path: Path) -> None:
    """``[live] ais_port``: sentences sent to the port reach the guidance as a ship in a slot."""
    import socket

    pyais = pytest.importorskip("pyais")
    from live_support import ORIGIN, SimConnection, rover_sims, short_scenario

    from musv.bridges.ais import AisPicture, AisUdp
    from musv.bridges.mavlink.geo import GeoOrigin
    from musv.bridges.mavlink.live import Bridge
    from musv.bridges.mavlink.session import _Link, _Session

    s = short_scenario(tmp_path)
    lat, lon, alt = (float(v) for v in ORIGIN.split(","))
    origin = GeoOrigin(lat_deg=lat, lon_deg=lon, alt_m=alt)
    receiver = AisUdp(AisPicture(origin), host="127.0.0.1", port=0)
    config = dataclasses.replace(s.live, origin=(lat, lon, alt), ais_port=receiver.address[1])
    # A ship lying stopped 50 m ahead of the fleet's centre on its course (its safe domain 40 m).
    centre = s.initial_positions().mean(axis=0)
    ahead = centre + 50.0 * (np.asarray(s.target) - centre) / np.linalg.norm(np.asarray(s.target) - centre)
    la, lo = origin.to_geodetic(float(ahead[0]), float(ahead[1]))
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    lines = pyais.encode_dict({"type": 1, "mmsi": 257000077, "lat": la, "lon": lo, "speed": 0.0,
                               "course": 0.0, "heading": 511}, sentence_type="VDM")
    sims = rover_sims(s, armed=True)
    session: list[_Session] = []
    conn = SimConnection(sims, lambda: session[0].now())
    link = _Link(address="sim", connection=conn, vessels=list(range(5)))
    bridge = Bridge(s, config)
    session.append(_Session(bridge, [link], speedup=20.0, wait=30.0, max_time=1e9, out=tmp_path, arm=False,
                            guided=False, save_every=1e9,
                            events=(tmp_path / "events.log").open("w", buffering=1), ais=receiver))
    run = session[0]

    def stop() -> bool:
        # A report every few steps, as a receiver passes them on (the picture keeps 60 s).
        if bridge.n_steps % 10 == 0:
            sender.sendto(("\r\n".join(lines) + "\r\n").encode(), receiver.address)
        return bridge.started_at is not None and bridge.session_time >= 100.0

    run.run(stop)
    run.events.close()
    log = bridge.session_log(meta=run._meta())
    sender.close()
    receiver.close()
    assert run.ais_sentences >= 1 and log.meta["live"]["ais_receiver"]["ignored"] == 0
    assert "AIS: MMSI 257000077 avoided as slot 1" in (tmp_path / "events.log").read_text()
    column = log.labels.index("avoid_ais_1")
    assert log.active[:, :, column].any()  # the fleet came within its domain and avoided it
    (record,) = log.meta["live"]["ais"]["ships"]
    assert record["closest_m"] < record["safe_domain_m"]



def test_a_heard_ship_joins_the_log_where_and_while_it_was_heard() -> None:
    # Two vessels at rest, a ship heard from t = 10 s to t = 20 s sailing 1 m/s along y:
    # its centre is the track's between reports and unknown (NaN) outside, its distance
    # from each vessel |p - c| less the hull's radius, and infinite where it is unknown.
    from musv.bridges.ship_slots import heard_traffic

    time = np.arange(0.0, 31.0, 5.0)  # 0, 5, ..., 30
    positions = np.broadcast_to(np.array([[0.0, 0.0], [30.0, 0.0]]), (len(time), 2, 2))
    record = {"ships": [
        {"key": "1", "name": "MMSI 1", "length_m": 10.0, "beam_m": 4.0, "safe_domain_m": 25.0,
         "hull_radius_m": 5.0, "track": [[10.0, 0.0, 40.0], [14.0, 0.0, 44.0], [20.0, 0.0, 50.0]]},
        {"key": "2", "name": "MMSI 2", "length_m": 10.0, "beam_m": 4.0, "safe_domain_m": 25.0,
         "hull_radius_m": 5.0, "track": [[21.0, 0.0, 0.0]]}]}  # between two samples: left out
    specs, centres, distance, traffic = heard_traffic(record, time, positions, first=3)
    assert len(specs) == len(traffic) == 1 and centres.shape == (7, 1, 2) and distance.shape == (7, 2, 1)
    assert traffic[0]["obstacle"] == 3 and traffic[0]["source"] == "ais" and traffic[0]["domain"] == 25.0
    heard = (time >= 10.0) & (time <= 20.0)
    np.testing.assert_allclose(centres[heard, 0], [[0.0, 40.0], [0.0, 45.0], [0.0, 50.0]])
    assert np.isnan(centres[~heard]).all()
    np.testing.assert_allclose(distance[heard, 0, 0], [35.0, 40.0, 45.0])  # straight north of vessel 1
    np.testing.assert_allclose(distance[heard, 1, 0], np.hypot(30.0, [40.0, 45.0, 50.0]) - 5.0)
    assert np.isinf(distance[~heard]).all()
    ship = Obstacle(**{k: tuple(map(tuple, v)) if k == "track" else v for k, v in specs[0].items()})
    assert ship.radius == 5.0 and ship.safe_distance == 25.0
    np.testing.assert_allclose(ship.centre_at(17.0), [0.0, 47.0])
    _, none, far, _ = heard_traffic({"ships": []}, time, positions, first=0)
    assert none.shape == (7, 0, 2) and far.shape == (7, 2, 0)
