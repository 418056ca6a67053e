"""A current moves the vessels, not the guidance's picture of the water."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers import make_scenario

from musv.disturbances import CurrentRegion, Disturbance
from musv.exceptions import ScenarioError
from musv.metrics import compute_metrics
from musv.scenario import SimulationSpec, parse_scenario
from musv.simulate import simulate


def test_piecewise_current_and_wind_drift():
    d = Disturbance(current=(0.1, 0.0), wind_drift=(0.0, 0.05), regions=(
        CurrentRegion(((0, 0), (10, 0), (10, 10), (0, 10)), (0.0, -0.5)),))
    v = d.drift(np.array([[5.0, 5.0], [20.0, 5.0]]))
    assert np.allclose(v, [[0.0, -0.45], [0.1, 0.05]])


def test_kinematic_vessel_is_set_by_the_current_and_compensates_after_one_step():
    # NSB plans 0.1 m/s along x (lambda_c = 0.001, 100 m out); a 0.5 m/s cross current.
    s = make_scenario([[0.0, 0.0]], target=(100.0, 0.0), size=1e-9, method="nsb")
    s = replace(s, simulation=SimulationSpec(max_time=3.0, drift_time_constant=0.0),
                environment=Disturbance(current=(0.0, 0.5)))
    log = simulate(s)
    assert np.allclose(log.velocity[0, 0], [0.1, 0.0])  # the plan does not know the current
    assert np.allclose(log.positions[1, 0], [0.1, 0.5])  # first step: set by the current
    # from then on the vessel has measured the drift and holds the plan over ground
    step = log.positions[2, 0] - log.positions[1, 0]
    assert np.allclose(step, log.velocity[1, 0] * log.dt)


def test_without_compensation_the_current_sets_the_vessel_off():
    s = make_scenario([[0.0, 0.0]], target=(100.0, 0.0), size=1e-9, method="nsb")
    s = replace(s, simulation=SimulationSpec(max_time=3.0, drift_compensation=False),
                environment=Disturbance(current=(0.0, 0.5)))
    log = simulate(s)
    assert np.all(np.diff(log.positions[:, 0, 1]) > 0.49)


@pytest.mark.parametrize("model", ["kinematic", "nomoto"])
def test_transit_across_a_current_still_arrives(model):
    s = make_scenario([[0.0, -6.0], [0.0, 6.0]], target=(150.0, 0.0), size=6.0, v_max=1.0)
    dt = 1.0 if model == "kinematic" else 0.1
    s = replace(s, simulation=SimulationSpec(model=model, dt=dt, max_time=1500.0,
                                             speed_reference="projected"),
                environment=Disturbance(current=(0.0, 0.3)))
    log = simulate(s)
    m = compute_metrics(log)
    assert m.completed
    # each vessel measured the current from its own track and held its plan
    # over ground: no path was set far across the course
    assert log.positions[:, :, 1].max() < 6.0 + 1.0


def test_environment_mistakes_are_named():
    base = "[mission]\ntarget_m = [10, 0]\n[[vessel]]\nposition_m = [0, 0]\n"
    with pytest.raises(ScenarioError) as info:
        parse_scenario(__import__("tomllib").loads(base + "[environment]\ncurent_mps = [1, 0]\n"))
    assert info.value.field == "environment.curent_mps" and "current_mps" in str(info.value)
