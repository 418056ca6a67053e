"""Ships in traffic: CPA/TCPA, the COLREG classes of DNV's definitions, the vessel's action, the report."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from musv.encounters import assess_encounters, encounter_text
from musv.exceptions import ScenarioError
from musv.log import SimLog
from musv.metrics import compute_metrics
from musv.obstacles import Obstacle
from musv.scenario import load_scenario
from musv.simulate import simulate
from musv.traffic import (
    Encounter,
    Ship,
    classify,
    closest_point_of_approach,
    relative_bearings,
    vessel_action,
    with_traffic,
)

FLEET = """
[mission]
target_m = [300.0, 0.0]

[[vessel]]
position_m = [0.0, 0.0]
"""

SHIP = """
[[traffic]]
name = "MV Test"
length_m = 8.0
beam_m = 3.0
position_m = [150.0, 100.0]
course_deg = -90.0
speed_mps = 0.7
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "traffic.toml"
    path.write_text(text, encoding="utf-8")
    return path


# --- the closest point of approach -------------------------------------------------------------


def test_cpa_hand_values():
    # Straight at the own ship at 1 m/s from 10 m ahead: it arrives in 10 s.
    dcpa, tcpa = closest_point_of_approach(np.array([10.0, 0.0]), np.array([-1.0, 0.0]))
    assert (float(dcpa), float(tcpa)) == pytest.approx((0.0, 10.0))
    # 5 m to starboard of that line at 2 m/s: it passes 5 m off in 5 s.
    dcpa, tcpa = closest_point_of_approach(np.array([10.0, 5.0]), np.array([-2.0, 0.0]))
    assert (float(dcpa), float(tcpa)) == pytest.approx((5.0, 5.0))
    # Opening: the closest approach is past (negative TCPA), 3-4-5.
    dcpa, tcpa = closest_point_of_approach(np.array([3.0, 4.0]), np.array([0.0, 1.0]))
    assert (float(dcpa), float(tcpa)) == pytest.approx((3.0, -4.0))
    # No relative motion: the range holds.
    dcpa, tcpa = closest_point_of_approach(np.array([3.0, 4.0]), np.array([0.0, 0.0]))
    assert (float(dcpa), float(tcpa)) == (5.0, 0.0)


