"""The guidance step: ANSB bounds, the logical rule, memory, degenerate geometry."""

from __future__ import annotations

import pickle
from dataclasses import fields, replace

import numpy as np
import pytest
from helpers import make_scenario
from hypothesis import given, settings
from hypothesis import strategies as st

from musv.fleet import FleetState
from musv.guidance import Guidance, GuidanceMemory, GuidanceOutput

coord = st.floats(-60, 60, allow_nan=False).map(lambda x: round(x, 3))
point = st.tuples(coord, coord)


@st.composite
def fleets(draw):
    n = draw(st.integers(1, 6))
    positions = draw(st.lists(point, min_size=n, max_size=n))
    n_obs = draw(st.integers(0, 3))
    obstacles = [(draw(point), draw(st.floats(0.5, 15)), draw(st.floats(0, 5)))
                 for _ in range(n_obs)]
    v_max = draw(st.lists(st.floats(0.2, 3.0), min_size=n, max_size=n))
    target = draw(point)
    headings = draw(st.lists(st.floats(-np.pi, np.pi), min_size=n, max_size=n))
    speeds = draw(st.lists(st.floats(0, 3.0), min_size=n, max_size=n))
    rule = draw(st.sampled_from(["logical", "symmetric"]))
    projection = draw(st.sampled_from(["successive", "augmented"]))
    safe = draw(st.floats(0.5, 20))
    return positions, obstacles, v_max, target, headings, speeds, rule, projection, safe


def _setup(case, method="ansb"):
    positions, obstacles, v_max, target, headings, speeds, rule, projection, safe = case
    s = make_scenario(positions, target=target, obstacles=obstacles, v_max=v_max, rule=rule,
                      projection=projection, safe=safe, method=method)
    g = Guidance.from_scenario(s)
    fleet = FleetState(np.array(positions, float), np.array(headings), np.array(speeds))
    return g, fleet


@settings(max_examples=150, deadline=None)
@given(case=fleets(), steps=st.integers(1, 4))
def test_ansb_every_task_and_the_fused_plan_within_vmax(case, steps):
    g, fleet = _setup(case)
    vmax = g.v_max
    memory = g.initial_memory(fleet)
    for _ in range(steps):
        out, memory = g.step(fleet, memory, levels=True)
        assert np.all(np.isfinite(out.velocity))
        by_kind = {}
        start = 0
        for task in g.tasks:
            by_kind[task.kind] = out.task_velocity[:, start : start + task.n_instances]
            start += task.n_instances
        speed = lambda v: np.linalg.norm(v, axis=-1)  # noqa: E731
        # |v_c| < v_max (eq. 10), |v_a| <= v_max (eq. 13), |v_f| < v_max (eq. 16)
        assert np.all(speed(by_kind["target_reaching"])[:, 0] < vmax)
        assert np.all(speed(by_kind["collision_avoidance"]) <= vmax[:, None] * (1 + 1e-12))
        assert np.all(speed(by_kind["formation"])[:, 0] < vmax)
        # the fused, bounded plan
        assert np.all(out.speed <= vmax * (1 + 1e-12))
        fleet = FleetState(fleet.positions + out.velocity, out.heading, out.speed)


@settings(max_examples=100, deadline=None)
@given(case=fleets())
def test_vessel1_never_reacts_to_other_vessels_under_logical_rule(case):
    case = (*case[:6], "logical", *case[7:])
    g, fleet = _setup(case)
    out, _ = g.step(fleet, g.initial_memory(fleet), levels=True)
    vessel_levels = [k for k, lab in enumerate(out.labels) if lab.startswith("avoid_usv")]
    assert not out.active[0, vessel_levels].any()
    # and vessel i only ever avoids vessels numbered below it
    for i in range(fleet.n_vessels):
        for j, k in enumerate(vessel_levels):
            if j >= i:
                assert not out.active[i, k]


def test_vessel1_plan_ignores_a_vessel_on_top_of_it():
    positions = [[0.0, 0.0], [0.5, 0.0]]
    s = make_scenario(positions, target=(100, 0), safe=5.0)
    g = Guidance.from_scenario(s)
    fleet = FleetState.at_rest(np.array(positions))
    out, _ = g.step(fleet, g.initial_memory(fleet), levels=True)
    assert out.active[1, out.labels.index("avoid_usv_1")]
    assert not out.active[0].tolist()[out.labels.index("avoid_usv_2")]


