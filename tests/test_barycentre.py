"""The barycentre reading of the formation (``[guidance] task_set = "barycentre"``, issue 15).

Checked against the fleet-level NumPy reference (``tests/reference/barycentre.py``:
the full 2N-dimensional Jacobians and their SVD pseudo-inverses), and against
the claims the docs make: the two tasks are orthogonal, ``|v_i| <= v_max``
holds, the shape converges at the formation gain under NSB, and on the paper's
three conditions the ANSB fleet holds its formation in transit.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from helpers import make_scenario
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from reference import barycentre as ref
from reference.linalg import pinv

from musv.fleet import FleetState
from musv.guidance import Guidance
from musv.metrics import FORMED_RMS_M, compute_metrics, formation_errors, time_to_form, transit
from musv.scenario import load_scenario
from musv.scenario.schema import GuidanceSpec
from musv.simulate import simulate

REPO = __import__("pathlib").Path(__file__).resolve().parents[1]


def barycentre(scenario):
    """``scenario`` under the barycentre reading."""
    return replace(scenario, guidance=replace(scenario.guidance, task_set="barycentre"))


def test_the_stack_puts_the_fleet_task_in_the_place_of_the_first_per_vessel_task():
    spec = GuidanceSpec(priority=("target_reaching", "collision_avoidance", "formation"),
                        task_set="barycentre")
    assert spec.stack == ("barycentre_formation", "collision_avoidance")
    assert GuidanceSpec().stack == GuidanceSpec().priority  # the paper's reading as written


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_the_two_tasks_are_orthogonal(n):
    """``J_b J_f^+ = 0`` and ``J_f J_b^+ = 0``: the shape's null space is the common motion."""
    j_b, j_f = ref.jacobians(n)
    assert np.abs(j_b @ pinv(j_f)).max() < 1e-12
    assert np.abs(j_f @ pinv(j_b)).max() < 1e-12
    null_f = np.eye(2 * n) - pinv(j_f) @ j_f
    assert np.abs(null_f @ pinv(j_b) - pinv(j_b)).max() < 1e-12  # N_f leaves v_b whole
    assert np.linalg.matrix_rank(np.vstack([j_b, j_f])) == 2 * n  # together: nothing left below


fleets = st.integers(2, 8).flatmap(lambda n: st.tuples(
    st.lists(st.tuples(st.floats(-60, 60), st.floats(-60, 60)), min_size=n, max_size=n),
    st.lists(st.floats(0.5, 3.0), min_size=n, max_size=n)))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fleet=fleets, target=st.tuples(st.floats(-300, 300), st.floats(-300, 300)),
       method=st.sampled_from(["nsb", "ansb"]), projection=st.sampled_from(["successive", "augmented"]),
       size=st.floats(5.0, 40.0), r_c=st.floats(1.0, 80.0), r_f=st.floats(1.0, 30.0))
