from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from musv.dynamics import (
    NomotoModel,
    NomotoParams,
    rk4_step,
    speed_map,
    stack_params,
    steady_yaw_rate,
    turning_radius,
    voltage_for_speed,
)
from musv.dynamics.validation import turning_circle_radius, zigzag
from musv.exceptions import ModelParameterError

DEG = math.pi / 180.0
DOLPHIN = NomotoParams()


def simulate(model: NomotoModel, command: np.ndarray, steps: int, dt: float = 0.1) -> np.ndarray:
    """States (steps, N, 4) of a fleet started at rest-on-course at full voltage."""
    n = command.shape[0]
    x, u = model.initial_state(np.zeros((n, 2)), np.zeros(n), np.full(n, 1.0))
    u = model.saturate(command, u, dt)
    states = []
    for k in range(steps):
        x = rk4_step(model.derivative, k * dt, x, u, dt)
        states.append(x)
    return np.array(states)


def test_defaults_are_the_dolphin_i_values_of_the_paper() -> None:
    p = DOLPHIN
    assert (p.K, p.T, p.alpha, p.k1, p.k2, p.k3) == (0.287, 0.410, 0.009, -0.006, 0.159, 0.004)
    assert p.rudder_limit == pytest.approx(35 * DEG)
    assert (p.voltage_min, p.voltage_max) == (0.0, 13.25)
    # r_deg = r_rad * 180/pi turns alpha r_deg^3 into alpha (180/pi)^2 r_rad^3 (in rad/s units).
    assert p.alpha_rad == pytest.approx(0.009 * (180 / math.pi) ** 2)


def test_alpha_zero_rudder_step_matches_the_analytic_response() -> None:
    p = replace(DOLPHIN, alpha=0.0)
    dt, delta = 0.1, 35 * DEG
    r = simulate(NomotoModel(p), np.array([[delta, 13.25]]), 50, dt)[:, 0, 3]
    t = dt * np.arange(1, 51)
    exact = p.K * delta * (1 - np.exp(-t / p.T))
    # With alpha = 0 the step response is linear: RK4 multiplies the distance to
    # K delta by R(h) = 1 - h + h^2/2 - h^3/6 + h^4/24 per step instead of
    # exp(-h), h = dt/T = 0.24, an error of h^5/120 = 7e-6 per step; summed over
    # the transient, |R^k - exp(-kh)| <= max_k k exp(-h)^(k-1) * 7e-6 = 1.4e-5.
    # 2e-5 of K delta bounds that with margin; Euler misses it by 2500x.
    assert np.max(np.abs(r - exact)) <= 2e-5 * p.K * delta


def test_steady_turning_radius_at_full_rudder_is_the_papers_8_m_within_10_percent() -> None:
    radius = turning_circle_radius(DOLPHIN, 35 * DEG, 13.25)
    assert radius == pytest.approx(8.0, rel=0.10)
    # The simulated circle is the analytic steady turn u / r_ss.
    assert radius == pytest.approx(float(turning_radius(DOLPHIN, 35 * DEG, 13.25)), abs=0.01)


def test_degree_reading_gives_7_deg_per_s_at_full_rudder() -> None:
    # r + 0.009 r^3 = 0.287 * 35 in deg/s: the reading that fits the paper.
    r_deg = float(steady_yaw_rate(DOLPHIN, 35 * DEG)) / DEG
    assert r_deg == pytest.approx(6.98, abs=0.01)
    assert r_deg + 0.009 * r_deg**3 == pytest.approx(0.287 * 35)


def test_speed_map_peaks_at_1_057_m_per_s_at_13_25_v() -> None:
    volts = np.linspace(0.0, 20.0, 20001)
    u = speed_map(DOLPHIN, volts)
    assert volts[np.argmax(u)] == pytest.approx(13.25, abs=1e-3)
    assert np.max(u) == pytest.approx(1.057375, abs=1e-6)
    assert DOLPHIN.max_speed == pytest.approx(1.057375, abs=1e-12)


@given(st.floats(0.0, 1.0))
def test_inverse_speed_map_round_trips_on_the_rising_branch(fraction: float) -> None:
    n = fraction * 13.25
    assert voltage_for_speed(DOLPHIN, speed_map(DOLPHIN, n)) == pytest.approx(n, abs=2e-4)
    u = 0.004 + fraction * (DOLPHIN.max_speed - 0.004)
    assert speed_map(DOLPHIN, voltage_for_speed(DOLPHIN, u)) == pytest.approx(u, abs=1e-9)


