"""The guidance engine against the independent NumPy reference (issue 14).

``musv.guidance.Guidance.step`` (the compiled engine) and
:func:`reference.reference_step` (NumPy, from the paper and docs/theory.md)
plan the same random fleets. Before the speed bound (each level's task
velocity and activity, the contributions the bound leaves whole, the fused
velocity) they must agree to 1e-12 m/s; after it (the plan's velocity, speed
and heading, the bound's factors and the contributions it scales) to 1e-9.
"""

from __future__ import annotations

import math

import numpy as np
from helpers import make_scenario
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from musv.fleet import FleetState
from musv.guidance import Guidance
from reference import initial_memory, reference_step
from reference.cases import Case, cases
from reference.fusion import SATURATED

BEFORE = 1e-12  # [m/s] before the bound
#: [m] how far two correct computations of one task value (a distance; a polygon's by two
#: algorithms) may differ at the cases' scale (tens of metres: about ten units in the last place).
SIGMA_ROUNDING = 1e-13
AFTER = 1e-9  # [m/s, rad] after the bound

# Derandomized: the same examples every run (no flakiness), still drawn at random.
PROFILE = dict(deadline=None, derandomize=True, database=None,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def wrapped(a: np.ndarray) -> np.ndarray:
    """|angle differences| wrapped to [0, pi]."""
    return np.abs(np.mod(a + math.pi, 2 * math.pi) - math.pi)


def where(mask: np.ndarray) -> str:
    return str([tuple(int(x) for x in ix) for ix in np.argwhere(mask)][:8])


def check_close(name: str, got: np.ndarray, want: np.ndarray, tol) -> None:
    """``|got - want| <= tol`` everywhere (``tol`` a number or an array broadcasting to them)."""
    got, want = np.broadcast_arrays(np.asarray(got, dtype=float), np.asarray(want, dtype=float))
    tol = np.broadcast_to(np.asarray(tol, dtype=float), got.shape)
    err = np.abs(got - want)
    bad = ~(err <= tol)
    assert not bad.any(), (f"{name}: |engine - reference| up to {err[bad].max():.3g} > {tol[bad].min():.3g} "
                           f"at {where(bad)}\nengine {got[bad][:4]}\nreference {want[bad][:4]}")


def compare(out, ref, v_max: np.ndarray, hold_speed: float, previous_heading: np.ndarray) -> None:
    """Every documented output of one engine step against the reference's.

    ``previous_heading`` is the heading in the engine's memory, which it must
    hold where the plan is slower than ``hold_speed``.

    Vessels whose bounded running sum met ``v_max`` within rounding
    (``ref.touching``: an ANSB avoidance at its onset, a capped feed-forward)
    have their after-the-bound values checked to the precision a
    floating-point bound has there, ``sqrt(SATURATED) v_max`` (see
    :mod:`reference.fusion`); :func:`test_bound_at_avoidance_onset_is_exact`
    holds the engine to 1e-9 on such a vessel.
    """
    assert out.labels == ref.labels
    assert out.leg == ref.leg
    assert np.array_equal(out.active, ref.active), f"activity differs at {where(out.active != ref.active)}"
    assert np.array_equal(out.left_out, ref.left_out)
    # An avoidance level's task velocity moves by lambda_a per metre of error (eq. 13's gain
    # v_max / max(e0, e) is large after a shallow onset; the error and the onset error are each
    # known to SIGMA_ROUNDING), and its direction u turns by SIGMA_ROUNDING / lever (a vessel a
    # few millimetres from a polygon's corner).
    speed = np.linalg.norm(ref.task_velocity, axis=-1)
    tol = BEFORE + 2.0 * SIGMA_ROUNDING * ref.gain + speed * SIGMA_ROUNDING / np.maximum(ref.lever, 1e-300)
    check_close("task velocity", out.task_velocity, ref.task_velocity, tol[..., None])
    check_close("unbounded velocity", out.unbounded_velocity, ref.unbounded_velocity, BEFORE)
    whole = (ref.scale == 1.0) & (out.scale == 1.0)  # contributions the bound left alone
    check_close("contribution (whole)", out.contribution[whole], ref.contribution[whole], BEFORE)
    tol = np.where(ref.touching, np.sqrt(SATURATED) * v_max, AFTER)  # per vessel
    check_close("contribution (scaled)", out.contribution,
                np.where(whole[..., None], out.contribution, ref.contribution), tol[:, None, None])
    # The factors are ill-defined where the running sum sits on v_max: of a level not acting,
    # 1 while the bound is open and 0 once a level above was cut; of one acting, sqrt-sensitive.
    judged = np.broadcast_to(~ref.touching[:, None], ref.scale.shape)
    check_close("bound factor", out.scale[judged], ref.scale[judged], AFTER)
    check_close("velocity", out.velocity, ref.velocity, tol[:, None])
    check_close("speed", out.speed, ref.speed, AFTER)
    held = ref.speed < hold_speed
    flipped = (out.speed < hold_speed) != held
    assert np.all(np.abs(ref.speed - hold_speed)[flipped] < AFTER), f"the hold differs at {where(flipped)}"
    held &= ~flipped
    # Both hold their own last command (compared when it was planned).
    assert np.array_equal(out.heading[held], previous_heading[held]), "the engine's held heading"
    # A heading is defined to 1e-9 only where the plan is more than round-off (|dv| / |v|).
    defined = ~held & ~flipped & (ref.speed > 1e-6)
    heading_tol = np.where(ref.touching, tol / np.maximum(ref.speed, 1e-6), AFTER)
    check_close("heading", wrapped(out.heading - ref.heading)[defined], 0.0, heading_tol[defined])
    planned = ~held & ~flipped
    assert np.all((out.heading[planned] > -math.pi) & (out.heading[planned] <= math.pi)), "eq. 7's range"


def engine_memory_as_reference(memory, n_obstacles: int) -> dict:
    """The engine's memory of onset errors keyed as the reference keys them."""
    out = {}
    for i, j in zip(*np.nonzero(memory.instance >= 0), strict=True):
        q = int(memory.instance[i, j])
        key = (int(i), ("obstacle", q) if q < n_obstacles else ("vessel", q - n_obstacles))
        out[key] = float(memory.onset[i, j])
    return out


def fleet_of(case: Case) -> FleetState:
    return FleetState(case.positions, case.headings, case.speeds, case.time)


@settings(max_examples=150, **PROFILE)
@given(case=cases())
def test_one_step_matches_the_reference(case):
    s = case.scenario
    g = Guidance.from_scenario(s)
    out, _ = g.step(fleet_of(case), g.initial_memory(fleet_of(case)), levels=True)
    ref, _ = reference_step(s, case.positions, case.headings, case.speeds, initial_memory(case.headings),
                            time=case.time)
    compare(out, ref, s.v_max(), s.guidance.heading_hold_speed, case.headings)


@settings(max_examples=120, **PROFILE)
@given(case=cases(), steps=st.integers(2, 6), dt=st.floats(0.1, 2.0))
def test_consecutive_steps_carry_the_same_memory(case, steps, dt):
    """Sailing p += v dt, the reference keeps its own onset errors (eq. 13's d - D_a0), heading
    commands and leg, the engine its memory; each step's plans and memories must agree."""
    s = case.scenario
    g = Guidance.from_scenario(s)
    fleet = fleet_of(case)
    memory = g.initial_memory(fleet)
    ref_memory = initial_memory(case.headings)
    reads_free_plan = ("collision_avoidance" in s.guidance.priority
                       and s.guidance.params["collision_avoidance"].activation == "set-based")
    for _ in range(steps):
        previous_heading = memory.heading
        out, memory = g.step(fleet, memory, levels=True)
        ref, next_ref_memory = reference_step(s, fleet.positions, fleet.headings, fleet.speeds, ref_memory,
                                              time=fleet.time)
        compare(out, ref, s.v_max(), s.guidance.heading_hold_speed, previous_heading)
        onsets = engine_memory_as_reference(memory, len(s.obstacles))
        assert onsets.keys() == next_ref_memory.onset.keys()
        check_close("onset error", [onsets[k] for k in onsets], [next_ref_memory.onset[k] for k in onsets],
                    BEFORE)
        assert memory.leg == next_ref_memory.leg
        if reads_free_plan:  # only a stack with a set-based avoidance keeps the free plan
            check_close("free plan", memory.free, next_ref_memory.free, BEFORE)
        else:
            assert np.isnan(memory.free).all()
        assert np.array_equal(memory.heading, out.heading)  # the last heading command
        ref_memory = next_ref_memory
        # Both carry on from the engine's plan, so that only their memories can differ.
        fleet = FleetState(fleet.positions + out.velocity * dt, out.heading, out.speed, fleet.time + dt)


@settings(max_examples=20, **PROFILE)
@given(case=cases(n_vessels=st.integers(33, 40)))
def test_large_fleets_on_the_grid_match_the_reference(case):
    """Beyond 32 vessels the engine finds neighbours on a grid, not by a dense loop."""
    test_one_step_matches_the_reference.hypothesis.inner_test(case)


def _onset_case():
    """USV2 inside USV1's safe distance, avoiding it for the first step (ANSB): eq. 13 asks
    for exactly v_max along u = (0.6, 0.8), and target reaching, projected normal to u, must
    be dropped entirely: the exact plan is v_max u."""
    positions = np.array([[0.0, 0.0], [1.5, 2.0]])
    scenario = make_scenario(positions, target=(100.0, 0.0), v_max=1.0, safe=5.0)
    return scenario, FleetState.at_rest(positions), np.array([0.6, 0.8])


def test_reference_bound_at_avoidance_onset_is_exact():
    scenario, fleet, exact = _onset_case()
    ref, _ = reference_step(scenario, fleet.positions, fleet.headings, fleet.speeds,
                            initial_memory(fleet.headings))
    assert ref.touching[1]
    check_close("reference velocity", ref.velocity[1], exact, 1e-15)


def test_bound_at_avoidance_onset_is_exact():
    scenario, fleet, exact = _onset_case()
    g = Guidance.from_scenario(scenario)
    out, _ = g.step(fleet, g.initial_memory(fleet), levels=True)
    check_close("velocity after the bound", out.velocity[1], exact, AFTER)