def test_the_engine_agrees_with_the_fleet_level_reference(fleet, target, method, projection, size, r_c, r_f):
    positions, v_max = (np.array(x, dtype=float) for x in fleet)
    gaps = np.linalg.norm(positions[:, None] - positions[None], axis=-1) + np.eye(len(positions)) * 1e9
    assume(gaps.min() > 0.05)  # no vessel inside another's (tiny) safe distance: no avoidance acts
    scenario = barycentre(make_scenario(positions, target=target, method=method, v_max=list(v_max), safe=0.01,
                                        projection=projection, r_c=r_c, r_f=r_f, size=size))
    g = Guidance.from_scenario(scenario)
    fleet_state = FleetState(positions, np.zeros(len(positions)), np.zeros(len(positions)))
    plan, _ = g.step(fleet_state, g.initial_memory(fleet_state), levels=True)
    params = scenario.guidance.params
    want = ref.plan(method, scenario.guidance.bounded, positions, scenario.slot_offsets(),
                    np.array(target), v_max, vars(params["target_reaching"]), vars(params["formation"]))
    if scenario.guidance.bounded:
        # Away from the knife edges of the budget (a shape speed or a planned speed at
        # v_max), where the two computations' rounding would decide differently.
        # (Below a factor of 1 a vessel sails at v_max by design: its planned speed may be there.)
        assume(np.all(np.abs(np.linalg.norm(want["shape"], axis=1) / v_max - 1.0) > 1e-9))
        assume(want["factor"] < 1.0 or np.all(np.abs(np.linalg.norm(want["velocity"], axis=1) / v_max - 1.0)
                                              > 1e-9))
    shape, centre = plan.labels.index("formation_shape"), plan.labels.index("barycentre")
    np.testing.assert_allclose(plan.task_velocity[:, shape], want["shape"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(plan.task_velocity[:, centre], want["centre"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(plan.velocity, want["velocity"], rtol=0, atol=1e-9)
    # The plan without levels is the same plan.
    quick, _ = g.step(fleet_state, g.initial_memory(fleet_state))
    np.testing.assert_array_equal(quick.velocity, plan.velocity)
    # The shape moves no centre, and the centre's velocity is every vessel's.
    assert np.abs(plan.task_velocity[:, shape].mean(axis=0)).max() < 1e-12
    assert np.ptp(plan.task_velocity[:, centre], axis=0).max() == 0.0
    if scenario.guidance.bounded:
        assert np.all(np.linalg.norm(plan.velocity, axis=1) <= v_max * (1 + 1e-12))


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fleet=fleets, target=st.tuples(st.floats(-300, 300), st.floats(-300, 300)),
       obstacle=st.tuples(st.floats(-40, 40), st.floats(-40, 40), st.floats(1.0, 15.0), st.floats(0.0, 10.0)),
       safe=st.floats(1.0, 30.0), projection=st.sampled_from(["successive", "augmented"]))
def test_the_speed_bound_holds_with_avoidance_acting(fleet, target, obstacle, safe, projection):
    positions, v_max = (np.array(x, dtype=float) for x in fleet)
    cx, cy, radius, margin = obstacle
    scenario = barycentre(make_scenario(positions, target=target, v_max=list(v_max), safe=safe,
                                        projection=projection, obstacles=[((cx, cy), radius, margin)]))
    g = Guidance.from_scenario(scenario)
    fleet_state = FleetState(positions, np.zeros(len(positions)), np.zeros(len(positions)))
    plan, _ = g.step(fleet_state, g.initial_memory(fleet_state))
    assert np.all(np.linalg.norm(plan.velocity, axis=1) <= v_max * (1 + 1e-12))


def _ring_scenario(method):
    """Five vessels in a line abeam, a 20 m pentagon to form, the target 600 m ahead, no obstacle."""
    positions = [(0.0, y) for y in (-20.0, -10.0, 0.0, 10.0, 20.0)]
    return barycentre(make_scenario(positions, target=(600.0, 0.0), method=method, size=20.0))


def test_under_nsb_the_shape_converges_at_the_formation_gain():
    """The issue's claim: time constant 1 / lambda_f within 10 %."""
    scenario = _ring_scenario("nsb")
    lam_f = scenario.guidance.params["formation"].gain_per_s
    log = simulate(replace(scenario, simulation=replace(scenario.simulation, max_time=400.0)))
    rms = np.sqrt(np.mean(formation_errors(log) ** 2, axis=1))
    # The decay from its start down to a thousandth, away from the arrival.
    window = (rms < 0.9 * rms[0]) & (rms > 1e-3 * rms[0])
    slope = np.polyfit(log.time[window], np.log(rms[window]), 1)[0]
    tau = -1.0 / slope
    assert abs(tau * lam_f - 1.0) <= 0.10, f"time constant {tau:.1f} s, 1 / lambda_f = {1 / lam_f:.1f} s"


def test_the_transit_and_the_time_to_form_are_what_they_say():
    log = simulate(_ring_scenario("ansb"))
    rms = np.sqrt(np.mean(formation_errors(log) ** 2, axis=1))
    formed = time_to_form(log)
    k = int(np.searchsorted(log.time, formed))
    assert rms[k] <= FORMED_RMS_M and np.all(rms[:k] > FORMED_RMS_M)
    start, end = transit(log)
    assert start == min(formed, 120.0)
    centre = log.positions.mean(axis=1)
    assert np.linalg.norm(centre[log.time == end][0] - log.target) <= 50.0
    assert np.all(np.linalg.norm(centre[log.time < end] - log.target, axis=-1) > 50.0)


#: Table 3's ANSB sailing times [s] (the paper's), and the issue's bands.
PAPER_ANSB_SAILING_S = {1: 742.0, 2: 502.0, 3: 1762.0}


@pytest.mark.parametrize("condition", [1, 2, 3])
def test_ansb_with_the_barycentre_holds_the_formation_on_the_paper_conditions(condition):
    scenario = barycentre(load_scenario(REPO / "scenarios" / "paper" / f"condition{condition}.toml"))
    assert scenario.guidance.method == "ansb"
    m = compute_metrics(simulate(scenario))
    assert m.completed
    assert m.formation_transit_rms_m <= 5.0
    assert abs(m.sailing_time_s / PAPER_ANSB_SAILING_S[condition] - 1.0) <= 0.20
    assert m.speed_bound_violations == 0
    assert m.min_inter_vessel_distance_m >= 2.0
    assert m.min_obstacle_clearance_m > 0.0
    assert math.isfinite(m.time_to_form_s)