def test_inverse_speed_map_clips_unreachable_speeds_to_the_voltage_range() -> None:
    np.testing.assert_allclose(voltage_for_speed(DOLPHIN, [-1.0, 0.0, 5.0]), [0.0, 0.0, 13.25])


@settings(deadline=None)
@given(st.floats(-math.pi / 2, math.pi / 2), st.floats(0.0, 0.05), st.floats(0.05, 2.0))
def test_steady_yaw_rate_solves_the_cubic_of_eq_6(rudder: float, alpha: float, k: float) -> None:
    p = replace(DOLPHIN, alpha=alpha, K=k)
    r = float(steady_yaw_rate(p, rudder))
    assert p.alpha_rad * r**3 + r == pytest.approx(k * rudder, abs=1e-12)


def test_steady_yaw_rate_is_reached_in_simulation_and_radius_is_infinite_amidships() -> None:
    r_end = simulate(NomotoModel(), np.array([[10 * DEG, 13.25]]), 100)[-1, 0, 3]
    assert r_end == pytest.approx(float(steady_yaw_rate(DOLPHIN, 10 * DEG)), rel=1e-9)
    assert turning_radius(DOLPHIN, 0.0, 13.25) == math.inf


def test_zigzag_overshoots_are_positive_and_grow_with_a_slow_rudder() -> None:
    ideal = zigzag(DOLPHIN, 10 * DEG, 13.25)
    assert ideal.first_overshoot > 0 and ideal.second_overshoot > 0
    assert ideal.period > 0
    slow = zigzag(replace(DOLPHIN, rudder_rate_limit=5 * DEG), 10 * DEG, 13.25)
    assert slow.first_overshoot > ideal.first_overshoot
    assert slow.period > ideal.period


def test_positive_rudder_turns_to_starboard_and_heading_90_moves_along_y() -> None:
    model = NomotoModel()
    x = np.array([[0.0, 0.0, math.pi / 2, 0.0]])
    dx = model.derivative(0.0, x, np.array([[10 * DEG, 13.25]]))
    assert dx[0, 3] > 0
    np.testing.assert_allclose(dx[0, :2], [0.0, DOLPHIN.max_speed], atol=1e-12)


