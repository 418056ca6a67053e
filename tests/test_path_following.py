"""Path following of the fleet's centre (``[mission.path]``, issue 15): line-of-sight
guidance against its hand-derived course, the progress carried in the memory, and the
closed loop round an ellipse (the issue's criterion) and along rounded survey lanes."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from musv.fleet import FleetState
from musv.guidance import Guidance
from musv.metrics import FORMED_RMS_M, compute_metrics, formation_errors, time_to_form
from musv.scenario import load_scenario
from musv.simulate import simulate

EXAMPLES = Path(__file__).resolve().parents[1] / "scenarios" / "examples"

LANE = """
[mission.path]
kind = "polyline"
points_m = [[0.0, 0.0], [{x:.6f}, {y:.6f}]]
lookahead_m = 10.0
speed_mps = 1.2
[formation]
shape = "polygon"
size_m = 10.0
[guidance]
method = "nsb"
task_set = "barycentre"
[guidance.collision_avoidance]
vessel_safe_distance_m = 1.0
"""


def lane(tmp_path, heading_deg, centre_offset, method="nsb"):
    """A straight 500 m path heading ``heading_deg``, the fleet's centre 100 m along it,
    ``centre_offset`` [m] to starboard of it."""
    g = math.radians(heading_deg)
    t, n = np.array([math.cos(g), math.sin(g)]), np.array([-math.sin(g), math.cos(g)])
    centre = 100.0 * t + centre_offset * n
    ring = centre + 10.0 * np.array([[1, 0], [-0.5, 0.8], [-0.5, -0.8]])
    text = LANE.format(x=500 * t[0], y=500 * t[1]).replace('"nsb"', f'"{method}"')
    text += "".join(f"[[vessel]]\nposition_m = [{p[0]:.6f}, {p[1]:.6f}]\n" for p in ring)
    path = tmp_path / "lane.toml"
    path.write_text(text, encoding="utf-8")
    return load_scenario(path), ring


@pytest.mark.parametrize("heading_deg", [0.0, 30.0, -120.0])
@pytest.mark.parametrize("offset", [-20.0, 0.0, 5.0, 35.0])
def test_the_centre_steers_by_line_of_sight(tmp_path, heading_deg, offset):
    """Under NSB the fleet's mean velocity is ``v_b``: speed ``U``, course ``gamma - atan(e / Delta)``."""
    scenario, ring = lane(tmp_path, heading_deg, offset)
    g = Guidance.from_scenario(scenario)
    fleet = FleetState(ring, np.zeros(3), np.zeros(3))
    plan, memory = g.step(fleet, g.initial_memory(fleet))
    mean = plan.velocity.mean(axis=0)  # the shape's velocities average to zero
    # The cross-track error (to starboard) and the foot of the centre, on the path as the file has it.
    g_rad = float(scenario.path.table().gamma[0])
    assert g_rad == pytest.approx(math.radians(heading_deg), abs=1e-7)
    c = ring.mean(axis=0)
    e = -c[0] * math.sin(g_rad) + c[1] * math.cos(g_rad)
    assert e == pytest.approx(offset, abs=1e-5)
    course = g_rad - math.atan(e / 10.0)
    np.testing.assert_allclose(mean, 1.2 * np.array([math.cos(course), math.sin(course)]), atol=1e-12)
    # The progress: the centre's foot on the path, 100 m along it, kept in the first vessel's slot.
    slot = int(np.flatnonzero(memory.instance[0] >= 0)[0])
    foot = c[0] * math.cos(g_rad) + c[1] * math.sin(g_rad)
    assert foot == pytest.approx(100.0, abs=1e-5)
    assert memory.onset[0, slot] == pytest.approx(foot, abs=1e-9)
    assert np.all(memory.instance[1:, slot] < 0)
    # A step is a function of its inputs: the same memory, the same plan.
    again, again_memory = g.step(fleet, memory)
    np.testing.assert_array_equal(again.velocity, g.step(fleet, memory)[0].velocity)
    np.testing.assert_array_equal(again_memory.onset, g.step(fleet, memory)[1].onset)


def test_the_progress_only_moves_forward_within_a_lookahead(tmp_path):
    """From the memory's progress the nearest point is searched one lookahead ahead, never behind."""
    scenario, ring = lane(tmp_path, 0.0, 0.0)
    g = Guidance.from_scenario(scenario)
    fleet = FleetState(ring, np.zeros(3), np.zeros(3))
    _, memory = g.step(fleet, g.initial_memory(fleet))
    slot = int(np.flatnonzero(memory.instance[0] >= 0)[0])
    ahead = replace(memory, onset=np.where(np.arange(memory.onset.shape[1]) == slot, 130.0, memory.onset))
    _, after = g.step(fleet, ahead)  # the fleet is behind its progress: it keeps it
    assert after.onset[0, slot] == pytest.approx(130.0)
    behind = replace(memory, onset=np.where(np.arange(memory.onset.shape[1]) == slot, 50.0, memory.onset))
    _, after = g.step(fleet, behind)  # far ahead of it: one lookahead at most
    assert after.onset[0, slot] == pytest.approx(60.0)


