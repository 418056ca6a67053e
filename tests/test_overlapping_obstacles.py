"""Obstacles whose safe circles overlap are met as one (issue 16, item 3).

The circle that holds a group (``musv.obstacles.enclosing_circle``) against
hand-derived values and, on random circles, the property that defines it; the
grouping by overlap (``merge_overlapping``); and the closed loop: a vessel whose
course runs into the gap between two such obstacles goes round the pair under
the set-based activation, and under the paper's is held and reported so.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from helpers import make_scenario
from hypothesis import given, settings
from hypothesis import strategies as st

from musv.metrics import HOLD_WINDOW_S, compute_metrics
from musv.obstacles import Obstacle, enclosing_circle, merge_overlapping
from musv.simulate import simulate
from musv.tasks import TASK_TYPES


def test_two_circles_are_held_by_the_circle_through_their_far_sides():
    # (0, 0, r 1) and (4, 0, r 1): the far sides at x = -1 and x = 5, so centre 2 and radius 3.
    assert enclosing_circle(np.array([[0.0, 0.0, 1.0], [4.0, 0.0, 1.0]])) == pytest.approx((2.0, 0.0, 3.0))
    # Unequal: (0, 0, r 2) and (0, 6, r 1): far sides at y = -2 and y = 7.
    assert enclosing_circle(np.array([[0.0, 0.0, 2.0], [0.0, 6.0, 1.0]])) == pytest.approx((0.0, 2.5, 4.5))
    # One inside the other: the larger.
    assert enclosing_circle(np.array([[0.0, 0.0, 1.0], [0.5, 0.0, 5.0]])) == pytest.approx((0.5, 0.0, 5.0))


circles = st.lists(st.tuples(st.floats(-100, 100), st.floats(-100, 100), st.floats(0.0, 30.0)),
                   min_size=1, max_size=6)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(circles=circles)
def test_the_circle_holds_every_circle_and_is_the_smallest_for_two(circles):
    c = np.array(circles)
    x, y, r = enclosing_circle(c)
    assert np.all(np.hypot(c[:, 0] - x, c[:, 1] - y) + c[:, 2] <= r * (1 + 1e-12) + 1e-9)
    if len(c) == 2:
        # No circle holding both is smaller than half the span of their far sides.
        d = math.hypot(c[1, 0] - c[0, 0], c[1, 1] - c[0, 1])
        assert r <= max(0.5 * (d + c[0, 2] + c[1, 2]), c[0, 2], c[1, 2]) * (1 + 1e-12) + 1e-9


def test_groups_form_by_overlap_of_safe_circles_chained():
    a = Obstacle((0.0, 0.0), 10.0, 2.0)
    b = Obstacle((23.0, 0.0), 10.0, 2.0)  # 23 < 12 + 12: overlaps a
    c = Obstacle((46.0, 0.0), 10.0, 2.0)  # overlaps b, not a: one group of three through b
    far = Obstacle((200.0, 0.0), 10.0, 2.0)
    apart = Obstacle((0.0, 100.0), 10.0, 2.0)  # overlaps nothing
    moving = Obstacle((200.0, 20.0), 10.0, 2.0, velocity=(1.0, 0.0))  # overlaps far, but moves
    met = merge_overlapping((a, b, c, far, apart, moving))
    assert met[1] is None and met[2] is None
    assert met[3] is far and met[4] is apart and met[5] is moving
    group = met[0]
    assert group is not None
    assert group.centre == pytest.approx((23.0, 0.0)) and group.radius == pytest.approx(33.0)
    assert group.influence_radius == 2.0 and not group.moving
    # Just apart (a gap of 1 mm between the safe circles): each met as itself.
    assert merge_overlapping((a, Obstacle((24.001, 0.0), 10.0, 2.0)))[1] is not None


def test_a_group_whose_circle_would_hold_a_start_or_goal_is_met_one_by_one():
    pair = (Obstacle((100.0, 9.5), 10.0, 2.0), Obstacle((100.0, -9.5), 10.0, 2.0))
    assert merge_overlapping(pair, np.array([[0.0, 0.0]]))[1] is None
    # A goal between the two, inside the pair's circle (radius 19.5 m, safe 21.5 m).
    assert merge_overlapping(pair, np.array([[0.0, 0.0], [100.0, 20.0]])) == pair


def gap(activation, method="ansb", model="kinematic", dt=1.0, merge=True):
    """One vessel from (0, 0) to (200, 0) m, straight at the 0.5 m-wide gap between two circles
    (radius 10 m, influence 2 m) at (100, +-10.25) m: their safe circles overlap by 3.5 m."""
    s = make_scenario([[0.0, 0.0]], target=(200.0, 0.0), method=method,
                      obstacles=[((100.0, 10.25), 10.0, 2.0), ((100.0, -10.25), 10.0, 2.0)])
    params = dict(s.guidance.params)
    params["collision_avoidance"] = replace(params["collision_avoidance"], activation=activation,
                                            merge_overlapping_obstacles=merge)
    return replace(s, guidance=replace(s.guidance, params=params),
                   simulation=replace(s.simulation, model=model, dt=dt, max_time=1500.0))


@pytest.mark.parametrize(("model", "dt"), [("kinematic", 1.0), ("nomoto", 0.1)])
def test_set_based_goes_round_a_gap_too_narrow_to_pass(model, dt):
    log = simulate(gap("set-based", model=model, dt=dt))
    m = compute_metrics(log)
    assert log.completed and not m.holds
    track = log.positions[:, 0]
    length = float(np.sum(np.linalg.norm(np.diff(track, axis=0), axis=1)))
    assert length <= 1.3 * 200.0
    # Round the pair (the outer edge of either circle is 20.25 m off the course), to starboard (+y).
    assert float(track[np.argmin(np.abs(track[:, 0] - 100.0)), 1]) > 20.25
    assert m.min_obstacle_clearance_m > 0.0
    assert m.avoidance_switches == [2]


def test_the_paper_activation_is_held_at_the_pair_and_says_so():
    """Eqs. 12-13 stop the vessel at the pair's safe circle (its course through the centre), the
    local minimum of eq. 12, until round-off frees it sideways (ANSB: it shuttles in and out at
    v_max): the watchdog reports the hold, from within a window of when the vessel got there."""
    log = simulate(gap("paper"))
    m = compute_metrics(log)
    assert m.holds
    first = m.holds[0]
    assert first["vessel"] == 1 and 70.0 < first["x_m"] < 80.0  # at the pair's safe circle, x = 77.75 m
    assert first["until_s"] - first["since_s"] > 300.0
    there = log.time[np.argmax(log.positions[:, 0, 0] > 70.0)]
    assert first["since_s"] <= there + HOLD_WINDOW_S


def test_without_merging_the_gap_traps_the_vessel_between_the_two():
    """The local minimum met as one removes: each circle's escape pushes the vessel into the other."""
    m = compute_metrics(simulate(gap("set-based", merge=False)))
    assert not m.completed and m.holds


def test_merging_is_on_by_default():
    assert TASK_TYPES["collision_avoidance"].Params().merge_overlapping_obstacles is True
