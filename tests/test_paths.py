"""Mission paths (``musv.paths``): the sampled curves against their own equations,
the nearest-point search against brute force, and ``[mission.path]`` in a scenario file."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from musv.exceptions import ScenarioError
from musv.paths import MAX_TURN_PER_VERTEX, ellipse, path_nearest, polyline
from musv.scenario import load_scenario


def ramanujan(a, b):
    """The perimeter of an ellipse (Ramanujan's second approximation, relative error ~1e-10 here)."""
    h = ((a - b) / (a + b)) ** 2
    return math.pi * (a + b) * (1 + 3 * h / (10 + math.sqrt(4 - 3 * h)))


@pytest.mark.parametrize(("a", "b", "orientation", "start"), [(70, 40, 0.0, 0.0), (30, 80, 0.7, 2.0),
                                                              (50, 50, -1.0, -0.5)])
def test_an_ellipse_lies_on_its_equation_with_its_tangent_and_length(a, b, orientation, start):
    path = ellipse(np.array([5.0, -3.0]), (a, b), orientation=orientation, start=start)
    c, s = math.cos(orientation), math.sin(orientation)
    local = (path.points - [5.0, -3.0]) @ np.array([[c, -s], [s, c]])  # into the ellipse's own axes
    np.testing.assert_allclose((local[:, 0] / a) ** 2 + (local[:, 1] / b) ** 2, 1.0, atol=1e-12)
    assert path.closed and np.array_equal(path.points[0], path.points[-1])
    # The chords fall short of the arc by ~ L (turn per vertex)^2 / 24 at most.
    arc = ramanujan(a, b)
    assert 0 < arc - path.length <= arc * MAX_TURN_PER_VERTEX ** 2 / 24 * (1 + 1e-9)
    # The tangent: the central difference of the vertices, as a heading.
    d = path.points[2:] - path.points[:-2]
    mid = np.arctan2(d[:, 1], d[:, 0])
    assert np.abs(np.angle(np.exp(1j * (path.gamma[1:-1] - mid)))).max() < 1e-3
    assert path.gamma[-1] - path.gamma[0] == pytest.approx(2 * math.pi)  # once round, clockwise
    # The curvature at the end of the longer axis: max(a, b) / min(a, b)^2.
    kappa = max(path.at(s)[2] for s in np.linspace(0, path.length, 2000))
    assert kappa == pytest.approx(max(a, b) / min(a, b) ** 2, rel=0.02)


def test_a_polyline_rounds_each_corner_with_an_arc_of_its_turn_radius():
    r = 20.0
    path = polyline(np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 60.0], [0.0, 60.0]]), turn_radius=r)
    # Two 90-degree corners: each cuts r off both legs and adds a quarter circle.
    assert path.length == pytest.approx(100 + 60 + 100 - 4 * r + 2 * (math.pi / 2) * r, rel=1e-4)
    np.testing.assert_allclose(path.start, [0.0, 0.0])
    np.testing.assert_allclose(path.end, [0.0, 60.0], atol=1e-12)
    # The first arc: centred at (80, 20), every vertex r from it.
    on_arc = (path.points[:, 0] > 80 + 1e-9) & (path.points[:, 1] < 20 - 1e-9)
    np.testing.assert_allclose(np.linalg.norm(path.points[on_arc] - [80.0, 20.0], axis=1), r)
    # The tangent turns smoothly (never more than the sampling step) and ends heading -x.
    assert np.abs(np.diff(path.gamma)).max() <= MAX_TURN_PER_VERTEX + 1e-12
    assert path.gamma[0] == 0.0 and path.gamma[-1] == pytest.approx(math.pi)
    # Along a straight part, the heading does not change.
    assert path.at(30.0)[1] == 0.0 and path.at(30.0)[2] == 0.0
    # A closed polyline is one lap: it ends where it starts, heading as it started plus a turn.
    corners = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 60.0], [0.0, 60.0]])
    loop = polyline(corners, turn_radius=r, closed=True)
    assert loop.closed and np.allclose(loop.points[0], loop.points[-1])
    assert loop.length == pytest.approx(2 * (100 + 60) - 8 * r + 2 * math.pi * r, rel=1e-4)
    assert loop.gamma[-1] - loop.gamma[0] == pytest.approx(2 * math.pi)


