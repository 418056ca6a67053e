from __future__ import annotations

import math

import numpy as np
import pytest

from musv.control import AutopilotConfig, AutopilotState, autopilot_step
from musv.dynamics import NomotoModel, NomotoParams, VesselOutputs, rk4_step, stack_params
from musv.dynamics.validation import closed_loop_step, step_metrics

DEG = math.pi / 180.0
DT = 0.1


def measured(heading_deg, speed=1.0, yaw_rate=0.0) -> VesselOutputs:
    h = np.radians(np.atleast_1d(np.asarray(heading_deg, dtype=float)))
    n = h.size
    return VesselOutputs(np.zeros((n, 2)), h, np.full(n, speed), np.full(n, yaw_rate))


def test_paper_gains_and_limits() -> None:
    config = AutopilotConfig.for_vessel()
    assert (config.heading.kp, config.heading.ki, config.heading.kd) == (1.0, 0.001, 1.0)
    assert (config.speed.kp, config.speed.ki, config.speed.kd) == (2.0, 0.001, 0.001)
    assert config.heading.output_max == pytest.approx(35 * DEG)
    assert (config.speed.output_min, config.speed.output_max) == (0.0, 13.25)


@pytest.mark.parametrize(
    ("heading", "reference", "sign"), [(179.0, -179.0, 1.0), (-179.0, 179.0, -1.0)]
)
def test_heading_error_takes_the_short_way_across_180_deg(heading, reference, sign) -> None:
    config = AutopilotConfig.for_vessel()
    rudder, _, _ = autopilot_step(
        config, [reference * DEG], [1.0], measured(heading), AutopilotState(), DT
    )
    # 2 deg the short way (not 358 deg the long way, which would saturate the other side).
    assert rudder[0] == pytest.approx(sign * 2 * DEG * (1.0 + 0.001 * DT))


def test_vessel_turns_2_deg_across_180_deg_in_closed_loop() -> None:
    model = NomotoModel()
    config = AutopilotConfig.for_vessel()
    x, u = model.initial_state([[0.0, 0.0]], [179 * DEG], [1.0])
    state = AutopilotState()
    headings = []
    for k in range(300):
        out = model.outputs(x, u)
        rudder, voltage, state = autopilot_step(config, [-179 * DEG], [1.0], out, state, DT)
        u = model.saturate(np.column_stack([rudder, voltage]), u, DT)
        x = rk4_step(model.derivative, k * DT, x, u, DT)
        headings.append(x[0, 2])
    # The continuous heading went up by 2 deg (through 180), never down toward 0.
    assert min(headings) >= 179 * DEG - 1e-9
    assert headings[-1] == pytest.approx(181 * DEG, abs=0.1 * DEG)


def test_rudder_saturates_at_the_stop_for_large_errors() -> None:
    config = AutopilotConfig.for_vessel()
    rudder, _, _ = autopilot_step(config, [-90 * DEG], [1.0], measured(0.0), AutopilotState(), DT)
    assert rudder[0] == pytest.approx(-35 * DEG)


def test_speed_step_tracked_within_a_second_without_steady_state_error() -> None:
    _, speed = closed_loop_step(NomotoParams(), 0.0, 0.5, 1.0, 20.0)
    m = step_metrics(speed, 0.5, 1.0, 0.01, DT)
    assert m.settling_time <= 1.0
    assert m.final_error < 1e-5


def test_heading_step_converges() -> None:
    heading, _ = closed_loop_step(NomotoParams(), 30 * DEG, 1.0, 1.0, 60.0)
    m = step_metrics(np.degrees(heading), 0.0, 30.0, 1.0, DT)
    assert m.overshoot < 1.0
    assert m.final_error < 0.5


def test_voltage_leaves_saturation_as_soon_as_the_speed_reference_drops() -> None:
    model = NomotoModel()
    config = AutopilotConfig.for_vessel()
    x, u = model.initial_state([[0.0, 0.0]], [0.0], [1.0])
    state = AutopilotState()
    for k in range(3000):  # 300 s asking for 1.5 m/s, above the 1.057 m/s top speed
        rudder, voltage, state = autopilot_step(
            config, [0.0], [1.5], model.outputs(x, u), state, DT
        )
        u = model.saturate(np.column_stack([rudder, voltage]), u, DT)
        x = rk4_step(model.derivative, k * DT, x, u, DT)
    assert voltage[0] == 13.25
    _, voltage, _ = autopilot_step(config, [0.0], [0.5], model.outputs(x, u), state, DT)
    assert voltage[0] < 13.25 - 4.0


def test_heterogeneous_fleet_gets_each_vessels_limits_and_feedforward() -> None:
    small = NomotoParams(rudder_limit=20 * DEG, k2=0.2, voltage_max=12.0)
    fleet = stack_params([NomotoParams(), small])
    config = AutopilotConfig.for_vessel(fleet)
    out = measured([0.0, 0.0], speed=0.8)
    rudder, voltage, _ = autopilot_step(
        config, [90 * DEG, 90 * DEG], [0.8, 0.8], out, AutopilotState(), DT
    )
    np.testing.assert_allclose(rudder, [35 * DEG, 20 * DEG])
    for i, p in enumerate([NomotoParams(), small]):
        one, v1, _ = autopilot_step(
            AutopilotConfig.for_vessel(p),
            [90 * DEG],
            [0.8],
            measured(0.0, 0.8),
            AutopilotState(),
            DT,
        )
        assert (rudder[i], voltage[i]) == (one[0], v1[0])
    assert voltage[0] != voltage[1]


def test_zero_inputs_give_finite_commands() -> None:
    config = AutopilotConfig.for_vessel()
    out = VesselOutputs(np.zeros((3, 2)), np.zeros(3), np.zeros(3), np.zeros(3))
    state = AutopilotState()
    for _ in range(2):
        rudder, voltage, state = autopilot_step(config, np.zeros(3), np.zeros(3), out, state, DT)
        np.testing.assert_array_equal(rudder, 0.0)
        assert np.all(np.isfinite(voltage)) and np.all(voltage >= 0.0)