coordinate = st.floats(-500.0, 500.0, allow_nan=False)
speed_component = st.floats(-8.0, 8.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(rx=coordinate, ry=coordinate, wx=speed_component, wy=speed_component)
def test_cpa_is_the_least_range_a_line_search_finds(rx, ry, wx, wy):
    """DCPA/TCPA against a numerical minimisation of the range over time (shares nothing)."""
    r, w = np.array([rx, ry]), np.array([wx, wy])
    dcpa, tcpa = closest_point_of_approach(r, w)
    if np.hypot(wx, wy) < 1e-3:
        return  # too slow to place a closest time; the range barely moves
    # The closest time is within |r| / |w| of now (the range cannot fall faster than |w|).
    reach = float(np.hypot(rx, ry) / np.hypot(wx, wy)) + 10.0
    found = minimize_scalar(lambda t: float(np.hypot(*(r + t * w))), bounds=(-reach, reach),
                            method="bounded", options={"xatol": 1e-9})
    assert float(dcpa) <= found.fun + 1e-9
    assert float(dcpa) == pytest.approx(found.fun, abs=1e-4)
    # The range at TCPA is DCPA, and it is the least within a second either side.
    assert float(np.hypot(*(r + float(tcpa) * w))) == pytest.approx(float(dcpa), abs=1e-9)
    for dt in (-1.0, 1.0):
        assert np.hypot(*(r + (float(tcpa) + dt) * w)) >= float(dcpa) - 1e-9


def test_cpa_broadcasts_over_samples():
    r = np.array([[10.0, 0.0], [10.0, 5.0]])
    w = np.array([[-1.0, 0.0], [-2.0, 0.0]])
    dcpa, tcpa = closest_point_of_approach(r, w)
    assert dcpa.shape == tcpa.shape == (2,)
    assert dcpa.tolist() == pytest.approx([0.0, 5.0]) and tcpa.tolist() == pytest.approx([10.0, 5.0])


# --- bearings and classes ------------------------------------------------------------------------


def dnv_bearings(own: tuple[float, float], own_heading: float, ship: tuple[float, float],
                 ship_heading: float) -> tuple[float, float]:
    """The traffic generator's ``calculate_relative_bearing``, written out as it is (north, east)."""
    n_o, e_o = own
    n_t, e_t = ship
    if e_o == e_t:
        bng = 0.0 if n_o <= n_t else math.pi
    elif e_o < e_t:
        a = math.atan(abs(n_t - n_o) / abs(e_t - e_o))
        bng = math.pi / 2 - a if n_o <= n_t else math.pi / 2 + a
    else:
        a = math.atan(abs(n_t - n_o) / abs(e_t - e_o))
        bng = 3 * math.pi / 2 + a if n_o <= n_t else 3 * math.pi / 2 - a
    beta = bng - own_heading
    while beta < 0:
        beta += 2 * math.pi
    while beta >= 2 * math.pi:
        beta -= 2 * math.pi
    alpha = bng + math.pi - ship_heading
    while alpha < -math.pi:
        alpha += 2 * math.pi
    while alpha >= math.pi:
        alpha -= 2 * math.pi
    return beta, alpha


@settings(max_examples=300, deadline=None)
@given(own=st.tuples(coordinate, coordinate), ship=st.tuples(coordinate, coordinate),
       own_heading=st.floats(-math.pi, math.pi), ship_heading=st.floats(-math.pi, math.pi))
def test_bearings_are_the_traffic_generators(own, ship, own_heading, ship_heading):
    if math.dist(own, ship) < 1e-6:
        return
    beta, alpha = relative_bearings(np.array(own), own_heading, np.array(ship), ship_heading)
    ref_beta, ref_alpha = dnv_bearings(own, own_heading, ship, ship_heading)
    # Compared as angles (the same direction), wrapped to where each function puts it.
    assert math.cos(beta - ref_beta) == pytest.approx(1.0, abs=1e-12)
    assert math.cos(alpha - ref_alpha) == pytest.approx(1.0, abs=1e-12)
    assert 0.0 <= beta < 2 * math.pi and -math.pi <= alpha < math.pi


# Own ship at the origin heading along x (north); the ship placed and headed by hand.
HAND = [
    ("head-on", (100.0, 0.0), math.pi, Encounter.HEAD_ON),
    ("crossing from starboard", (100.0, 100.0), -math.pi / 2, Encounter.CROSSING_GIVE_WAY),
    ("crossing from port", (100.0, -100.0), math.pi / 2, Encounter.CROSSING_STAND_ON),
    ("overtaking it", (50.0, 0.0), 0.0, Encounter.OVERTAKING_GIVE_WAY),
    ("overtaken by it", (-50.0, 0.0), 0.0, Encounter.OVERTAKING_STAND_ON),
    ("abeam to port, heading away", (0.0, -100.0), -math.pi / 2, Encounter.NO_RISK),
    # Reciprocal courses 12 m apart, each 6.8 deg off the other's bow (beyond the 5 deg of
    # head-on): by DNV's definitions they pass port to port, no risk of collision.
    ("ahead to port, passing port to port", (100.0, -12.0), math.pi, Encounter.NO_RISK),
    ("ahead to starboard, passing starboard to starboard", (100.0, 12.0), math.pi, Encounter.NO_RISK),
]


@pytest.mark.parametrize(("what", "where", "heading", "expected"), HAND, ids=[h[0] for h in HAND])
def test_hand_geometries_get_their_class(what, where, heading, expected):
    beta, alpha = relative_bearings(np.zeros(2), 0.0, np.array(where), heading)
    assert classify(beta, alpha) is expected


@settings(max_examples=500, deadline=None)
@given(own=st.tuples(coordinate, coordinate), ship=st.tuples(coordinate, coordinate),
       own_heading=st.floats(-math.pi, math.pi), ship_heading=st.floats(-math.pi, math.pi))
def test_the_ship_sees_the_reciprocal_class(own, ship, own_heading, ship_heading):
    """The definitions are reciprocal: who gives way to whom swaps with the point of view."""
    if math.dist(own, ship) < 1e-6:
        return

    def settled(a, b, c, d):
        """The class seen from a at heading b of c at heading d; None on a sector's edge."""
        beta, alpha = relative_bearings(np.array(a), b, np.array(c), d)
        step = (-1e-7, 1e-7)
        near = {classify((beta + db) % (2 * math.pi), alpha + da) for db in step for da in step}
        return near.pop() if len(near) == 1 else None

    seen = settled(own, own_heading, ship, ship_heading)
    back = settled(ship, ship_heading, own, own_heading)
    if seen is None or back is None:
        return  # on the edge of a sector: the two views' round-off may fall either side
    swap = {Encounter.OVERTAKING_GIVE_WAY: Encounter.OVERTAKING_STAND_ON,
            Encounter.CROSSING_GIVE_WAY: Encounter.CROSSING_STAND_ON}
    swap.update({v: k for k, v in swap.items()})
    assert back is swap.get(seen, seen)


def test_class_labels_are_the_generators_names():
    assert [e.label for e in Encounter] == ["no-risk", "head-on", "overtaking-give-way",
                                            "overtaking-stand-on", "crossing-give-way", "crossing-stand-on"]
    assert {e for e in Encounter if e.gives_way} == {Encounter.HEAD_ON, Encounter.OVERTAKING_GIVE_WAY,
                                                      Encounter.CROSSING_GIVE_WAY}


# --- the vessel's action -------------------------------------------------------------------------


def test_actions_by_hand():
    deg = np.radians
    one = np.ones(5)
    assert vessel_action(deg([0.0, 5.0, 20.0, 35.0, 10.0]), one) == ("starboard", pytest.approx(deg(35.0)))
    assert vessel_action(deg([90.0, 80.0, 60.0, 70.0, 90.0]), one) == ("port", pytest.approx(-deg(30.0)))
    assert vessel_action(deg([0.0, 3.0, -4.0, 2.0, 0.0]), one)[0] == "held course"
    assert vessel_action(np.zeros(5), np.array([1.0, 0.8, 0.3, 0.2, 0.6]))[0] == "slowed"
    # Backing (a kinematic vessel's heading is its velocity's): slowed, not a half turn to port.
    assert vessel_action(deg([0.0, 0.0, -178.0, 175.0, 0.0]), one) == ("slowed", 0.0)
    # The first manoeuvre decides, not the return to the course after it.
    assert vessel_action(deg([0.0, 20.0, 30.0, 0.0, -40.0]), one) == ("starboard", pytest.approx(deg(30.0)))
    # Across the +-180 deg seam: a 20 deg turn to starboard.
    assert vessel_action(deg([170.0, 180.0, -170.0]), np.ones(3))[1] == pytest.approx(deg(20.0))


# --- scenario files ------------------------------------------------------------------------------


def test_a_ship_is_read_and_sailed_as_the_last_moving_obstacle(tmp_path):
    s = load_scenario(write(tmp_path, FLEET + """
[[obstacles]]
centre_m = [100.0, -50.0]
radius_m = 5.0
""" + SHIP))
    (ship,) = s.traffic
    assert (ship.name, ship.length, ship.beam) == ("MV Test", 8.0, 3.0)
    assert ship.domain == 16.0  # two lengths, the default
    assert ship.course == pytest.approx(-math.pi / 2)
    assert s.traffic_obstacles() == (1,)
    circle = s.obstacles[1]
    assert circle.radius == pytest.approx(0.5 * math.hypot(8.0, 3.0))
    assert circle.safe_distance == pytest.approx(16.0)
    assert circle.velocity == pytest.approx((0.0, -0.7))
    assert circle.centre_at(100.0) == pytest.approx([150.0, 30.0])


def test_a_ship_on_a_track(tmp_path):
    s = load_scenario(write(tmp_path, FLEET + """
[[traffic]]
length_m = 10.0
beam_m = 4.0
safe_domain_m = 30.0
track = [[0.0, 200.0, 50.0], [100.0, 100.0, 50.0]]
"""))
    (ship,) = s.traffic
    assert ship.name == "ship 1"
    assert s.obstacles[0].centre_at(50.0) == pytest.approx([150.0, 50.0])
    assert s.obstacles[0].safe_distance == pytest.approx(30.0)


BAD = [
    ("traffic[0].length_m", "expected a number", SHIP.replace("length_m = 8.0\n", "")),
    ("traffic[0].beam_m", "at most length_m", SHIP.replace("beam_m = 3.0", "beam_m = 9.0")),
    ("traffic[0].safe_domain_m", "expected a number >= 4.27",
     SHIP.replace("speed_mps = 0.7", "speed_mps = 0.7\nsafe_domain_m = 3.0")),
    ("traffic[0].track", "a track replaces", SHIP + "track = [[0.0, 1.0, 2.0], [1.0, 2.0, 3.0]]\n"),
    ("traffic[0].course_deg", "expected a number", SHIP.replace("course_deg = -90.0", 'course_deg = "west"')),
    ("traffic[0].speed_mps", "expected a number >= 0", SHIP.replace("speed_mps = 0.7", "speed_mps = -1.0")),
    ("traffic[0].heading_deg", "", SHIP + "heading_deg = 10.0\n"),
]


@pytest.mark.parametrize(("field", "fragment", "text"), BAD, ids=[b[0] + ":" + b[1] for b in BAD])
def test_each_mistake_names_the_ship_and_the_field(tmp_path, field, fragment, text):
    path = write(tmp_path, FLEET + text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.field == field
    assert fragment in str(info.value)
    assert str(path) in str(info.value)


def test_a_scenario_built_in_code_keeps_ships_and_obstacles_together(tmp_path):
    s = load_scenario(write(tmp_path, FLEET))
    ship = Ship(name="tug", length=6.0, beam=2.5, domain=12.0, position=(100.0, 0.0), course=math.pi,
                speed=1.0)
    both = with_traffic(s, (ship,))
    assert both.traffic == (ship,) and both.obstacles[-1] == ship.obstacle()
    assert both.traffic_obstacles() == (len(s.obstacles),)
    # More ships go after the first ones, before any obstacle added since.
    extra = dataclasses.replace(both, obstacles=both.obstacles + (Obstacle(centre=(50.0, 50.0), radius=2.0),))
    tug2 = dataclasses.replace(ship, name="tug 2", position=(200.0, 0.0))
    three = with_traffic(extra, (tug2,))
    assert [three.obstacles[k] for k in three.traffic_obstacles()] == [ship.obstacle(), tug2.obstacle()]
    assert three.obstacles[-1].centre == (50.0, 50.0)
    with pytest.raises(ValueError, match="traffic ships must be obstacles"):
        type(s)(name="x", vessels=s.vessels, target=s.target, traffic=(ship,))


# --- a run's encounters --------------------------------------------------------------------------


#: Five kinematic USVs in a pentagon; a ship crosses their course from starboard.
CROSSING = """
[mission]
target_m = [400.0, 0.0]

[formation]
shape = "polygon"
size_m = 15.0

[guidance]
task_set = "barycentre"

[guidance.target_reaching]
regulation_radius_m = 70.0

[guidance.collision_avoidance]
vessel_safe_distance_m = 5.0

[fleet]
v_max_mps = 1.0
""" + "".join(f"[[vessel]]\nposition_m = [0.0, {y:.1f}]\n" for y in (-12, -6, 0, 6, 12)) + """
[[traffic]]
name = "MV Starboard"
length_m = 8.0
beam_m = 3.0
position_m = [200.0, 140.0]
course_deg = -90.0
speed_mps = 0.7
"""


@pytest.fixture(scope="module")
def crossing_run(tmp_path_factory):
    scenario = load_scenario(write(tmp_path_factory.mktemp("crossing"), CROSSING))
    return scenario, simulate(scenario)


def test_the_crossing_example_is_assessed_as_crossing_give_way(crossing_run, tmp_path):
    scenario, log = crossing_run
    assert log.completed
    (ship,) = scenario.traffic
    assert log.traffic == (ship.record(len(scenario.obstacles) - 1),)
    records = assess_encounters(log)
    assert len(records) == scenario.n_vessels
    at_risk = [r for r in records if r["onset_s"] is not None]
    assert at_risk, "the ship crosses the fleet's course: some vessel must meet it"
    # It comes from the fleet's starboard bow on a course across the fleet's.
    assert {r["class"] for r in at_risk} == {"crossing-give-way"}
    for r in records:
        # The closest approach, against the logged tracks resampled ten times finer.
        i = r["vessel"] - 1
        t = np.linspace(log.time[0], log.time[-1], 10 * log.n_steps)
        own = np.column_stack([np.interp(t, log.time, log.positions[:, i, c]) for c in (0, 1)])
        centre = np.column_stack([np.interp(t, log.time, log.obstacle_centres[:, -1, c]) for c in (0, 1)])
        fine = np.hypot(*(centre - own).T).min()
        assert fine - 1e-9 >= r["closest_m"] >= fine - 0.05
        assert r["entered_domain"] == (r["closest_m"] < ship.domain - 0.01)
        assert r["contact"] == (r["closest_m"] < ship.hull_radius)
        assert encounter_text(r).startswith(f"{r['vessel_name']} and {ship.name}: {r['class']}")
    # metrics.json carries them, and a saved log keeps its ships.
    m = compute_metrics(log)
    assert m.traffic_encounters == records
    json.dumps(m.to_dict())
    log.save(tmp_path)
    assert SimLog.load(tmp_path).traffic == log.traffic


def test_a_run_without_traffic_has_no_encounters(tmp_path):
    log = simulate(load_scenario(write(tmp_path, FLEET)))
    assert log.traffic == () and assess_encounters(log) == []
    assert compute_metrics(log).traffic_encounters == []


def test_a_breach_is_reported_for_a_turn_to_port_giving_way(crossing_run):
    """A hand-made log: a vessel that meets the ship from starboard and turns away to port."""
    _, log = crossing_run
    n = log.n_steps
    heading = log.actual_heading.copy()
    onset = next(r for r in assess_encounters(log) if r["onset_s"] is not None)
    i = onset["vessel"] - 1
    k = int(np.searchsorted(log.time, onset["onset_s"]))
    heading[k:, i] = heading[k, i] - np.radians(np.minimum(np.arange(n - k), 40.0))
    speed = np.full_like(log.actual_speed, 1.0)
    turned = dataclasses.replace(log, actual_heading=heading, actual_speed=speed)
    record = next(r for r in assess_encounters(turned) if r["vessel"] == i + 1)
    assert record["action"] == "port" and record["turn_deg"] == pytest.approx(-40.0)
    assert any("rule 15" in b for b in record["breaches"])


# --- ships in the safety filter ------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_a_moving_circle_is_a_ship_row_to_the_filter(data):
    """A circle moving at ``v_o`` constrains a vessel as a neighbour that does not give way does."""
    from musv.safety import FilterParameters, Status, filter_velocities

    n = data.draw(st.integers(1, 4))
    xy = st.floats(-40.0, 40.0)
    pos = np.array([[data.draw(xy), data.draw(xy)] for _ in range(n)])
    apart = np.hypot(*(pos[:, None] - pos[None]).transpose(2, 0, 1))[np.triu_indices(n, 1)]
    if n > 1 and apart.min() < 6.0:
        return  # keep the vessels apart: the comparison is of the ship's line
    vel = np.array([[data.draw(st.floats(-1.0, 1.0)), data.draw(st.floats(-1.0, 1.0))] for _ in range(n)])
    desired = np.array([[data.draw(st.floats(-1.5, 1.5)), data.draw(st.floats(-1.5, 1.5))] for _ in range(n)])
    centre = np.array([data.draw(xy), data.draw(xy)])
    radius = data.draw(st.floats(2.0, 15.0))
    v_ship = np.array([data.draw(st.floats(-5.0, 5.0)), data.draw(st.floats(-5.0, 5.0))])
    if np.hypot(*v_ship) < 1e-3 or np.min(np.hypot(*(pos - centre).T)) < radius + 0.5:
        return
    # ORCA's line (colregs off): the COLREG lines are checked below and in the next tests.
    params = FilterParameters(separation=5.0, dt=1.0, tau=20.0, tau_ship=20.0, neighbour_range=1e6,
                              colregs=False)
    as_circle, status_c = filter_velocities(pos, vel, desired, 1.5, params,
                                            obstacles=[[*centre, radius, *v_ship]])
    # The same ship as a fleet row that does not run the filter, at the circle's separation.
    ship_params = FilterParameters(separation=radius, dt=1.0, tau=20.0, neighbour_range=1e6)
    alone = [filter_velocities(np.vstack([pos[i], centre]), np.vstack([vel[i], v_ship]),
                               np.vstack([desired[i], v_ship]), [1.5, 10.0], ship_params,
                               reciprocal=[True, False])
             for i in range(n)]
    if n == 1:
        row, status_r = alone[0][0][0], alone[0][1][0]
        assert status_c[0] == status_r
        if status_r == Status.FEASIBLE:
            assert as_circle[0] == pytest.approx(row, abs=1e-9)
    # And, with the COLREG lines or without, the filtered velocity keeps a FEASIBLE vessel
    # outside the circle over the step.
    with_colregs = filter_velocities(pos, vel, desired, 1.5, replace(params, colregs=True),
                                     obstacles=[[*centre, radius, *v_ship]])
    for out, status in ((as_circle, status_c), with_colregs):
        for i in np.flatnonzero(status == Status.FEASIBLE):
            rel0, rel_v = centre - pos[i], v_ship - out[i]
            t = np.clip(-(rel0 @ rel_v) / max(rel_v @ rel_v, 1e-300), 0.0, 1.0)
            assert np.hypot(*(rel0 + t * rel_v)) >= radius - 1e-9


def test_the_filter_keeps_a_kinematic_fleet_out_of_a_fast_ships_domain(tmp_path):
    """Head-on at 4 m/s: the avoidance alone enters the domain; the filter keeps every vessel outside it."""
    text = CROSSING.replace("position_m = [200.0, 140.0]\ncourse_deg = -90.0\nspeed_mps = 0.7",
                            "position_m = [1000.0, 3.0]\ncourse_deg = 180.0\nspeed_mps = 4.0")
    text = text.replace('name = "MV Starboard"', 'name = "MV Fast"\nsafe_domain_m = 30.0')
    without = load_scenario(write(tmp_path, text))
    with_filter = load_scenario(write(tmp_path, text.replace(
        "[fleet]", "[guidance.safety_filter]\nenabled = true\n\n[fleet]")))
    closest = {}
    for name, s in (("off", without), ("on", with_filter)):
        log = simulate(s)
        assert log.completed
        records = assess_encounters(log)
        assert {r["class"] for r in records if r["onset_s"] is not None} == {"head-on"}
        closest[name] = min(r["closest_m"] for r in records)
        if name == "on":
            assert np.all(log.filter_status == 0), "every plan feasible: the guarantee applies"
            # Rule 14: every vessel at risk alters to starboard (the ship is 3 m to starboard of
            # the fleet's axis, where ORCA's nearer side would be to port for some of them).
            assert {r["action"] for r in records if r["onset_s"] is not None} == {"starboard"}
    print(f"head-on ship at 4 m/s, 30 m domain: closest {closest['off']:.3f} m without the filter, "
          f"{closest['on']:.6f} m with it")
    assert closest["off"] < 30.0 - 1.0
    # The heading hold lets a vessel drift 1e-3 m/s off its plan (docs/safety.md).
    assert closest["on"] >= 30.0 - 1e-3 * with_filter.simulation.dt


def test_the_ship_horizon_is_read_and_checked(tmp_path):
    s = load_scenario(write(tmp_path, FLEET + "[guidance.safety_filter]\nenabled = true\n"))
    assert s.guidance.safety_filter.ship_horizon == 60.0 and s.guidance.safety_filter.colregs
    s = load_scenario(write(tmp_path, FLEET + "[guidance.safety_filter]\nenabled = true\ncolregs = false\n"))
    assert not s.guidance.safety_filter.colregs
    path = write(tmp_path, FLEET + "[guidance.safety_filter]\nenabled = true\nship_horizon_s = 0.5\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.field == "guidance.safety_filter.ship_horizon_s"
    assert "at least the plan's step" in str(info.value)


def ship_passes_clear(rel: np.ndarray, w: np.ndarray, radius: float) -> bool:
    """Whether a ship at ``rel`` (from the vessel) stays outside ``radius`` for all t >= 0.

    ``w = v - v_o``: the ship is at ``rel - t w`` after ``t``.
    """
    t = max(float(rel @ w) / max(float(w @ w), 1e-300), 0.0)
    return bool(np.hypot(*(rel - t * w)) >= radius * (1 - 1e-9))


@settings(max_examples=300, deadline=None)
@given(angle=st.floats(-math.pi, math.pi), dist=st.floats(10.0, 500.0), radius=st.floats(1.0, 9.0),
       vo=st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0)), v=st.tuples(st.floats(-6.0, 6.0),
                                                                             st.floats(-6.0, 6.0)))
def test_beyond_the_starboard_leg_a_ship_passes_clear_on_the_port_side(angle, dist, radius, vo, v):
    from musv.safety.orca import starboard_line

    rel = dist * np.array([math.cos(angle), math.sin(angle)])
    px, py, dx, dy = starboard_line(rel[0], rel[1], vo[0], vo[1], radius)
    assert (px, py) == vo and math.hypot(dx, dy) == pytest.approx(1.0)
    w = np.array(v) - np.array(vo)
    beyond = dx * (v[1] - py) - dy * (v[0] - px) >= 0.0
    if beyond and np.hypot(*w) > 1e-9:
        assert ship_passes_clear(rel, w, radius)
        # ... and, closing, with the ship on the vessel's port side: w turns to starboard of r.
        if rel @ w > 0.0:
            assert rel[0] * w[1] - rel[1] * w[0] >= 0.0


@settings(max_examples=300, deadline=None)
@given(angle=st.floats(-math.pi, math.pi), dist=st.floats(10.0, 300.0), radius=st.floats(2.0, 9.0),
       vo=st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)), course=st.floats(-math.pi, math.pi),
       speed=st.floats(0.1, 2.0))