def test_heterogeneous_fleet_vectorised_equals_one_vessel_at_a_time() -> None:
    other = NomotoParams(K=0.5, T=1.0, alpha=0.002, k1=-0.004, k2=0.2, k3=0.0, voltage_max=20.0)
    command = np.array([[20 * DEG, 12.0], [20 * DEG, 12.0]])
    fleet = simulate(NomotoModel(stack_params([DOLPHIN, other])), command, 40)
    alone = [simulate(NomotoModel(p), command[:1], 40)[:, 0] for p in (DOLPHIN, other)]
    np.testing.assert_allclose(fleet[:, 0], alone[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fleet[:, 1], alone[1], rtol=1e-12, atol=1e-12)
    # Same command, different vessels, different responses.
    assert abs(fleet[-1, 0, 3] - fleet[-1, 1, 3]) > 0.01
    assert np.linalg.norm(fleet[-1, 0, :2] - fleet[-1, 1, :2]) > 1.0


@pytest.mark.parametrize(
    ("changes", "name", "expected"),
    [
        ({"T": 0.0}, "T", "> 0"),
        ({"T": -0.4}, "T", "> 0"),
        ({"K": 0.0}, "K", "> 0"),
        ({"K": -0.287}, "K", "> 0"),
        ({"alpha": -0.009}, "alpha", ">= 0"),
        ({"K": math.nan}, "K", "NaN"),
        ({"k2": 0.0}, "k2", "> 0"),
        ({"k1": math.inf}, "k1", "finite"),
        ({"rudder_limit": 0.0}, "rudder_limit", "(0, pi/2]"),
        ({"rudder_limit": 2.0}, "rudder_limit", "(0, pi/2]"),
        ({"rudder_rate_limit": 0.0}, "rudder_rate_limit", "> 0"),
        ({"voltage_min": -1.0}, "voltage_min", ">= 0"),
        ({"voltage_max": 0.0}, "voltage_max", "> voltage_min"),
        ({"voltage_max": 20.0}, "voltage_max", "13.25 V, the peak"),
        ({"k3": -2.0}, "voltage_max", "forward speed"),
        ({"K": np.ones((2, 2))}, "K", "(N,) array"),
        ({"K": np.array([0.287, -1.0])}, "K", "> 0"),
    ],
)
def test_impossible_parameters_raise_naming_the_parameter(changes, name, expected) -> None:
    with pytest.raises(ModelParameterError) as caught:
        replace(DOLPHIN, **changes)
    message = str(caught.value)
    assert message.startswith(f"{name}: expected")
    assert expected in message


def test_per_vessel_lists_become_read_only_arrays() -> None:
    p = NomotoParams(K=[0.2, 0.3])
    np.testing.assert_allclose(steady_yaw_rate(p, [0.1, 0.1]) > 0, True)
    with pytest.raises(ValueError, match="read-only"):
        p.K[0] = 1.0


def test_per_vessel_arrays_must_share_one_length() -> None:
    with pytest.raises(ModelParameterError, match="one length N"):
        NomotoParams(K=np.array([0.2, 0.3]), T=np.array([0.4, 0.4, 0.4]))
    with pytest.raises(ModelParameterError, match="at least one"):
        stack_params([])


def test_zero_inputs_give_finite_results() -> None:
    model = NomotoModel()
    x, u = model.initial_state(np.zeros((2, 2)), np.zeros(2), np.zeros(2))
    dx = model.derivative(0.0, np.zeros((2, 4)), np.zeros((2, 2)))
    out = model.outputs(x, u)
    for a in (x, u, dx, out.position, out.heading, out.speed, out.yaw_rate):
        assert np.all(np.isfinite(a))
    # At 0 V the speed map still gives k3 = 4 mm/s.
    np.testing.assert_allclose(out.speed, 0.004)
    assert np.all(np.isfinite(steady_yaw_rate(replace(DOLPHIN, alpha=0.0), 0.0)))


def test_saturate_applies_rudder_stop_voltage_range_and_rate_limit() -> None:
    model = NomotoModel(replace(DOLPHIN, rudder_rate_limit=10 * DEG))
    previous = np.zeros((3, 2))
    applied = model.saturate([[1.0, 20.0], [-1.0, -3.0], [0.5 * DEG, 5.0]], previous, 0.1)
    np.testing.assert_allclose(applied[:, 0], [1 * DEG, -1 * DEG, 0.5 * DEG])
    np.testing.assert_allclose(applied[:, 1], [13.25, 0.0, 5.0])
    # Without a rate limit the rudder goes straight to its stop.
    stop = NomotoModel().saturate([[1.0, 5.0]], np.zeros((1, 2)), 0.1)[0, 0]
    assert stop == pytest.approx(35 * DEG)
    with pytest.raises(ModelParameterError, match="dt"):
        model.saturate(previous, previous, 0.0)


def test_outputs_wrap_the_continuous_heading_and_use_the_applied_voltage() -> None:
    model = NomotoModel()
    out = model.outputs(np.array([[1.0, 2.0, 3 * math.pi + 0.1, 0.2]]), np.array([[0.0, 10.0]]))
    assert out.heading[0] == pytest.approx(-math.pi + 0.1)
    assert out.speed[0] == pytest.approx(float(speed_map(DOLPHIN, 10.0)))
    np.testing.assert_allclose(out.position, [[1.0, 2.0]])
    assert out.yaw_rate[0] == 0.2


def test_initial_state_holds_the_requested_speeds_and_checks_shapes() -> None:
    model = NomotoModel()
    x, u = model.initial_state([[1.0, 2.0], [3.0, 4.0]], [0.5, -0.5], [0.5, 1.0])
    np.testing.assert_allclose(x, [[1.0, 2.0, 0.5, 0.0], [3.0, 4.0, -0.5, 0.0]])
    np.testing.assert_allclose(model.outputs(x, u).speed, [0.5, 1.0], atol=1e-9)
    with pytest.raises(ModelParameterError, match="positions"):
        model.initial_state([1.0, 2.0], [0.0], [1.0])
    with pytest.raises(ModelParameterError, match="speeds"):
        model.initial_state([[1.0, 2.0]], [0.0], [1.0, 2.0])
    with pytest.raises(ModelParameterError, match="headings"):
        model.initial_state([[1.0, 2.0]], [math.nan], [1.0])
