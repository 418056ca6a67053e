from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from musv.control import PIDGains, PIDState, pid_step
from musv.exceptions import ModelParameterError

DT = 0.1


def test_no_derivative_kick_on_the_first_call() -> None:
    gains = PIDGains(kp=2.0, ki=0.0, kd=100.0)
    out, state = pid_step(gains, PIDState(), np.array([1.0]), DT, measurement=np.array([50.0]))
    assert out[0] == pytest.approx(2.0)
    np.testing.assert_array_equal(state.previous_measurement, [50.0])


def test_derivative_acts_on_the_measurement_not_on_setpoint_jumps() -> None:
    gains = PIDGains(kp=0.0, ki=0.0, kd=1.0)
    _, state = pid_step(gains, PIDState(), np.array([0.0]), DT, measurement=np.array([1.0]))
    # The reference jumps (error 0 -> 10) while the measurement stays: no kick.
    out, state = pid_step(gains, state, np.array([10.0]), DT, measurement=np.array([1.0]))
    assert out[0] == 0.0
    # The measurement rises by 0.2 in 0.1 s: D = -kd * 2.
    out, _ = pid_step(gains, state, np.array([10.0]), DT, measurement=np.array([1.2]))
    assert out[0] == pytest.approx(-2.0)
    # A measured rate replaces the backward difference.
    out, _ = pid_step(
        gains,
        state,
        np.array([10.0]),
        DT,
        measurement=np.array([1.2]),
        measurement_rate=np.array([0.5]),
    )
    assert out[0] == pytest.approx(-0.5)


def test_integral_accumulates_ki_e_dt_and_feedforward_adds_before_saturation() -> None:
    gains = PIDGains(kp=1.0, ki=0.5, kd=0.0, output_min=0.0, output_max=10.0)
    state = PIDState()
    for _ in range(10):
        out, state = pid_step(gains, state, np.array([2.0]), DT, measurement=np.zeros(1))
    assert state.integral[0] == pytest.approx(10 * 0.5 * 2.0 * DT)
    assert out[0] == pytest.approx(2.0 + 1.0)
    out, _ = pid_step(gains, state, np.array([2.0]), DT, measurement=np.zeros(1), feedforward=9.0)
    assert out[0] == 10.0


def test_output_leaves_saturation_at_once_when_the_error_changes_sign() -> None:
    gains = PIDGains(kp=1.0, ki=1.0, kd=0.0, output_min=-1.0, output_max=1.0)
    state = PIDState()
    for _ in range(1000):  # 100 s hard against the upper limit
        out, state = pid_step(gains, state, np.array([5.0]), DT, measurement=np.zeros(1))
        assert out[0] == 1.0
    # A free integrator would hold 500 here and stay saturated for ~1000 s.
    assert abs(state.integral[0]) <= 1.0
    out, _ = pid_step(gains, state, np.array([-0.5]), DT, measurement=np.zeros(1))
    assert out[0] < 1.0
    assert out[0] == pytest.approx(-0.5 + state.integral[0] - 0.05)


def test_integration_is_blocked_only_when_it_would_deepen_the_saturation() -> None:
    gains = PIDGains(kp=1.0, ki=1.0, kd=0.0, output_min=-1.0, output_max=1.0)
    start = PIDState(integral=np.array([0.5]))
    zero = np.zeros(1)
    # Held at the upper limit by the feedforward: a positive error would wind up ...
    _, up = pid_step(gains, start, np.array([0.5]), DT, measurement=zero, feedforward=5.0)
    assert up.integral[0] == 0.5
    # ... a negative one pulls back toward the range and is integrated.
    _, down = pid_step(gains, start, np.array([-0.5]), DT, measurement=zero, feedforward=5.0)
    assert down.integral[0] == pytest.approx(0.45)


errors = st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=6)


@settings(deadline=None)
@given(errors, st.floats(0.0, 5.0), st.floats(0.0, 5.0), st.floats(0.0, 5.0))
def test_output_within_limits_and_vectorised_equals_one_at_a_time(e, kp, ki, kd) -> None:
    e = np.array(e)
    n = e.size
    lo, hi = -np.arange(1.0, n + 1), np.arange(1.0, n + 1)
    gains = PIDGains(kp=kp, ki=ki, kd=kd, output_min=lo, output_max=hi)
    state = PIDState()
    outputs = []
    for k in range(3):
        out, state = pid_step(gains, state, e * (k - 1), DT, measurement=e * k)
        assert np.all((out >= lo) & (out <= hi))
        outputs.append(out)
    for i in range(n):
        single = PIDGains(kp=kp, ki=ki, kd=kd, output_min=lo[i], output_max=hi[i])
        s = PIDState()
        for k in range(3):
            out, s = pid_step(single, s, e[i : i + 1] * (k - 1), DT, measurement=e[i : i + 1] * k)
            assert out[0] == outputs[k][i]


def test_zero_inputs_give_zero_output() -> None:
    out, state = pid_step(
        PIDGains(1.0, 1.0, 1.0), PIDState(), np.zeros(3), DT, measurement=np.zeros(3)
    )
    np.testing.assert_array_equal(out, np.zeros(3))
    out, _ = pid_step(PIDGains(1.0, 1.0, 1.0), state, np.zeros(3), DT, measurement=np.zeros(3))
    np.testing.assert_array_equal(out, np.zeros(3))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"kp": -1.0, "ki": 0.0, "kd": 0.0}, "kp"),
        ({"kp": 1.0, "ki": math.nan, "kd": 0.0}, "ki"),
        ({"kp": 1.0, "ki": 0.0, "kd": math.inf}, "kd"),
        ({"kp": 1.0, "ki": 0.0, "kd": 0.0, "output_min": 1.0, "output_max": 1.0}, "output_min"),
        ({"kp": 1.0, "ki": 0.0, "kd": 0.0, "output_max": math.nan}, "output_min"),
    ],
)
def test_invalid_gains_raise_naming_the_parameter(kwargs, name) -> None:
    with pytest.raises(ModelParameterError, match=f"^{name}"):
        PIDGains(**kwargs)


@pytest.mark.parametrize("dt", [0.0, -0.1, math.nan])
def test_invalid_step_raises(dt: float) -> None:
    with pytest.raises(ModelParameterError, match="dt"):
        pid_step(PIDGains(1.0, 0.0, 0.0), PIDState(), np.zeros(1), dt, measurement=np.zeros(1))
