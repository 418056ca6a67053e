from __future__ import annotations

import math

import numpy as np
import pytest

from musv.dynamics import KinematicModel, NomotoModel, VesselModel, euler_step, rk4_step
from musv.exceptions import ModelParameterError


def test_position_integrates_the_commanded_velocity() -> None:
    model = KinematicModel()
    x, u = model.initial_state([[0.0, 0.0], [5.0, 5.0]], [0.0, 0.0], [0.0, 0.0])
    u = model.saturate([[math.pi / 2, 1.5], [math.pi, 2.0]], u, 1.0)
    for step in (euler_step, rk4_step):
        np.testing.assert_allclose(
            step(model.derivative, 0.0, x, u, 1.0), [[0, 1.5], [3.0, 5.0]], atol=1e-12
        )


def test_commands_are_wrapped_and_capped() -> None:
    model = KinematicModel(max_speed=1.5)
    applied = model.saturate([[3 * math.pi, 4.0], [0.0, -1.0]], np.zeros((2, 2)), 0.1)
    np.testing.assert_allclose(applied, [[math.pi, 1.5], [0.0, 0.0]])
    out = model.outputs(np.zeros((2, 2)), applied)
    np.testing.assert_allclose(out.speed, [1.5, 0.0])
    np.testing.assert_allclose(out.yaw_rate, 0.0)


@pytest.mark.parametrize("cap", [0.0, -1.0, math.nan])
def test_invalid_speed_cap_raises(cap: float) -> None:
    with pytest.raises(ModelParameterError, match="max_speed"):
        KinematicModel(max_speed=cap)


@pytest.mark.parametrize("model", [KinematicModel(), NomotoModel()])
def test_both_models_run_in_the_same_simulator_loop(model: VesselModel) -> None:
    dt = 0.1
    x, u = model.initial_state([[0.0, 0.0], [0.0, 10.0]], [0.0, 0.0], [1.0, 0.5])
    start = model.outputs(x, u)
    np.testing.assert_allclose(start.speed, [1.0, 0.5], atol=1e-9)
    for k in range(100):
        u = model.saturate(u, u, dt)  # hold the initial command
        x = rk4_step(model.derivative, k * dt, x, u, dt)
    assert x.shape == (2, len(model.state_names))
    assert u.shape == (2, len(model.command_names))
    # Ten seconds straight ahead at the initial speeds.
    np.testing.assert_allclose(model.outputs(x, u).position, [[10.0, 0.0], [5.0, 10.0]], atol=1e-6)