def test_symmetric_rule_both_vessels_avoid():
    positions = [[0.0, 0.0], [2.0, 0.0]]
    g = Guidance.from_scenario(make_scenario(positions, rule="symmetric", safe=5.0))
    fleet = FleetState.at_rest(np.array(positions))
    out, _ = g.step(fleet, g.initial_memory(fleet), levels=True)
    assert out.active[0, out.labels.index("avoid_usv_2")]
    assert out.active[1, out.labels.index("avoid_usv_1")]


def test_onset_distance_taken_at_start_and_released_at_end():
    s = make_scenario([[0.0, 21.0]], target=(0, 100), obstacles=[((0.0, 0.0), 20.0, 4.0)])
    g = Guidance.from_scenario(s)
    fleet = FleetState.at_rest(np.array([[0.0, 22.0]]))
    mem = g.initial_memory(fleet)
    out, mem = g.step(fleet, mem, levels=True)
    assert mem.instance[0, 0] == 0  # obstacle 1
    assert np.isclose(mem.onset[0, 0], 2.0)  # d - D_a0 = 24 - 22
    assert np.isclose(out.task_velocity[0, 0, 1], 1.5)  # v_max at onset
    out, mem = g.step(FleetState.at_rest(np.array([[0.0, 23.0]])), mem, levels=True)
    assert np.isclose(mem.onset[0, 0], 2.0)  # kept while active
    assert np.isclose(out.task_velocity[0, 0, 1], 0.75)
    out, mem = g.step(FleetState.at_rest(np.array([[0.0, 25.0]])), mem, levels=True)
    assert mem.instance[0, 0] == -1 and np.isnan(mem.onset[0, 0])  # released


def test_vessel_onset_follows_the_other_vessel_not_its_slot():
    # USV3 starts avoiding USV2, then USV1 comes close too: USV1 takes the
    # first slot (ascending numbers) and USV2's onset must move with it.
    s = make_scenario([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]], target=(100, 0), safe=5.0)
    g = Guidance.from_scenario(s)
    p = np.array([[50.0, 0.0], [0.0, 4.0], [0.0, 0.0]])
    mem = g.initial_memory(FleetState.at_rest(p))
    _, mem = g.step(FleetState.at_rest(p), mem, levels=True)
    assert list(mem.instance[2, :2]) == [1, -1]  # no obstacle: vessel j is j
    assert np.isclose(mem.onset[2, 0], 1.0)  # d - D_a0 = 5 - 4
    p[0] = [0.0, -2.0]
    _, mem = g.step(FleetState.at_rest(p), mem, levels=True)
    assert list(mem.instance[2, :2]) == [0, 1]
    assert np.isclose(mem.onset[2, 0], 3.0)  # USV1's own onset, 5 - 2
    assert np.isclose(mem.onset[2, 1], 1.0)  # USV2's kept


def test_several_avoidances_at_once_are_all_in_the_stack():
    # USV3 inside the safe distance of an obstacle and of USV1 and USV2.
    positions = [[0.0, 3.0], [0.0, -3.0], [0.0, 0.0]]
    s = make_scenario(positions, target=(100, 0), obstacles=[((-3.0, 0.0), 1.0, 3.0)], safe=5.0)
    g = Guidance.from_scenario(s)
    fleet = FleetState.at_rest(np.array(positions))
    out, _ = g.step(fleet, g.initial_memory(fleet), levels=True)
    for label in ("avoid_obstacle_1", "avoid_usv_1", "avoid_usv_2"):
        assert out.active[2, out.labels.index(label)]
    # the obstacle, first in the documented order, acts whole
    k = out.labels.index("avoid_obstacle_1")
    assert np.allclose(out.contribution[2, k], out.task_velocity[2, k])


