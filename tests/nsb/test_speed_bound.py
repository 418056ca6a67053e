"""The ANSB speed bound keeps priority: higher levels whole, the first excess scaled."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from musv.nsb import bound_speed


@settings(max_examples=300, deadline=None)
@given(
    contrib=arrays(np.float64, (4, 3, 2), elements=st.floats(-3, 3, allow_nan=False, width=64)),
    vmax=st.floats(0.1, 3.0),
)
def test_bound_holds_and_priority_is_kept(contrib, vmax):
    v = np.full(4, vmax)
    scales, fused = bound_speed(contrib, v)
    assert np.all(np.linalg.norm(fused, axis=1) <= vmax * (1 + 1e-12) + 1e-12)
    assert np.allclose(fused, np.einsum("nl,nlk->nk", scales, contrib))
    assert np.all((scales >= 0) & (scales <= 1))
    # Once a level is scaled, every level below it is dropped.
    for row in scales:
        first = np.argmax(row < 1) if np.any(row < 1) else len(row)
        assert np.all(row[:first] == 1)
        assert np.all(row[first + 1 :] == 0)


def test_unsaturated_plan_is_untouched():
    contrib = np.array([[[0.5, 0.0], [0.0, 0.5]]])
    scales, fused = bound_speed(contrib, np.array([1.5]))
    assert np.array_equal(scales, [[1.0, 1.0]])
    assert np.allclose(fused, [[0.5, 0.5]])


def test_perpendicular_formation_scaled_to_fit():
    # v_c = 1.2 along x, projected v_f = 1.2 along y, v_max = 1.5: s = 0.9/1.2.
    contrib = np.array([[[1.2, 0.0], [0.0, 1.2]]])
    scales, fused = bound_speed(contrib, np.array([1.5]))
    assert np.isclose(scales[0, 1], 0.75)
    assert np.allclose(fused, [[1.2, 0.9]])
    assert np.isclose(np.linalg.norm(fused), 1.5)