@pytest.fixture(scope="module")
def ellipse_run():
    scenario = load_scenario(EXAMPLES / "ellipse-loop.toml")
    return scenario, simulate(scenario)


def test_round_the_ellipse_the_formation_is_held_within_2_m(ellipse_run):
    """The issue's criterion: a = 70 m, b = 40 m, three vessels, NSB lambda_f = 0.05."""
    scenario, log = ellipse_run
    assert scenario.path.semi_axes == (70.0, 40.0) and scenario.n_vessels == 3
    assert scenario.guidance.method == "nsb" and scenario.guidance.params["formation"].gain_per_s == 0.05
    m = compute_metrics(log)
    assert m.completed
    formed = time_to_form(log)
    assert math.isfinite(formed)
    rms = np.sqrt(np.mean(formation_errors(log) ** 2, axis=1))
    after = (log.time >= formed) & (log.time <= m.sailing_time_s)
    assert np.sqrt(np.mean(rms[after] ** 2)) <= 2.0
    assert rms[after].max() <= FORMED_RMS_M
    # All the way round: the centre's bearing from the ellipse's centre turns a whole circle.
    centre = log.positions.mean(axis=1)
    bearing = np.unwrap(np.arctan2(centre[:, 1], centre[:, 0]))
    assert abs(bearing[-1] - bearing[0]) >= 0.95 * 2 * math.pi


def test_round_the_ellipse_the_error_decays_at_the_formation_gain(ellipse_run):
    """ln RMS(t) falls with slope -1 / tau while the fleet forms: tau within 10 % of 1 / 0.05 = 20 s."""
    _, log = ellipse_run
    rms = np.sqrt(np.mean(formation_errors(log) ** 2, axis=1))
    window = (rms <= rms[0]) & (rms >= 0.02 * rms[0]) & (log.time <= 200.0)
    window &= np.cumprod(window) > 0  # the first run of it: the decay from the start
    assert log.time[window][-1] >= 40.0
    slope = np.polyfit(log.time[window], np.log(rms[window]), 1)[0]
    assert -1.0 / slope == pytest.approx(20.0, rel=0.10)


def test_the_formation_frame_turns_with_the_tangent_without_a_step(ellipse_run):
    scenario, log = ellipse_run
    table = scenario.path.table()
    offsets = log.formation_offsets
    assert offsets is not None and np.isfinite(offsets).all()
    body = scenario.formation_body()
    # Each step's slots are the body's turned by the tangent at the centre's nearest point
    # (found here on a dense sampling of the chords, not by the engine's search).
    dense = np.linspace(0.0, table.length, 40_001)
    xy = np.column_stack([np.interp(dense, table.s, table.points[:, k]) for k in range(2)])
    tangent = np.interp(dense, table.s, table.gamma)
    centre = log.positions.mean(axis=1)
    for k in range(0, len(log.time), 50):
        nearest = np.argmin(np.linalg.norm(xy - centre[k], axis=1))
        c, s = math.cos(tangent[nearest]), math.sin(tangent[nearest])
        want = body @ np.array([[c, -s], [s, c]]).T
        np.testing.assert_allclose(offsets[k], want, atol=0.05)
    # No step turn: between two steps the frame turns at most kappa_max s_dot dt, where the
    # foot's progress s_dot = (v_b . t) / (1 - kappa e) is at most 2 U (its floor of 0.5).
    angle = np.unwrap(np.arctan2(offsets[:, 0, 1], offsets[:, 0, 0]))
    kappa_max = 70.0 / 40.0 ** 2
    assert np.abs(np.diff(angle)).max() <= kappa_max * 2.0 * 1.0 * scenario.simulation.dt


def test_ansb_survey_lanes_keep_v_max_the_formation_and_the_gaps():
    """The rounded survey lanes under ANSB (kinematic, 1 s steps): every plan within v_max,
    the pentagon held within 2 m in transit, the USVs at least 2 m apart."""
    scenario = load_scenario(EXAMPLES / "survey-path.toml")
    scenario = replace(scenario, simulation=replace(scenario.simulation, model="kinematic", dt=1.0))
    log = simulate(scenario)
    m = compute_metrics(log)
    assert m.completed
    assert np.all(np.linalg.norm(log.velocity, axis=-1) <= scenario.v_max() * (1 + 1e-12))
    assert m.formation_transit_rms_m <= 2.0
    assert m.min_inter_vessel_distance_m >= 2.0
    # The outer vessels sail faster than the inner ones round a turn: the frame wheels.
    turning = np.abs(np.diff(np.unwrap(np.arctan2(log.formation_offsets[:, 0, 1],
                                                  log.formation_offsets[:, 0, 0])))) > 1e-3
    speeds = np.linalg.norm(log.velocity[1:][turning], axis=-1)
    assert np.ptp(speeds, axis=1).max() > 0.5