def test_degenerate_geometry_is_finite():
    # USV1 on its own goal, USV2 on an obstacle centre, USV3 and USV4 on one point.
    s = make_scenario([[0, 0], [50, 50], [20, 20], [20, 20]], target=(0, 0),
                      obstacles=[((50.0, 50.0), 5.0, 1.0)], size=1e-9, rule="symmetric")
    for method in ("ansb", "nsb"):
        s2 = s.with_method(method)
        g = Guidance.from_scenario(s2)
        fleet = FleetState.at_rest(s2.initial_positions())
        mem = g.initial_memory(fleet)
        for _ in range(3):
            out, mem = g.step(fleet, mem, levels=True)
            for arr in (out.velocity, out.heading, out.task_velocity, out.contribution):
                assert np.all(np.isfinite(arr))
            fleet = FleetState(fleet.positions + out.velocity, out.heading, out.speed)
        # the pair on one point and the vessel on the obstacle centre have moved apart / out
        assert np.linalg.norm(fleet.positions[2] - fleet.positions[3]) > 0
        assert np.linalg.norm(fleet.positions[1] - [50, 50]) > 0


def test_heading_held_when_plan_vanishes():
    s = make_scenario([[5.0, 5.0]], target=(5, 5), size=1e-9)
    g = Guidance.from_scenario(s)
    fleet = FleetState(np.array([[5.0, 5.0]]), np.array([1.0]), np.array([0.0]))
    out, mem = g.step(fleet, g.initial_memory(fleet), levels=True)
    assert out.speed[0] == 0.0 and out.heading[0] == 1.0


def test_weighted_sum_baseline_is_bounded_as_a_whole():
    # Target ahead, formation slot abeam: the plain sum exceeds v_max and is
    # scaled as one vector (no priority to keep), so its direction is kept.
    from dataclasses import replace

    s = make_scenario([[0.0, 0.0], [0.0, 1.0]], target=(400, 0), size=40.0, safe=0.5)
    s = replace(s, guidance=replace(s.guidance, projection="weighted"))
    g = Guidance.from_scenario(s)
    fleet = FleetState.at_rest(s.initial_positions())
    out, _ = g.step(fleet, g.initial_memory(fleet), levels=True)
    raw = out.unbounded_velocity
    assert np.all(out.speed <= 1.5 + 1e-12)
    big = np.linalg.norm(raw, axis=1) > 1.5
    assert big.any()
    cross = raw[:, 0] * out.velocity[:, 1] - raw[:, 1] * out.velocity[:, 0]
    assert np.allclose(cross[big], 0.0)


def test_a_memory_or_fleet_of_another_guidance_is_refused():
    s = make_scenario([[0.0, 0.0], [0.0, 10.0], [0.0, 20.0]])
    g = Guidance.from_scenario(s)
    fleet = FleetState.at_rest(s.initial_positions())
    memory = g.initial_memory(fleet)
    four = make_scenario([[0.0, 0.0], [0.0, 10.0], [0.0, 20.0], [0.0, 30.0]])
    with pytest.raises(ValueError, match="built for 3"):
        g.step(FleetState.at_rest(four.initial_positions()), memory)
    with pytest.raises(ValueError, match="memory is shaped for another fleet or stack"):
        g.step(fleet, replace(memory, instance=memory.instance[:, :3], onset=memory.onset[:, :3]))
    with pytest.raises(ValueError, match="memory is shaped for another fleet or stack"):
        g.step(fleet, replace(memory, onset=memory.onset[:, :3]))  # arrays that do not fit together
    out, _ = g.step(fleet, memory)  # its own memory is taken
    assert out.velocity.shape == (3, 2)


def test_a_packed_memory_is_the_memory_of_its_fields():
    # A step's memory is one packed array, its fields read out of it when asked for. Built
    # again from those fields (replace, a pickle), or by hand, it plans the same next step.
    s = make_scenario([[0.0, 0.0], [0.0, 10.0], [0.0, 20.0]], obstacles=[((30.0, 5.0), 4.0, 3.0)])
    g = Guidance.from_scenario(s)
    fleet = FleetState.at_rest(s.initial_positions())
    memory = g.initial_memory(fleet)
    near = FleetState(s.initial_positions() + [[24.0, 3.0]] * 3, [0.2, 0.1, 0.0], [1.0, 1.2, 1.4], time=5.0)
    for _ in range(3):
        _, memory = g.step(near, memory)
    assert np.any(memory.instance >= 0)  # the obstacle is being avoided: slots in use
    by_hand = GuidanceMemory(instance=memory.instance.tolist(), onset=memory.onset, heading=memory.heading,
                             leg=memory.leg, free=memory.free)
    expected, _ = g.step(near, memory)
    for other in (replace(memory, leg=memory.leg), pickle.loads(pickle.dumps(memory)), by_hand):
        got, _ = g.step(near, other)
        assert np.array_equal(got.velocity, expected.velocity)
        assert np.array_equal(got.heading, expected.heading)
    assert pickle.loads(pickle.dumps(expected)).velocity.tolist() == expected.velocity.tolist()