def test_the_turn_to_starboard_is_the_least_that_clears_the_line(angle, dist, radius, vo, course, speed):
    from musv.safety.orca import starboard_line, turn_to_starboard

    rel = dist * np.array([math.cos(angle), math.sin(angle)])
    line = np.array([starboard_line(rel[0], rel[1], vo[0], vo[1], radius)])
    v = speed * np.array([math.cos(course), math.sin(course)])
    tx, ty = turn_to_starboard(line, 0, v[0], v[1])

    def beyond(x, y):
        px, py, dx, dy = line[0]
        return dx * (y - py) - dy * (x - px)

    assert math.hypot(tx, ty) == pytest.approx(speed)
    if beyond(*v) >= 0.0:
        assert (tx, ty) == (v[0], v[1])
        return
    turned = (math.atan2(ty, tx) - course) % (2 * math.pi)
    # A brute-force search over starboard turns at the same speed, every 0.01 deg.
    thetas = np.radians(np.arange(0.0, 180.0 + 1e-9, 0.01))
    ok = [beyond(speed * math.cos(course + t), speed * math.sin(course + t)) >= 0.0 for t in thetas]
    if not any(ok):
        assert (tx, ty) == (v[0], v[1])  # no turn reaches it: left to the program
        return
    least = thetas[ok.index(True)]
    assert beyond(tx, ty) >= -1e-9
    assert turned == pytest.approx(least, abs=math.radians(0.011))


