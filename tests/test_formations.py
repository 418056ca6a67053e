"""Formation shapes, and which vessel takes which slot."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from musv.formations import (
    SHAPES,
    assign_slots,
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
