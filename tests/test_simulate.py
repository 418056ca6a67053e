"""The closed loop: kinematic and Nomoto vessels behind one simulator."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers import make_scenario

from musv.exceptions import MusvWarning
from musv.fleet import FleetState
from musv.guidance import Guidance
from musv.scenario import SimulationSpec
from musv.simulate import LEVELS_LOGGED_UP_TO, simulate


def _nomoto(scenario, **sim):
    return replace(scenario, simulation=SimulationSpec(model="nomoto", dt=0.1, **sim))


def test_kinematic_step_is_p_plus_v_dt():
    log = simulate(make_scenario([[0.0, 0.0], [0.0, 12.0]], target=(200, 0)))
    step = log.positions[1:] - log.positions[:-1]
    assert np.allclose(step, log.velocity[:-1] * log.dt)


def test_nomoto_vessel_follows_plan_and_arrives():
    s = _nomoto(make_scenario([[0.0, 0.0]], target=(60, 40), v_max=1.0, size=1e-9),
                max_time=400.0)
    log = simulate(s)
    assert log.completed
    assert log.speed.max() <= 1.0 + 1e-9
    # the heading converges on the planned heading once the turn is done
    late = log.time > 30
    err = np.angle(np.exp(1j * (log.actual_heading[late, 0] - log.heading[late, 0])))
    assert np.abs(err).max() < np.radians(5)
    assert log.command_names == ("rudder", "voltage")
    assert np.all(np.abs(log.command[:, 0, 0]) <= np.radians(35) + 1e-12)
    assert np.all((log.command[:, 0, 1] >= 0) & (log.command[:, 0, 1] <= 13.25))


def test_guidance_at_a_slower_rate_holds_the_plan_between():
    s = _nomoto(make_scenario([[0.0, 0.0]], target=(60, 40), v_max=1.0, size=1e-9),
                max_time=20.0, guidance_every=5)
    log = simulate(s)
    v = log.velocity[:, 0]
    for k in range(log.n_steps):
        assert np.array_equal(v[k], v[k - k % 5])


def test_projected_speed_reference_slows_a_turning_boat():
    # Target straight behind: the planned speed is 1 m/s, but a boat that must
    # first turn round is commanded only the plan's component along its heading.
    base = make_scenario([[0.0, 0.0]], target=(-100, 0), v_max=1.0, size=1e-9)
    planned = simulate(_nomoto(base, max_time=3.0))
    projected = simulate(_nomoto(base, max_time=3.0, speed_reference="projected"))
    assert planned.actual_speed[-1, 0] > 0.9
    assert projected.actual_speed[-1, 0] < 0.1


def test_a_large_fleet_logs_its_plans_but_not_every_stack_level():
    # 150 vessels: L = 2 + 150 levels, 22 800 entries a step, above the limit;
    # the per-level arrays would grow with the square of the fleet.
    grid = [[15.0 * (i % 15), 15.0 * (i // 15)] for i in range(150)]
    s = make_scenario(grid, target=(600, 60))
    s = replace(s, simulation=replace(s.simulation, dt=1.0, max_time=3.0))
    assert s.n_vessels * (2 + s.n_vessels) > LEVELS_LOGGED_UP_TO
    with pytest.warns(MusvWarning, match="no per-level columns"):
        log = simulate(s)
    assert log.n_steps == 4 and log.labels == ()
    assert log.task_velocity.shape == (4, 150, 0, 2) and log.active.shape == (4, 150, 0)
    # The plans are those of the guidance with every level kept.
    g = Guidance.from_scenario(s)
    fleet = FleetState(log.positions[0], log.actual_heading[0], log.actual_speed[0], time=0.0)
    full, _ = g.step(fleet, g.initial_memory(fleet), levels=True)
    assert np.array_equal(log.velocity[0], full.velocity)
    assert full.task_velocity.shape == (150, len(g.labels), 2)


def test_a_small_fleet_logs_every_stack_level():
    log = simulate(make_scenario([[0.0, 0.0], [0.0, 12.0]], target=(200, 0)))
    assert log.task_velocity.shape[2] == len(log.labels) == 2 + 2 + 0