def test_a_ship_nearly_head_on_is_passed_port_to_port_only_with_colregs():
    """3 m to starboard of the bow: ORCA's nearer side is to port; rule 14 asks for starboard."""
    from musv.safety import FilterParameters, Status, filter_velocities

    pos, vel = np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]])
    ship = [[100.0, 3.0, 30.0, -3.0, 0.0]]  # 30 m domain, 3 m/s reciprocal course
    for colregs, side in ((True, 1.0), (False, -1.0)):
        params = FilterParameters(separation=5.0, dt=1.0, colregs=colregs)
        out, status = filter_velocities(pos, vel, vel, 1.0, params, obstacles=ship)
        assert status[0] == Status.FEASIBLE
        assert np.sign(out[0, 1]) == side, (colregs, out)
    # With rule 14 it keeps its speed and turns instead of creeping (rule 8(b)).
    params = FilterParameters(separation=5.0, dt=1.0)
    out, _ = filter_velocities(pos, vel, vel, 1.0, params, obstacles=ship)
    assert np.hypot(*out[0]) == pytest.approx(1.0, abs=1e-6)
    assert math.degrees(math.atan2(out[0, 1], out[0, 0])) > 15.0


def test_a_live_view_with_a_lost_vessel_keeps_the_ships_where_they_were(tmp_path):
    """``musv live`` adds lost vessels as obstacles after the scenario's: the ships stay where they are."""
    pytest.importorskip("pymavlink")
    from musv.bridges.mavlink.live import FleetView, view_scenario

    s = load_scenario(write(tmp_path, CROSSING))
    lost = Obstacle(centre=(5.0, 5.0), radius=3.0)
    view = view_scenario(s, FleetView(members=(0, 1, 2, 3), lost=(4,)), (lost,))
    assert view.obstacles[-1] == lost
    assert [view.obstacles[k] for k in view.traffic_obstacles()] == [ship.obstacle() for ship in s.traffic]