def test_a_step_returns_every_field_and_arrays_no_later_step_writes():
    # Guidance.step builds its results without their __init__, packed, and its planner
    # writes into buffers of its own: every field reads as the levels path (arrays of
    # their own) gives it, of its type, and what a step returned stays as it was.
    s = make_scenario([[0.0, 0.0], [0.0, 10.0], [0.0, 20.0]], obstacles=[((30.0, 5.0), 4.0, 3.0)])
    g = Guidance.from_scenario(s)
    fleet = FleetState.at_rest(s.initial_positions())
    memory = g.initial_memory(fleet)
    first, after = g.step(fleet, memory)
    full, full_after = g.step(fleet, memory, levels=True)
    for name in ("velocity", "heading", "speed", "unbounded_velocity", "left_out", "filter_status", "leg"):
        got, expected = getattr(first, name), getattr(full, name)
        assert np.asarray(got).dtype == np.asarray(expected).dtype, name
        assert np.array_equal(got, expected), name
    assert first.task_velocity.shape == (3, 0, 2) and first.labels == ()
    for name in ("instance", "onset", "heading", "free", "leg"):
        got, expected = getattr(after, name), getattr(full_after, name)
        assert np.asarray(got).dtype == np.asarray(expected).dtype, name
        assert np.array_equal(got, expected, equal_nan=True), name
    assert {f.name for f in fields(GuidanceOutput)} <= set(dir(first))
    assert {f.name for f in fields(GuidanceMemory)} <= set(dir(after))
    kept = {name: np.copy(getattr(first, name)) for name in ("velocity", "heading", "speed", "left_out")}
    kept_memory = (after.instance.copy(), after.onset.copy(), after.heading.copy())
    moved = FleetState(s.initial_positions() + [[25.0, 2.0]] * 3, [0.5, -0.5, 1.0], [1.0, 1.0, 1.0])
    second, _ = g.step(moved, after)
    assert not np.allclose(second.velocity, first.velocity)
    for name, value in kept.items():
        assert np.array_equal(getattr(first, name), value), name
    assert np.array_equal(after.instance, kept_memory[0])
    assert np.array_equal(after.onset, kept_memory[1], equal_nan=True)
    assert np.array_equal(after.heading, kept_memory[2])
    # and unused memory slots read -1 / NaN, as initial_memory's do
    _, again = g.step(fleet, g.initial_memory(fleet))
    assert np.all(again.instance == -1) and np.all(np.isnan(again.onset))


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 12), k=st.integers(0, 40), seed=st.integers(0, 2**31 - 1))
def test_a_memory_packs_and_unpacks_to_its_own_arrays(n: int, k: int, seed: int) -> None:
    # The packed memory the compiled step reads holds each field exactly: instance numbers
    # (-1 for an empty slot) as floats, NaN onsets and free plans as they are.
    from musv.engine.step import memory_fields, pack_memory

    rng = np.random.default_rng(seed)
    instance = rng.integers(-1, 3 * n + 40, size=(n, k))
    onset = np.where(rng.random((n, k)) < 0.3, np.nan, rng.normal(size=(n, k)) * 10.0)
    heading = rng.uniform(-np.pi, np.pi, n)
    free = np.where(rng.random((n, 2)) < 0.2, np.nan, rng.normal(size=(n, 2)))
    packed = pack_memory(heading, free, instance, onset)
    assert packed.shape == (n, 3 + 2 * k) and packed.flags.c_contiguous
    back = memory_fields(packed)
    assert back["instance"].dtype == np.int64 and np.array_equal(back["instance"], instance)
    assert np.array_equal(back["onset"], onset, equal_nan=True)
    assert np.array_equal(back["heading"], heading) and np.array_equal(back["free"], free, equal_nan=True)
    memory = GuidanceMemory(instance=instance, onset=onset, heading=heading, free=free)
    assert np.array_equal(memory._packed, packed, equal_nan=True)
