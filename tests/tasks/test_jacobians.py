"""Each task's Jacobian against central finite differences of its sigma.

The engine's per-vessel geometry functions return the task value and its
Jacobian row together; the row must be the gradient of the value.
"""

from __future__ import annotations

import numpy as np
import pytest

from musv.obstacles import Obstacle, boundary
from musv.tasks.avoidance import vessel_distance
from musv.tasks.formation import formation_error
from musv.tasks.target import target_distance

H = 1e-6


def _fd(f, p):
    """Central-difference gradient of the scalar ``f`` at ``p`` (2,)."""
    out = np.empty(2)
    for axis in range(2):
        dp = np.zeros(2)
        dp[axis] = H
        out[axis] = (f(p + dp) - f(p - dp)) / (2 * H)
    return out


@pytest.mark.parametrize("seed", range(5))
def test_target_and_vessel_rows_are_gradients(seed):
    rng = np.random.default_rng(seed)
    p, q = rng.uniform(-30, 30, size=(2, 2))
    d, jx, jy = target_distance(p[0], p[1], q[0], q[1])
    assert np.allclose([jx, jy], _fd(lambda x: target_distance(x[0], x[1], q[0], q[1])[0], p),
                       atol=1e-6)
    d, ux, uy = vessel_distance(p[0], p[1], q[0], q[1], 1, 0)
    assert np.allclose([ux, uy], _fd(lambda x: vessel_distance(x[0], x[1], q[0], q[1], 1, 0)[0], p),
                       atol=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_obstacle_normals_are_gradients_of_the_boundary_distance(seed):
    rng = np.random.default_rng(seed)
    circles = (Obstacle((5.0, 40.0), 3.0, 1.0), Obstacle((-40.0, 0.0), 2.0, 0.5))
    # and a concave polygon, away from the points so that no kink is in reach
    ell = Obstacle(shape="polygon", influence_radius=2.0, vertices=(
        (40.0, 40.0), (60.0, 40.0), (60.0, 50.0), (50.0, 50.0), (50.0, 60.0), (40.0, 60.0)))
    obstacles = (*circles, ell)
    for p in rng.uniform(-30, 30, size=(4, 2)):
        _, normal, _ = boundary(obstacles, p[None], 0.0)
        for k in range(len(obstacles)):
            numeric = _fd(lambda x, k=k: boundary(obstacles, x[None], 0.0)[0][0, k], p)
            assert np.allclose(normal[0, k], numeric, atol=1e-6)


def test_formation_jacobian_is_the_identity():
    # sigma_f = p_i - c with the centre held for the step: the error moves one for one.
    p, c, o = np.array([3.0, -2.0]), np.array([1.0, 1.0]), np.array([5.0, 0.0])
    for axis in range(2):
        dp = np.zeros(2)
        dp[axis] = H
        plus = np.array(formation_error(*(p + dp), *c, *o))
        minus = np.array(formation_error(*(p - dp), *c, *o))
        assert np.allclose((minus - plus) / (2 * H), np.eye(2)[axis], atol=1e-6)
