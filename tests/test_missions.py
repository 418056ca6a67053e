"""Multi-leg missions: waypoints in order, a formation per leg, and unreachable legs refused."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from musv.exceptions import ScenarioError
from musv.metrics import compute_metrics, formation_errors
from musv.scenario import parse_scenario
from musv.simulate import simulate

MISSION = """
[simulation]
max_time_s = 3000
[mission]
target_m = [300.0, 0.0]
[[mission.leg]]
waypoint_m = [100.0, 0.0]
arrival_radius_m = 10.0
[mission.leg.formation]
shape = "line_abreast"
spacing_m = 8.0
[[mission.leg]]
waypoint_m = [200.0, 60.0]
[formation]
shape = "polygon"
size_m = 12.0
[guidance.collision_avoidance]
vessel_safe_distance_m = 4.0
[[vessel]]
position_m = [0.0, -10.0]
[[vessel]]
position_m = [0.0, 0.0]
[[vessel]]
position_m = [0.0, 10.0]
[[vessel]]
position_m = [-8.0, 5.0]
"""


def load(text: str):
    return parse_scenario(tomllib.loads(text), source="mission.toml")


def test_legs_are_sailed_in_order_and_the_fleet_arrives_in_the_final_formation():
    s = load(MISSION)
    assert s.n_legs == 3
    log = simulate(s)
    m = compute_metrics(log)
    assert m.completed
    legs, first = np.unique(log.leg, return_index=True)
    assert legs.tolist() == [0, 1, 2]
    assert np.all(np.diff(log.leg) >= 0)  # never goes back a leg
    centre = log.positions.mean(axis=1)
    for k in (0, 1):  # each waypoint was reached by the formation centre
        switch = first[k + 1]
        assert np.linalg.norm(centre[switch - 1] - s.waypoints()[k]) <= 10.0
    assert formation_errors(log)[-1].max() < 4.0


def test_each_leg_flies_its_own_formation():
    s = load(MISSION)
    first = s.leg_scenario(0).slot_offsets()
    # line abreast across the first leg's course (nearly +x: from the start
    # centre (-2, 1.25) to (100, 0)): slots 8 m apart on a line normal to it
    course = np.arctan2(-1.25, 102.0)
    along = first @ np.array([np.cos(course), np.sin(course)])
    across = first @ np.array([-np.sin(course), np.cos(course)])
    assert np.allclose(along, 0.0, atol=1e-9)
    assert np.allclose(np.sort(across), [-12.0, -4.0, 4.0, 12.0])
    # the second leg keeps the mission's pentagon... here a square of circumradius 12
    second = s.leg_scenario(1).slot_offsets()
    assert np.allclose(np.linalg.norm(second, axis=1), 12.0)
    # ... oriented along the leg's own course, from (100, 0) to (200, 60)
    course = np.arctan2(60.0, 100.0)
    assert np.isclose(np.max(np.cos(np.arctan2(second[:, 1], second[:, 0]) - course)), 1.0)


@pytest.mark.parametrize(("extra", "field", "fragment"), [
    ("[[obstacles]]\ncentre_m = [200.0, 60.0]\nradius_m = 5.0\n",
     "mission.leg[1].waypoint_m", "can never be completed"),
    ("[[obstacles]]\ncentre_m = [300.0, 0.0]\nradius_m = 5.0\n",
     "mission.target_m", "can never be completed"),
])
def test_unreachable_legs_are_refused(extra, field, fragment):
    with pytest.raises(ScenarioError) as info:
        load(MISSION + extra)
    assert info.value.field == field and fragment in str(info.value)


def test_leg_keys_are_checked():
    bad = MISSION.replace("arrival_radius_m = 10.0", "arival_radius_m = 10.0", 1)
    with pytest.raises(ScenarioError) as info:
        load(bad)
    assert info.value.field == "mission.leg[0].arival_radius_m"
    assert "arrival_radius_m" in str(info.value)
