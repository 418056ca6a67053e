"""The engine's one-level-at-a-time stack equals fusion (eq. 4) followed by the speed bound.

``musv.nsb.stack.stack_level`` adds each acting level as it comes: its
contribution ``P v``, the plain and the bounded running sums, and the
projector below it. Folded down a stack, it must give exactly what
``fuse`` and then ``bound_speed`` give for the whole stack at once, and a
hand-derived two-level case pins the arithmetic.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from musv.nsb import bound_speed, fuse
from musv.nsb.fusion import AUGMENTED, PROJECTIONS, SUCCESSIVE, WEIGHTED
from musv.nsb.stack import stack_level


def fold(jacobians, velocities, v_max, projection):
    """stack_level down a stack; returns (contributions, plain sum, bounded sum, factors, whole)."""
    p00, p01, p10, p11, ux, uy, sx, sy, open_, whole = 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0
    contrib, scales = [], []
    for j, v in zip(jacobians, velocities, strict=True):
        p00, p01, p10, p11, ux, uy, sx, sy, open_, whole, cx, cy, s = stack_level(
            p00, p01, p10, p11, ux, uy, sx, sy, open_, whole, v_max, j[0, 0], j[0, 1], j[1, 0], j[1, 1],
            v[0], v[1], projection)
        contrib.append((cx, cy))
        scales.append(s)
    return np.array(contrib), np.array([ux, uy]), np.array([sx, sy]), np.array(scales), whole


def test_two_levels_by_hand():
    # Level 1: J = [1 0; 0 0], v = (1, 0): adds (1, 0) whole; P becomes diag(0, 1).
    # Level 2: J = I, v = (1, 1): adds P v = (0, 1). With v_max = 1.2 the sum
    # (1, 1) exceeds the bound, so level 2 is scaled by s with 1 + s^2 = 1.44.
    jac = [np.array([[1.0, 0.0], [0.0, 0.0]]), np.eye(2)]
    vel = [np.array([1.0, 0.0]), np.array([1.0, 1.0])]
    contrib, plain, bounded, scales, whole = fold(jac, vel, 1.2, SUCCESSIVE)
    assert contrib.tolist() == [[1.0, 0.0], [0.0, 1.0]]
    assert plain.tolist() == [1.0, 1.0]
    assert scales[0] == 1.0
    assert scales[1] == pytest.approx(math.sqrt(1.44 - 1.0), rel=1e-15)
    assert bounded == pytest.approx([1.0, math.sqrt(0.44)], rel=1e-15)
    assert whole == 0.0
    # With v_max = 1.5 the sum sqrt(2) stays within: both levels whole.
    _, plain, bounded, scales, whole = fold(jac, vel, 1.5, SUCCESSIVE)
    assert whole == 1.0 and scales.tolist() == [1.0, 1.0]
    assert bounded.tolist() == plain.tolist() == [1.0, 1.0]


def jacobian(kind: int, angle: float) -> np.ndarray:
    """A rank-1 row (target reaching, avoidance) or the identity (formation)."""
    if kind == 0:
        return np.eye(2)
    return np.array([[math.cos(angle), math.sin(angle)], [0.0, 0.0]])


level = st.tuples(st.integers(0, 1), st.floats(-math.pi, math.pi),
                  st.floats(-2.0, 2.0, allow_nan=False), st.floats(-2.0, 2.0, allow_nan=False))


@settings(max_examples=300, deadline=None)
@given(levels=st.lists(level, min_size=1, max_size=5), v_max=st.floats(0.1, 3.0),
       projection=st.sampled_from([SUCCESSIVE, AUGMENTED, WEIGHTED]))
def test_folding_stack_level_is_fusion_then_bound(levels, v_max, projection):
    jac = [jacobian(kind, angle) for kind, angle, _, _ in levels]
    vel = [np.array([vx, vy]) for _, _, vx, vy in levels]
    contrib, plain, bounded, scales, whole = fold(jac, vel, v_max, projection)
    fused = fuse([j[None] for j in jac], [v[None] for v in vel], PROJECTIONS[projection])
    np.testing.assert_array_equal(contrib, fused.contributions[0])
    np.testing.assert_allclose(plain, fused.velocity[0], rtol=1e-12, atol=1e-12)  # summed in another order
    ref_scales, ref_velocity = bound_speed(fused.contributions, np.array([v_max]))
    if whole:
        # The bound's exact fast path: no running sum exceeded v_max, every level whole.
        assert np.all(ref_scales[0] == 1.0)
        np.testing.assert_allclose(ref_velocity[0], plain, rtol=1e-12, atol=1e-12)
    else:
        np.testing.assert_array_equal(scales, ref_scales[0])
        np.testing.assert_array_equal(bounded, ref_velocity[0])
