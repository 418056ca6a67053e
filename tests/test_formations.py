"""Formation shapes, and which vessel takes which slot."""

from __future__ import annotations

import itertools
import math
import time
import tracemalloc

import numpy as np
import pytest

from musv.formations import (
    ASSIGNMENT_GROUP,
    EXACT_ASSIGNMENT_MAX,
    SHAPES,
    assign_slots,
    assign_slots_grouped,
    centred,
    column,
    diamond,
    line_abreast,
    regular_polygon,
    to_inertial,
    wedge,
)


def test_pentagon_vessel1_forward_others_toward_starboard():
    o = regular_polygon(5, 15.0)
    assert np.allclose(o[0], [15.0, 0.0])
    assert o[1, 1] > 0  # vessel 2 on the starboard (+y) side
    assert np.allclose(np.linalg.norm(o, axis=1), 15.0)
    sides = np.linalg.norm(o - np.roll(o, -1, axis=0), axis=1)
    assert np.allclose(sides, 2 * 15.0 * np.sin(np.pi / 5))
    assert np.allclose(o.mean(axis=0), 0.0)


def test_orientation_turns_the_forward_vertex_onto_the_course():
    o = to_inertial(regular_polygon(5, 10.0), np.pi / 2)
    assert np.allclose(o[0], [0.0, 10.0])


def test_uncentred_offsets_warn_and_recentre():
    with pytest.warns(UserWarning, match="re-centred"):
        c = centred(np.array([[2.0, 0.0], [4.0, 0.0]]))
    assert np.allclose(c, [[-1.0, 0.0], [1.0, 0.0]])


@pytest.mark.parametrize("shape", sorted(SHAPES))
@pytest.mark.parametrize("n", [1, 2, 3, 5, 8])
def test_every_shape_gives_n_distinct_finite_slots(shape, n):
    o = SHAPES[shape](n, 10.0)
    assert o.shape == (n, 2) and np.all(np.isfinite(o))
    if n > 1:
        d = np.linalg.norm(o[:, None] - o[None], axis=-1) + np.eye(n) * 1e9
        assert d.min() > 1.0


def test_shapes_by_hand():
    assert np.allclose(line_abreast(3, 10.0), [[0, -10], [0, 0], [0, 10]])
    assert np.allclose(column(3, 10.0), [[0, 0], [-10, 0], [-20, 0]])
    w = wedge(3, 10.0)
    assert np.allclose(w[0], [0, 0]) and np.allclose(np.linalg.norm(w[1:], axis=1), 10.0)
    assert w[1, 1] > 0 > w[2, 1]  # starboard then port arm
    assert np.allclose(diamond(4, 7.0), [[7, 0], [0, 7], [-7, 0], [0, -7]])


def test_optimal_assignment_least_total_distance_and_no_crossing():
    rng = np.random.default_rng(5)
    for _ in range(20):
        positions = rng.uniform(-30, 30, size=(6, 2))
        offsets = regular_polygon(6, 15.0)
        assigned = assign_slots(positions, offsets)
        slots = positions.mean(axis=0) + assigned
        total = np.linalg.norm(positions - slots, axis=1).sum()
        for perm in itertools.permutations(range(6)):
            other = positions.mean(axis=0) + offsets[list(perm)]
            assert total <= np.linalg.norm(positions - other, axis=1).sum() + 1e-9
        # no two straight paths start-to-slot cross
        for i, j in itertools.combinations(range(6), 2):
            assert not _segments_cross(positions[i], slots[i], positions[j], slots[j])


def _segments_cross(a, b, c, d):
    def orient(p, q, r):
        return np.sign((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))
    return (orient(a, b, c) * orient(a, b, d) < 0) and (orient(c, d, a) * orient(c, d, b) < 0)


def test_paper_scenarios_fix_usv1_at_the_forward_vertex(paper_dir):
    from musv.scenario import load_scenario

    s = load_scenario(paper_dir / "condition1.toml")
    assert s.formation.assignment == "fixed"
    first = s.slot_offsets()[0]
    assert np.isclose(np.arctan2(first[1], first[0]), s.course())


# Large fleets: the exact assignment up to EXACT_ASSIGNMENT_MAX, groups beyond.


def _total(positions, offsets):
    return np.linalg.norm(positions - (positions.mean(axis=0) + offsets), axis=1).sum()


def _least_total(positions, offsets):
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist

    cost = cdist(positions, positions.mean(axis=0) + offsets)
    rows, cols = linear_sum_assignment(cost)
    return cost[rows, cols].sum(), offsets[cols[np.argsort(rows)]]


def _is_a_permutation(assigned, offsets):
    # Every slot taken exactly once: same rows, as sets of exact pairs.
    return bool(sorted(map(tuple, assigned)) == sorted(map(tuple, offsets)))


