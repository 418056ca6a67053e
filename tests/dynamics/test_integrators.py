from __future__ import annotations

import math

import numpy as np
import pytest

from musv.dynamics.integrators import euler_step, rk4_step


def decay(t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """dx/dt = -x + u: exact solution known, one column per vessel."""
    return -x + u


def run(step, dt: float, t_end: float = 1.0) -> np.ndarray:
    x = np.array([[1.0], [2.0]])
    u = np.zeros((2, 1))
    for k in range(round(t_end / dt)):
        x = step(decay, k * dt, x, u, dt)
    return x


@pytest.mark.parametrize(("step", "order"), [(euler_step, 1), (rk4_step, 4)])
def test_global_error_shrinks_at_the_integrators_order(step, order) -> None:
    exact = np.array([[1.0], [2.0]]) * math.exp(-1.0)
    coarse = np.max(np.abs(run(step, 0.1) - exact))
    fine = np.max(np.abs(run(step, 0.05) - exact))
    # Halving dt divides the error by about 2**order.
    assert coarse / fine == pytest.approx(2.0**order, rel=0.1)


def test_rk4_single_step_is_the_fourth_order_taylor_polynomial() -> None:
    h = 0.3
    x = rk4_step(decay, 0.0, np.array([[1.0]]), np.zeros((1, 1)), h)
    assert x[0, 0] == pytest.approx(1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24, rel=1e-14)


def test_steps_are_pure_and_keep_the_fleet_shape() -> None:
    x = np.ones((3, 2))
    before = x.copy()
    for step in (euler_step, rk4_step):
        out = step(lambda t, x, u: u, 0.0, x, np.full((3, 2), 2.0), 0.5)
        assert out.shape == (3, 2)
        # A constant derivative is integrated exactly by both.
        np.testing.assert_allclose(out, before + 1.0)
    np.testing.assert_array_equal(x, before)
