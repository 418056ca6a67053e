"""Formation shapes: the paper's pentagon."""

from __future__ import annotations

import numpy as np
import pytest

from musv.formations import centred, regular_polygon, to_inertial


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
