"""Priority fusion (eq. 4 down the stack): what each projection guarantees."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from musv.nsb import fuse

# Realistic magnitudes: entries on a 1e-6 grid (no subnormal round-off games).
finite = st.floats(-5, 5, allow_nan=False, width=64).map(lambda x: round(x, 6))


@st.composite
def stacks(draw):
    n_levels = draw(st.integers(1, 5))
    jacs, vels = [], []
    for _ in range(n_levels):
        m = draw(st.integers(1, 2))
        jacs.append(draw(arrays(np.float64, (3, m, 2), elements=finite)))
        vels.append(draw(arrays(np.float64, (3, 2), elements=finite)))
    return jacs, vels


@settings(max_examples=150, deadline=None)
@given(stack=stacks())
def test_top_task_never_disturbed(stack):
    jacs, vels = stack
    for projection in ("successive", "augmented"):
        res = fuse(jacs, vels, projection)
        lower = res.contributions[:, 1:].sum(axis=1)
        assert np.allclose(np.einsum("nij,nj->ni", jacs[0], lower), 0.0, atol=1e-6)
        assert np.allclose(res.contributions[:, 0], vels[0])


@settings(max_examples=150, deadline=None)
@given(stack=stacks())
def test_augmented_no_level_disturbed_by_lower_ones(stack):
    jacs, vels = stack
    res = fuse(jacs, vels, "augmented")
    for k in range(len(jacs)):
        lower = res.contributions[:, k + 1 :].sum(axis=1)
        scale = 1 + sum(np.abs(j).max() for j in jacs) * (1 + np.abs(lower).max())
        assert np.allclose(np.einsum("nij,nj->ni", jacs[k], lower), 0.0, atol=1e-6 * scale)


def test_augmented_projector_stays_a_projector_on_nearly_parallel_rows():
    # Found by the property test above. Rows 1 and 2 are nearly parallel but of
    # full rank together (singular values 4.1 and 2.4e-7): nothing is left free
    # below them. The update P - (J P)^+ (J P) left round-off of about 5e-10
    # in P; row 3's J P then passed the rank test on that round-off alone, and
    # P lost a unit projector: the last level moved the top task by 4 m/s.
    def one(*row):
        return np.array([[row]], dtype=float)
    jacs = [one(1e-6, 4.0), one(0.0, 1.0), one(3.0, 0.0), one(0.0, 0.0)]
    vels = [np.zeros((1, 2))] * 3 + [np.array([[0.0, 1.0]])]
    res = fuse(jacs, vels, "augmented")
    assert np.array_equal(res.contributions[0, 2:], np.zeros((2, 2)))
    assert np.einsum("ij,j->i", jacs[0][0], res.contributions[0, 1:].sum(axis=0)) == pytest.approx(0.0)


def test_successive_is_the_literal_recursion_of_eq4():
    rng = np.random.default_rng(3)
    jacs = [rng.normal(size=(2, 1, 2)) for _ in range(3)]
    vels = [rng.normal(size=(2, 2)) for _ in range(3)]
    eye = np.eye(2)
    for n in range(2):
        n1 = eye - np.linalg.pinv(jacs[0][n]) @ jacs[0][n]
        n2 = eye - np.linalg.pinv(jacs[1][n]) @ jacs[1][n]
        expected = vels[0][n] + n1 @ (vels[1][n] + n2 @ vels[2][n])
        assert np.allclose(fuse(jacs, vels).velocity[n], expected)


def test_inactive_level_changes_nothing():
    rng = np.random.default_rng(4)
    jacs = [rng.normal(size=(2, 1, 2)), rng.normal(size=(2, 2, 2))]
    vels = [rng.normal(size=(2, 2)), rng.normal(size=(2, 2))]
    base = fuse(jacs, vels).velocity
    with_gap = fuse([jacs[0], np.zeros((2, 1, 2)), jacs[1]], [vels[0], np.zeros((2, 2)), vels[1]])
    assert np.allclose(with_gap.velocity, base)


def test_vector_graph_of_fig3_projects_formation_normal_to_target():
    # Target reaching (rank 1 along x) above formation: only the formation's
    # y component survives (Fig. 3).
    j_c = np.array([[[-1.0, 0.0]]])
    v_c = np.array([[1.0, 0.0]])
    v_f = np.array([[0.4, 0.3]])
    res = fuse([j_c, np.eye(2)[None]], [v_c, v_f])
    assert np.allclose(res.contributions[0, 1], [0.0, 0.3])
    assert np.allclose(res.velocity[0], [1.0, 0.3])


def test_bad_projection_name_is_refused():
    with pytest.raises(ValueError, match="successive"):
        fuse([np.zeros((1, 1, 2))], [np.zeros((1, 2))], "damped")


def test_weighted_sum_baseline_adds_velocities_without_projection():
    j_c = np.array([[[-1.0, 0.0]]])
    res = fuse([j_c, np.eye(2)[None]], [np.array([[1.0, 0.0]]), np.array([[0.4, 0.3]])], "weighted")
    assert np.allclose(res.velocity[0], [1.4, 0.3])