@pytest.mark.parametrize(("points", "radius", "fragment"), [
    ([[0, 0], [10, 0], [10, 10]], 20.0, "too short"),
    ([[0, 0], [50, 0], [0, 0.0]], 5.0, "turns back"),
    ([[0, 0], [50, 0], [50, 50]], 0.0, "turn radius"),
    ([[0, 0]], 5.0, "at least two"),
])
def test_a_polyline_that_cannot_be_sailed_is_refused(points, radius, fragment):
    with pytest.raises(ValueError, match=fragment):
        polyline(np.array(points, dtype=float), turn_radius=radius)


def brute_nearest(path, point, lo, hi):
    """The nearest point's arc length in [lo, hi], from a dense sampling of the chords (NumPy)."""
    s = np.linspace(lo, hi, 200_001)
    local = np.mod(s, path.length) if path.closed else np.clip(s, 0, path.length)
    x = np.interp(local, path.s, path.points[:, 0])
    y = np.interp(local, path.s, path.points[:, 1])
    d = np.hypot(x - point[0], y - point[1])
    return s[np.argmin(d)], d.min()


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-120, 120), y=st.floats(-80, 80), lo=st.floats(0.0, 1000.0), width=st.floats(0.5, 60.0))
def test_the_nearest_point_in_a_window_is_the_nearest(x, y, lo, width):
    path = ellipse(np.zeros(2), (70.0, 40.0))
    s = path_nearest(path.points, path.s, len(path.s), True, x, y, lo, lo + width)
    assert lo - 1e-9 <= s <= lo + width + 1e-9
    got = path.at(s)[0]
    want_s, want_d = brute_nearest(path, (x, y), lo, lo + width)
    assert math.hypot(got[0] - x, got[1] - y) <= want_d + 1e-6


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "case.toml"
    path.write_text(text, encoding="utf-8")
    return path


VESSELS = """
[guidance]
task_set = "barycentre"
[[vessel]]
position_m = [60.0, -8.0]
[[vessel]]
position_m = [66.0, 4.0]
[[vessel]]
position_m = [76.0, -6.0]
"""
ELLIPSE = """
[mission.path]
kind = "ellipse"
centre_m = [0.0, 0.0]
semi_axes_m = [70.0, 40.0]
"""


def test_a_path_mission_ends_where_the_fleet_joined_a_loop(tmp_path):
    s = load_scenario(write(tmp_path, ELLIPSE + "laps = 2\n" + VESSELS))
    start, end = s.path_progress()
    table = s.path.table()
    assert end == pytest.approx(start + 2 * table.length)
    # The target: the path's point nearest the fleet's initial centre (found here by brute force).
    want_s, _ = brute_nearest(table, s.initial_positions().mean(axis=0), 0.0, table.length)
    assert start == pytest.approx(want_s, abs=0.01)
    np.testing.assert_allclose(s.target, table.at(start)[0], atol=1e-9)
    # The formation at the end is oriented along the tangent there.
    assert s.formation_orientation() == pytest.approx(table.at(end)[1])


BAD = [
    ("mission.target_m", "not both", "[mission]\ntarget_m = [1, 2]\n" + ELLIPSE + VESSELS),
    ("mission.path.kind", "one of 'polyline', 'ellipse'", ELLIPSE.replace('"ellipse"', '"spiral"') + VESSELS),
    ("mission.path.semi_axes_m", "positive", ELLIPSE.replace("[70.0, 40.0]", "[70.0, 0.0]") + VESSELS),
    ("mission.path.lookahead_m", "> 0", ELLIPSE + "lookahead_m = 0\n" + VESSELS),
    ("mission.path.laps", "closed path",
     '[mission.path]\nkind = "polyline"\npoints_m = [[0, 0], [100, 0]]\nlaps = 2\n' + VESSELS),
    ("mission.path.points_m", "too short",
     '[mission.path]\nkind = "polyline"\npoints_m = [[0, 0], [10, 0], [10, 10]]\nturn_radius_m = 30\n'
     + VESSELS),
    ("mission.path.turnradius_m", "did you mean 'turn_radius_m'",
     '[mission.path]\nkind = "polyline"\npoints_m = [[0, 0], [100, 0]]\nturnradius_m = 3\n' + VESSELS),
    ("guidance.task_set", "barycentre", ELLIPSE + VESSELS.replace('task_set = "barycentre"', "")),
    ("mission.leg", "not both", ELLIPSE + "[[mission.leg]]\nwaypoint_m = [10, 10]\n" + VESSELS),
]


@pytest.mark.parametrize(("field", "fragment", "text"), BAD, ids=[b[0] + ":" + b[1] for b in BAD])
def test_each_path_mistake_names_file_field_and_expectation(tmp_path, field, fragment, text):
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.field == field
    assert fragment in str(info.value)
    assert str(path) in str(info.value)