def test_up_to_the_limit_the_assignment_is_the_exact_one():
    rng = np.random.default_rng(11)
    n = EXACT_ASSIGNMENT_MAX
    positions = rng.uniform(-2000.0, 2000.0, size=(n, 2))
    offsets = regular_polygon(n, 1500.0)
    least, expected = _least_total(positions, offsets)
    assigned = assign_slots(positions, offsets)
    assert np.isclose(_total(positions, assigned), least, rtol=1e-12)
    # Plain booleans: pytest's explanation of a failed comparison of large arrays is itself large.
    same = bool(np.array_equal(assigned, expected))
    assert same


def test_above_the_limit_the_assignment_is_grouped():
    rng = np.random.default_rng(12)
    n = EXACT_ASSIGNMENT_MAX + 1
    positions = rng.uniform(-2000.0, 2000.0, size=(n, 2))
    offsets = regular_polygon(n, 1500.0)
    assigned = assign_slots(positions, offsets)
    grouped = bool(np.array_equal(assigned, assign_slots_grouped(positions, offsets)))
    assert grouped
    assert _is_a_permutation(assigned, offsets)


@pytest.mark.parametrize("n", [1, 2, 7, 300, 1500])
def test_grouped_assignment_of_points_on_a_line_is_the_sorted_matching(n):
    # On a line the least total |a - b| pairs the k-th smallest start with the
    # k-th smallest slot; the grouped assignment must find that total.
    rng = np.random.default_rng(n)
    positions = np.column_stack([rng.permutation(rng.uniform(-5e3, 5e3, n)), np.zeros(n)])
    offsets = column(n, 10.0)
    offsets = offsets - offsets.mean(axis=0)
    assigned = assign_slots_grouped(positions, offsets, group=64)
    assert _is_a_permutation(assigned, offsets)
    sorted_total = np.abs(np.sort(positions[:, 0]) - np.sort(positions.mean(axis=0)[0] + offsets[:, 0])).sum()
    assert np.isclose(_total(positions, assigned), sorted_total, rtol=1e-12)


def test_grouped_assignment_is_exact_for_one_group():
    rng = np.random.default_rng(13)
    positions = rng.uniform(-100.0, 100.0, size=(40, 2))
    offsets = regular_polygon(40, 60.0)
    least, _ = _least_total(positions, offsets)
    assert np.isclose(_total(positions, assign_slots_grouped(positions, offsets, group=40)), least)


@pytest.mark.parametrize("shape", ["polygon", "diamond"])
def test_grouped_assignment_is_near_the_least_total(shape):
    # Not the least total, but close on these shapes from random starts (1.4 %
    # and 3.6 % above it when written, N = 2000): a guard on the method. A line
    # abreast is the sorted matching's case, tested above.
    rng = np.random.default_rng(14)
    n = 2 * EXACT_ASSIGNMENT_MAX
    positions = rng.uniform(0.0, 3000.0, size=(n, 2))
    offsets = SHAPES[shape](n, 10.0 * n / (2 * math.pi))
    offsets = offsets - offsets.mean(axis=0)
    least, _ = _least_total(positions, offsets)
    assigned = assign_slots_grouped(positions, offsets)
    assert _is_a_permutation(assigned, offsets)
    assert least <= _total(positions, assigned) <= 1.05 * least


def test_a_hundred_thousand_vessels_are_assigned_in_bounded_memory():
    # The exact assignment would need 10^10 distances (149 GiB); the grouped one
    # needs the positions, a few index arrays and one group's distances.
    n = 100_000
    side = math.ceil(math.sqrt(n))
    k = np.arange(n)
    positions = np.column_stack([10.0 * (k // side), 10.0 * (k % side)])
    offsets = regular_polygon(n, 10.0 * n / (2 * math.pi))
    tracemalloc.start()
    try:
        start = time.perf_counter()
        assigned = assign_slots(positions, offsets)
        elapsed = time.perf_counter() - start
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 100e6, f"peak {peak / 1e6:.0f} MB"
    assert elapsed < 60.0
    assert assigned.shape == (n, 2)
    distinct = len(np.unique(assigned, axis=0))
    assert distinct == n
    assert ASSIGNMENT_GROUP ** 2 * 8 * 2 < 100e6


def test_a_five_thousand_vessel_scenario_validates_in_bounded_memory():
    from musv.scenario import parse_scenario

    n = 5000
    side = math.ceil(math.sqrt(n))
    data = {
        "mission": {"target_m": [50_000.0, 0.0]},
        "formation": {"shape": "line_abreast", "spacing_m": 10.0},
        "vessel": [{"name": f"V{i}", "position_m": [10.0 * (i // side), 10.0 * (i % side)]}
                   for i in range(n)],
    }
    tracemalloc.start()
    try:
        s = parse_scenario(data, source="fleet.toml")
        goals = s.goals()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # The N x N x 2 differences of the exact assignment alone would be 400 MB.
    assert peak < 200e6, f"peak {peak / 1e6:.0f} MB"
    assert s.n_vessels == n
    # Every slot of the line abreast, placed at the target, is one vessel's goal.
    slots = np.asarray(s.target) + to_inertial(line_abreast(n, 10.0), s.formation_orientation())
    assert _is_a_permutation(np.round(goals, 6), np.round(slots, 6))
