"""Polygon and moving obstacles: geometry by hand, finite differences, and runs that stay clear."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers import make_scenario
from hypothesis import given, settings
from hypothesis import strategies as st

from musv.exceptions import ScenarioError
from musv.metrics import compute_metrics
from musv.obstacles import Obstacle, boundary, polygon_boundary
from musv.scenario import parse_scenario
from musv.simulate import simulate

SQUARE = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
# An L (concave): the notch is the square [5, 10] x [5, 10].
ELL = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [5.0, 5.0], [5.0, 10.0], [0.0, 10.0]])


def test_square_by_hand_both_orientations():
    for outline in (SQUARE, SQUARE[::-1]):
        d, n = polygon_boundary(np.array([[15.0, 5.0], [5.0, 2.0], [10.0, 5.0]]), outline)
        assert np.allclose(d, [5.0, -2.0, 0.0])
        assert np.allclose(n, [[1.0, 0.0], [0.0, -1.0], [1.0, 0.0]])


def test_concave_notch_is_outside():
    d, n = polygon_boundary(np.array([[8.0, 8.0]]), ELL)
    assert np.isclose(d[0], 3.0)  # nearest the inner corner (5, 5)... or an edge 3 m away
    assert d[0] > 0


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-20, 30), y=st.floats(-20, 30))
def test_normal_is_the_gradient_of_signed_distance(x, y):
    p = np.array([[x, y]])
    d, n = polygon_boundary(p, ELL)
    h = 1e-6
    grads = []
    for axis in range(2):
        dp = np.zeros((1, 2))
        dp[0, axis] = h
        grads.append((polygon_boundary(p + dp, ELL)[0] - polygon_boundary(p - dp, ELL)[0]) / (2 * h))
    fd = np.array(grads).ravel()
    # Where the field is smooth: off the medial axis (|grad| = 1) and not
    # within a centimetre of the outline, where a corner's kink is within reach.
    if abs(np.linalg.norm(fd) - 1.0) < 1e-3 and abs(d[0]) > 1e-2:
        assert np.allclose(fd, n[0], atol=1e-4)


def test_moving_circle_position_and_velocity():
    o = Obstacle(radius=2.0, track=((0.0, 0.0, 0.0), (10.0, 10.0, 0.0), (20.0, 10.0, 10.0)))
    assert np.allclose(o.centre_at(5.0), [5.0, 0.0]) and np.allclose(o.velocity_at(5.0), [1, 0])
    assert np.allclose(o.centre_at(15.0), [10.0, 5.0]) and np.allclose(o.velocity_at(15.0), [0, 1])
    assert np.allclose(o.centre_at(99.0), [10.0, 10.0]) and np.allclose(o.velocity_at(99.0), 0)
    c = Obstacle(centre=(1.0, 2.0), radius=1.0, velocity=(0.5, -0.5))
    d, _, v = boundary((c,), np.array([[3.0, 10.0]]), 4.0)  # centre now (3, 0)
    assert np.isclose(d[0, 0], 10.0 - 1.0) and np.allclose(v[0], [0.5, -0.5])


def _clear_run(scenario):
    log = simulate(scenario)
    m = compute_metrics(log)
    return log, m


def test_fleet_passes_a_polygon_wall_without_entering_it():
    # A breakwater reaching up to 3 m short of the course line: the vessel
    # meets its face and slides round its end; the target's component along
    # the face is what moves it. (A face square across the course, or a
    # formation slot pulling the vessel back behind the wall, is a local
    # minimum, as for any reactive NSB avoidance: a mission leg round the
    # wall is the remedy.)
    s = make_scenario([[0.0, -6.0]], target=(150, 0), size=1e-9)
    wall = Obstacle(shape="polygon", vertices=((60.0, -30.0), (70.0, -30.0), (70.0, -3.0),
                                               (60.0, -3.0)), influence_radius=4.0)
    log, m = _clear_run(replace(s, obstacles=(wall,)))
    assert m.completed
    assert m.min_obstacle_clearance_m >= 0.0
    k = log.labels.index("avoid_obstacle_1")
    assert log.active[:, :, k].any()


def test_fleet_gives_way_to_a_crossing_vessel():
    s = make_scenario([[0.0, -6.0], [0.0, 6.0]], target=(200, 0), size=6.0)
    # A 3 m vessel crossing the fleet's course at 1 m/s from starboard.
    crossing = Obstacle(centre=(80.0, 60.0), radius=3.0, influence_radius=5.0, velocity=(0.0, -1.0))
    log, m = _clear_run(replace(s, obstacles=(crossing,)))
    assert m.completed
    assert m.min_obstacle_clearance_m >= 0.0
    assert log.obstacle_centres[-1, 0, 1] < 60.0  # it did move
    # It gave way: the crossing vessel's avoidance acted, and without it (the
    # same run with the obstacle left out of the guidance's sight, far away)
    # the fleet would have come inside the crossing vessel's safe distance.
    k = log.labels.index("avoid_obstacle_1")
    assert log.active[:, :, k].any()
    blind = Obstacle(centre=(80.0, 60.0e3), radius=3.0, influence_radius=5.0, velocity=(0.0, -1.0))
    straight = simulate(replace(s, obstacles=(blind,))).positions
    centres = log.obstacle_centres[:, 0]
    n = min(len(straight), len(centres))
    gap = np.linalg.norm(straight[:n] - centres[:n, None, :], axis=-1).min()
    assert gap < crossing.safe_distance


BASE = """
[mission]
target_m = [100.0, 0.0]
[[vessel]]
position_m = [0.0, 0.0]
[[vessel]]
position_m = [0.0, 10.0]
"""


@pytest.mark.parametrize(("text", "field", "fragment"), [
    ('[[obstacles]]\nshape = "polygon"\nvertices_m = [[0, 0], [2, 2], [2, 0], [0, 2]]\n',
     "obstacles[0].vertices_m", "Self-intersection"),
    ('[[obstacles]]\nshape = "polygon"\nvertices_m = [[0, 0], [2, 2]]\n',
     "obstacles[0].vertices_m", "at least three"),
    ('[[obstacles]]\nshape = "polygon"\nvertices_m = [[-5, -5], [5, -5], [5, 5], [-5, 5]]\n',
     "vessel[0].position_m", "starts inside obstacles[0]"),
    ("[[obstacles]]\nradius_m = 2\ntrack = [[0, 50, 0], [0, 60, 0]]\n",
     "obstacles[0].track", "increasing"),
    ("[[obstacles]]\nradius_m = 2\ncentre_m = [50, 0]\ntrack = [[0, 50, 0], [5, 60, 0]]\n",
     "obstacles[0].track", "replaces centre_m"),
    ('[[obstacles]]\nshape = "triangle"\n', "obstacles[0].shape", "one of 'circle', 'polygon'"),
])
def test_obstacle_mistakes(text, field, fragment):
    with pytest.raises(ScenarioError) as info:
        parse_scenario(__import__("tomllib").loads(BASE + text), source="case.toml")
    assert info.value.field == field and fragment in str(info.value)


def test_polygon_and_moving_obstacles_load():
    text = BASE + ('[[obstacles]]\nshape = "polygon"\ninfluence_radius_m = 2\n'
                   "vertices_m = [[40, -5], [50, -5], [45, 5]]\n"
                   "[[obstacles]]\nradius_m = 2\ntrack = [[0, 50, 20], [30, 50, -20]]\n")
    s = parse_scenario(__import__("tomllib").loads(text))
    assert s.obstacles[0].shape == "polygon" and s.obstacles[0].safe_distance == 2.0
    assert s.obstacles[1].moving and s.obstacles[1].centre == (50.0, 20.0)
