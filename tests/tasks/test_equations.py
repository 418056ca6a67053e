"""Task velocities against values derived by hand from eqs. 9-17."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from helpers import make_scenario

from musv.engine import Batch, Memory, plan
from musv.guidance import Guidance
from musv.scenario import ObstacleSpec
from musv.tasks import CollisionAvoidance, CooperativeFormation, TargetReaching
from musv.tasks.gains import ConstantGain, OnsetGain, SoftSaturationGain
from musv.tasks.target import target_distance


def _eval(task, positions, onset=None, v_max=1.5, headings=None, speeds=None):
    """One task alone through the engine: each instance's own velocity (eq. 8) and activity."""
    p = np.asarray(positions, float)
    n = len(p)
    batch = Batch.pack([[task]], np.full(n, v_max), bounded=False)
    head = np.zeros(n) if headings is None else np.asarray(headings, float)
    spd = np.zeros(n) if speeds is None else np.asarray(speeds, float)
    memory = Memory.initial(batch, head[None])
    if onset is not None:  # obstacle k's onset error (eq. 13's d - D_a0), in slot k
        onset = np.asarray(onset, float)[:, : batch.n_obstacles]
        instance, value = memory.instance.copy(), memory.onset.copy()
        instance[0, :, : onset.shape[1]] = np.arange(onset.shape[1])
        value[0, :, : onset.shape[1]] = onset
        memory = memory._replace(instance=instance, onset=value)
    out, _ = plan(batch, p[None], head[None], spd[None], 0.0, memory, diagnostics=True)
    return SimpleNamespace(velocity=out.task_velocity[0], active=out.active[0])


def test_target_nsb_is_eq9_with_constant_gain():
    t = TargetReaching(goals=np.array([[800.0, 100.0]]), gain_law=ConstantGain(0.001))
    ev = _eval(t, [[0.0, 0.0]])
    assert np.allclose(ev.velocity[0, 0], [0.8, 0.1])  # lambda_c (p_t - p)


def test_target_ansb_speed_is_eq10():
    # D = 30 m, r_c = 40 m: |v_c| = 1.5 * 30 / 50 = 0.9 m/s toward the goal.
    t = TargetReaching(goals=np.array([[30.0, 0.0]]), gain_law=SoftSaturationGain(40.0))
    ev = _eval(t, [[0.0, 0.0]])
    assert np.allclose(ev.velocity[0, 0], [0.9, 0.0])  # lambda_c = 1.5 / 50 1/s


def test_target_on_goal_is_finite_and_unconstrained():
    t = TargetReaching(goals=np.array([[5.0, 5.0]]), gain_law=SoftSaturationGain(40.0))
    ev = _eval(t, [[5.0, 5.0]])
    assert np.array_equal(ev.velocity, np.zeros((1, 1, 2)))
    assert target_distance(5.0, 5.0, 5.0, 5.0) == (0.0, 0.0, 0.0)


def _avoid(law, safe=24.0, centre=(0.0, 0.0)):
    return CollisionAvoidance(
        obstacles=(ObstacleSpec(centre, safe - 4.0, 4.0),),
        vessel_safe_distance=5.0, n_vessels=1, gain_law=law)


def test_avoidance_nsb_is_eq12_radially_out():
    a = _avoid(ConstantGain(0.025))
    ev = _eval(a, [[0.0, 20.0]])  # D_a = 20, d = 24
    assert ev.active[0, 0]
    assert np.allclose(ev.velocity[0, 0], [0.0, 0.025 * 4.0])


def test_avoidance_ansb_eq13_vmax_at_onset_and_falling_to_zero():
    a = _avoid(OnsetGain())
    onset = np.array([[4.0]])  # avoidance began at D_a0 = 20 m
    assert np.allclose(_eval(a, [[20.0, 0.0]], onset).velocity[0, 0], [1.5, 0.0])
    assert np.allclose(_eval(a, [[22.0, 0.0]], onset).velocity[0, 0], [0.75, 0.0])
    deeper = _eval(a, [[18.0, 0.0]], onset).velocity[0, 0]  # pushed in past D_a0
    assert np.isclose(np.linalg.norm(deeper), 1.5)


def test_avoidance_inactive_outside_safe_distance():
    ev = _eval(_avoid(OnsetGain()), [[24.5, 0.0]])
    assert not ev.active[0, 0]
    assert np.array_equal(ev.velocity[0, 0], np.zeros(2))


def test_formation_is_eq15_with_sign_toward_slot():
    offsets = np.array([[10.0, 0.0], [-10.0, 0.0]])
    f = CooperativeFormation(offsets=offsets, gain_law=ConstantGain(0.02))
    ev = _eval(f, [[0.0, 0.0], [0.0, 0.0]])  # both at the centre
    assert np.allclose(ev.velocity[:, 0], 0.02 * offsets)
    g = CooperativeFormation(offsets=offsets, gain_law=SoftSaturationGain(10.0))
    ev = _eval(g, [[0.0, 0.0], [0.0, 0.0]])  # D_f = 10, r_f = 10
    assert np.allclose(np.linalg.norm(ev.velocity[:, 0], axis=1), 1.5 / np.sqrt(2))


def test_formation_error_is_translation_invariant():
    s = make_scenario([[0, 0], [3, 7], [-4, 2]])
    f = Guidance.from_scenario(s).tasks[2]
    p = np.array([[0.0, 0.0], [3.0, 7.0], [-4.0, 2.0]])
    a = _eval(f, p).velocity
    b = _eval(f, p + [123.0, -45.0]).velocity
    assert np.allclose(a, b)


def test_vessel_motion_compensation_adds_closing_speed():
    a = CollisionAvoidance(
        obstacles=(),
        vessel_safe_distance=5.0, n_vessels=2, rule="logical", gain_law=ConstantGain(0.025))
    # USV1 at the origin sailing +x at 1 m/s toward USV2 at (4, 0).
    ev = _eval(a, [[0.0, 0.0], [4.0, 0.0]], headings=np.zeros(2), speeds=np.array([1.0, 0.0]))
    assert np.allclose(ev.velocity[1, 0], [1.0 + 0.025, 0.0])
    assert not ev.active[0].any()  # logical rule: USV1 reacts to nobody


def test_formation_velocities_leave_the_centre_still():
    # With equal gains the formation errors sum to zero, so the centre c does
    # not move under the formation velocities: this is why J_f = I is exact
    # for the fleet even though c is computed from every position.
    s = make_scenario([[0, 0], [3, 7], [-4, 2], [9, -5]], method="nsb")
    f = Guidance.from_scenario(s).tasks[2]
    v = _eval(f, np.array([[0.0, 0.0], [3.0, 7.0], [-4.0, 2.0], [9.0, -5.0]])).velocity[:, 0]
    assert np.allclose(v.sum(axis=0), 0.0)


def test_gain_laws_map_the_engine_formula_over_arrays():
    e = np.array([[30.0, 0.0]])
    nan = np.full_like(e, np.nan)
    assert np.allclose(ConstantGain(0.02)(e, nan, np.array([[1.5]])), 0.02)
    assert np.allclose(SoftSaturationGain(40.0)(e, nan, np.array([[1.5]])), [[1.5 / 50.0, 1.5 / 40.0]])
    # eq. 13: v_max / max(e0, e), with e0 = e at onset
    assert np.allclose(OnsetGain()(np.array([[2.0]]), np.array([[4.0]]), np.array([[1.5]])), 1.5 / 4.0)
    assert np.allclose(OnsetGain()(np.array([[2.0]]), np.array([[np.nan]]), np.array([[1.5]])), 0.75)
