"""The compiled closed loop (musv.sim.loop) against the NumPy loop of tests/reference/closed_loop.py.

The reference steps the NumPy vessel models, autopilot, drift and obstacle
motion in Python, calling ``Guidance.step`` each step; the compiled loop
shares only the guidance engine with it. Every column of the log must agree,
on the paper's runs and on every example (drift with regions, a vessel on a
timed track, waypoints, polygons, a heterogeneous fleet). And each compiled
one-vessel function agrees with its NumPy original on random inputs.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference.closed_loop import reference_simulate

from musv.control import AutopilotConfig, AutopilotState, PIDGains, PIDState, autopilot_step, pid_step
from musv.control.autopilot import autopilot_one
from musv.control.pid import pid_one
from musv.disturbances import CurrentRegion, Disturbance, drift_at, pack_drift
from musv.dynamics import NomotoModel, NomotoParams, speed_map, voltage_for_speed
from musv.dynamics.base import VesselOutputs
from musv.dynamics.nomoto import (
    params_table,
    saturate_one,
    speed_of_voltage,
    voltage_of_speed,
    yaw_acceleration,
)
from musv.geometry import wrap_angle, wrap_one
from musv.obstacles import Obstacle, circle_at, pack_motion
from musv.scenario import load_scenario
from musv.simulate import simulate

#: The log's columns compared, floats to ATOL, the rest exactly.
FLOAT_COLUMNS = ("positions", "velocity", "unbounded_velocity", "heading", "task_velocity", "contribution",
                 "actual_heading", "actual_speed", "yaw_rate", "command", "heading_reference",
                 "obstacle_distance", "obstacle_centres")
EXACT_COLUMNS = ("time", "active", "arrived", "leg")
#: [m, m/s, rad, V]: round-off only (on the machine this was written on they are equal).
ATOL = 1e-9

RUNS = [
    ("scenarios/paper/condition1.toml", "ansb", None),
    ("scenarios/paper/condition2.toml", "nsb", None),
    ("scenarios/paper/condition3.toml", "ansb", None),
    ("scenarios/paper/nominal/ansb-2m.toml", None, None),
    ("scenarios/paper/nominal/nsb-10m.toml", None, 300.0),  # the first 300 s of 5123
    ("scenarios/examples/crossing-vessel.toml", None, None),
    ("scenarios/examples/current-transit.toml", None, None),
    ("scenarios/examples/harbour-entrance.toml", None, None),
    ("scenarios/examples/heterogeneous-fleet.toml", None, None),
    ("scenarios/examples/reconfigure-gap.toml", None, None),
    ("scenarios/examples/survey-wedge.toml", None, None),
]
#: Runs with the heading reference's turn rate limited (``[simulation] heading_rate_limit``):
#: (path, method, max_time, the limit, the stated rate [deg/s]).
LIMITED = [
    ("scenarios/paper/nominal/ansb-10m.toml", None, 200.0, "model", None),
    ("scenarios/examples/crossing-vessel.toml", None, None, "stated", 4.0),
    ("scenarios/examples/current-transit.toml", None, 300.0, "model", None),
    ("scenarios/paper/condition1.toml", "ansb", None, "stated", 20.0),
]


def _unfiltered(s):
    """``s`` without the safety filter: the NumPy loop has none (test_safety_in_engine checks it)."""
    f = s.guidance.safety_filter
    return replace(s, guidance=replace(s.guidance, safety_filter=replace(f, enabled=False)))


def _compare(s):
    s = _unfiltered(s)
    ours, ref = simulate(s), reference_simulate(s)
    assert ours.completed == ref.completed and ours.labels == ref.labels
    for column in EXACT_COLUMNS:
        assert np.array_equal(getattr(ours, column), getattr(ref, column)), column
    for column in FLOAT_COLUMNS:
        np.testing.assert_allclose(getattr(ours, column), getattr(ref, column), rtol=0, atol=ATOL,
                                   err_msg=column)
    return ours


@pytest.mark.parametrize(("path", "method", "max_time"), RUNS)
def test_the_compiled_loop_logs_what_the_numpy_loop_logs(path, method, max_time):
    s = load_scenario(path)
    if method is not None:
        s = s.with_method(method)
    if max_time is not None:
        s = replace(s, simulation=replace(s.simulation, max_time=max_time))
    _compare(s)


@pytest.mark.parametrize(("path", "method", "max_time", "limit", "rate_deg_s"), LIMITED)
def test_the_compiled_loop_limits_the_heading_rate_as_the_numpy_loop(path, method, max_time, limit,
                                                                     rate_deg_s):
    s = load_scenario(path)
    if method is not None:
        s = s.with_method(method)
    sim = replace(s.simulation, heading_rate_limit=limit,
                  heading_rate=math.inf if rate_deg_s is None else math.radians(rate_deg_s))
    if max_time is not None:
        sim = replace(sim, max_time=max_time)
    limited = replace(s, simulation=sim)
    log = _compare(limited)
    # The limit held, and had something to hold: no reference turned by more than
    # rate x dt in a step, where eq. 7's heading did.
    allowed = limited.heading_rates() * sim.dt
    assert np.all(np.abs(wrap_angle(np.diff(log.heading_reference, axis=0))) <= allowed + 1e-12)
    assert np.any(np.abs(wrap_angle(np.diff(log.heading, axis=0))) > 2 * allowed)


def test_the_examples_exercise_what_the_loop_steps():
    """The runs above cover every feature of the loop, or the comparison would not test it."""
    scenarios = [load_scenario(p) for p, _, _ in RUNS]
    assert any(s.simulation.model == "nomoto" for s in scenarios)
    assert any(s.environment.regions and s.simulation.drift_compensation for s in scenarios)
    assert any(o.track for s in scenarios for o in s.obstacles)
    assert any(o.shape == "polygon" for s in scenarios for o in s.obstacles)
    assert any(s.n_legs > 1 for s in scenarios)
    assert any(s.simulation.speed_reference == "projected" for s in scenarios)


# ---------------------------------------------------------------- one vessel at a time

finite = st.floats(-1e3, 1e3, allow_nan=False)
angles = st.one_of(st.floats(-50.0, 50.0, allow_nan=False),
                   st.sampled_from([math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 0.0, -0.0]))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(a=angles)
def test_wrap_one_is_wrap_angle(a):
    assert wrap_one(a) == float(wrap_angle(a))


PARAMS = NomotoParams(K=0.3, T=0.5, alpha=0.01, rudder_rate_limit=0.4)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(voltage=st.floats(-5.0, 20.0), speed=st.floats(-0.5, 2.0), r=st.floats(-1.0, 1.0),
       rudder=st.floats(-1.5, 1.5), previous=st.floats(-0.6, 0.6), psi=st.floats(-4.0, 4.0))
def test_the_one_vessel_model_is_the_numpy_model(voltage, speed, r, rudder, previous, psi):
    row = params_table(PARAMS, 1)[0]
    model = NomotoModel(PARAMS)
    x, u = np.array([[1.0, 2.0, psi, r]]), np.array([[rudder, voltage]])
    assert speed_of_voltage(row, voltage) == float(model.outputs(x, u).speed[0])
    assert voltage_of_speed(row, speed) == float(voltage_for_speed(PARAMS, speed))
    assert yaw_acceleration(row, r, rudder) == float(model.derivative(0.0, x, u)[0, 3])
    applied = model.saturate(u, np.array([[previous, 0.0]]), 0.1)[0]
    assert saturate_one(row, rudder, voltage, previous, 0.1) == (float(applied[0]), float(applied[1]))
    assert float(speed_map(PARAMS, np.clip(voltage, 0.0, 13.25))) == speed_of_voltage(row, voltage)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(gains=st.tuples(st.floats(0, 5), st.floats(0, 1), st.floats(0, 2)), integral=st.floats(-3, 3),
       errors=st.lists(st.floats(-4, 4), min_size=1, max_size=6), rate=st.floats(-2, 2),
       feedforward=st.floats(-1, 1))
def test_pid_one_is_pid_step(gains, integral, errors, rate, feedforward):
    g = PIDGains(*gains, output_min=-1.0, output_max=2.0)
    state = PIDState(integral=integral)
    mine = integral
    for e in errors:
        out, state = pid_step(g, state, np.array([e]), 0.1, measurement=np.array([0.0]),
                              measurement_rate=np.array([rate]), feedforward=feedforward)
        ours, mine = pid_one(*gains, -1.0, 2.0, mine, e, rate, feedforward, 0.1)
        assert ours == float(out[0]) and mine == float(np.asarray(state.integral).ravel()[0])


@settings(max_examples=100, deadline=None, derandomize=True)
@given(steps=st.lists(st.tuples(st.floats(-4, 4), st.floats(0, 1.5), st.floats(-4, 4), st.floats(0, 1.2),
                                st.floats(-0.3, 0.3)), min_size=1, max_size=8))
def test_autopilot_one_is_autopilot_step(steps):
    config = AutopilotConfig.for_vessel(PARAMS)
    row = params_table(PARAMS, 1)[0]
    state, memory = AutopilotState(), np.array([0.0, 0.0, math.nan])
    heading_gains, speed_gains = np.array([1.0, 0.001, 1.0]), np.array([2.0, 0.001, 0.001])
    for href, sref, heading, speed, yaw in steps:
        outputs = VesselOutputs(np.zeros((1, 2)), np.array([heading]), np.array([speed]), np.array([yaw]))
        rudder, voltage, state = autopilot_step(config, np.array([href]), np.array([sref]), outputs, state,
                                                0.1)
        ours = autopilot_one(row, heading_gains, speed_gains, memory, href, sref, heading, speed, yaw, 0.1)
        assert ours == (float(rudder[0]), float(voltage[0]))


def test_the_drift_is_the_disturbance_drift():
    region = CurrentRegion(vertices=((0.0, 0.0), (50.0, 0.0), (50.0, 40.0), (10.0, 60.0)),
                           velocity=(0.3, -0.2))
    second = CurrentRegion(vertices=((20.0, 20.0), (80.0, 20.0), (80.0, 80.0)), velocity=(-0.1, 0.4))
    d = Disturbance(current=(0.05, 0.1), regions=(region, second), wind_drift=(0.02, -0.01))
    packed = pack_drift([d])
    rng = np.random.default_rng(3)
    points = rng.uniform(-20, 100, (2000, 2))
    expected = d.drift(points)
    ours = np.array([drift_at(packed, 0, x, y) for x, y in points])
    assert np.array_equal(ours, expected)


def test_the_obstacles_move_as_their_specs_say():
    obstacles = (Obstacle(centre=(5.0, 6.0), radius=2.0, velocity=(0.3, -0.1)),
                 Obstacle(radius=3.0, track=((10.0, 0.0, 0.0), (40.0, 30.0, -15.0), (70.0, 30.0, 45.0))),
                 Obstacle(shape="polygon", vertices=((0.0, 0.0), (1.0, 0.0), (0.0, 1.0))))
    motion = pack_motion([obstacles])
    for t in np.concatenate([np.linspace(-5.0, 90.0, 400), [10.0, 40.0, 70.0]]):
        for q in range(2):
            cx, cy, vx, vy = circle_at(motion, 0, q, t)
            assert (cx, cy) == tuple(obstacles[q].centre_at(t)), (q, t)
            assert (vx, vy) == tuple(obstacles[q].velocity_at(t)), (q, t)
