"""Pseudo-inverse and null-space projector properties on random Jacobians."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from musv.nsb import null_projector, pinv
from musv.nsb.pinv import RANK_TOL

# Realistic magnitudes: entries on a 1e-6 grid (no subnormal round-off games).
finite = st.floats(-10, 10, allow_nan=False, width=64).map(lambda x: round(x, 6))


def jacobians(rows: int):
    return arrays(np.float64, (4, rows, 2), elements=finite)


@settings(max_examples=200, deadline=None)
@given(jac=st.one_of(jacobians(1), jacobians(2)))
def test_projector_is_symmetric_idempotent_and_annihilated_by_j(jac):
    n = null_projector(jac)
    assert np.allclose(n @ n, n, atol=1e-9)
    assert np.allclose(n, np.swapaxes(n, -1, -2), atol=1e-12)
    assert np.allclose(jac @ n, 0.0, atol=1e-7 * (1 + np.abs(jac).max()))


@settings(max_examples=200, deadline=None)
@given(jac=st.one_of(jacobians(1), jacobians(2)))
def test_pinv_satisfies_penrose_conditions(jac):
    jp = pinv(jac)
    tol = 1e-7 * (1 + np.abs(jac).max()) ** 2
    assert np.allclose(jac @ jp @ jac, jac, atol=tol)
    assert np.allclose(jp @ jac @ jp, jp, atol=1e-6 * (1 + np.abs(jp).max()) ** 2)
    assert np.allclose(np.swapaxes(jac @ jp, -1, -2), jac @ jp, atol=1e-8)
    assert np.allclose(np.swapaxes(jp @ jac, -1, -2), jp @ jac, atol=1e-8)


def test_rank_one_row_matches_closed_form():
    j = np.array([[[3.0, 4.0]]])
    assert np.allclose(pinv(j), j.transpose(0, 2, 1) / 25.0)
    assert np.allclose(null_projector(j)[0], np.eye(2) - np.outer([3, 4], [3, 4]) / 25.0)


def test_zero_jacobian_is_a_no_op():
    j = np.zeros((3, 1, 2))
    assert np.array_equal(pinv(j), np.zeros((3, 2, 1)))
    assert np.array_equal(null_projector(j), np.broadcast_to(np.eye(2), (3, 2, 2)))


def test_matches_numpy_on_full_rank():
    rng = np.random.default_rng(1)
    j = rng.normal(size=(5, 2, 2))
    assert np.allclose(pinv(j), np.linalg.pinv(j))


@settings(max_examples=200, deadline=None)
@given(jac=st.one_of(jacobians(1), jacobians(2)))
def test_matches_numpy_svd_pinv(jac):
    # The closed forms against LAPACK's SVD, rank-deficient stacks included,
    # with the same rank rule: singular values at or below RANK_TOL (absolute)
    # count as zero. (NumPy's own cutoff is relative: [[0, 1e-5], [1e-5, 1]],
    # singular values 1 and 1e-10, is rank 2 to np.linalg.pinv(rcond=1e-12)
    # and rank 1 here.) A singular value within round-off of the threshold
    # could go either way, so such draws are skipped.
    u, sv, vt = np.linalg.svd(jac, full_matrices=False)
    assume(not np.any(np.abs(sv - RANK_TOL) < 1e-3 * RANK_TOL))
    inverse = np.where(sv > RANK_TOL, 1.0 / np.where(sv > RANK_TOL, sv, 1.0), 0.0)
    reference = np.swapaxes(vt, -1, -2) @ (inverse[..., None] * np.swapaxes(u, -1, -2))
    assert np.allclose(pinv(jac), reference, atol=1e-7)


def test_rank_one_square_matrix_is_not_inverted():
    j = np.array([[[1.0, 2.0], [2.0, 4.0]]])
    assert np.allclose(pinv(j), np.linalg.pinv(j))
    assert np.allclose(null_projector(j)[0], np.eye(2) - np.outer([1, 2], [1, 2]) / 5.0)


def test_a_task_of_more_than_two_rows_is_refused():
    import pytest

    with pytest.raises(ValueError, match="m in"):
        pinv(np.zeros((1, 3, 2)))
