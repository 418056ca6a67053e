"""The compiled engine: batches equal single fleets, the grid equals the dense loop, runs equal simulate()."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers import make_scenario
from hypothesis import given, settings
from hypothesis import strategies as st

import musv.engine.batch as engine_batch
from musv.engine import Batch, Memory, Workspace, plan
from musv.guidance import Guidance
from musv.metrics import compute_metrics
from musv.scenario import ObstacleSpec, load_scenario
from musv.sim.runs import group_batches, run_batch
from musv.simulate import simulate
from musv.tasks.avoidance import CollisionAvoidance

CONDITION1 = "scenarios/paper/condition1.toml"


def perturbed(base, seed, n_runs, spread=5.0):
    """``n_runs`` copies of ``base`` with start positions and the obstacle moved at random."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_runs):
        vessels = tuple(replace(v, position=tuple(np.add(v.position, rng.uniform(-spread, spread, 2))))
                        for v in base.vessels)
        obstacles = tuple(replace(o, centre=tuple(np.add(o.centre, rng.uniform(-10, 10, 2))))
                          for o in base.obstacles)
        out.append(replace(base, vessels=vessels, obstacles=obstacles))
    return out


def _plan(scenarios, positions, headings, speeds, memory=None):
    guidances = [Guidance.from_scenario(s) for s in scenarios]
    spec = scenarios[0].guidance
    batch = Batch.pack([g.tasks for g in guidances], np.stack([g.v_max for g in guidances]),
                       projection=spec.projection, bounded=spec.bounded)
    memory = memory or Memory.initial(batch, headings)
    return plan(batch, positions, headings, speeds, 0.0, memory, diagnostics=True)


def test_a_batched_step_equals_each_fleet_alone():
    runs = perturbed(load_scenario(CONDITION1), 1, 6)
    rng = np.random.default_rng(2)
    pos = np.stack([s.initial_positions() for s in runs])
    head, spd = rng.uniform(-3, 3, (6, 5)), rng.uniform(0, 1.5, (6, 5))
    together, mem = _plan(runs, pos, head, spd)
    for b, s in enumerate(runs):
        alone, mem_b = _plan([s], pos[b:b + 1], head[b:b + 1], spd[b:b + 1])
        for field in ("velocity", "heading", "task_velocity", "contribution", "scale"):
            assert np.allclose(getattr(together, field)[b], getattr(alone, field)[0], atol=1e-9,
                               rtol=0), field
        assert np.array_equal(together.active[b], alone.active[0])
        assert np.array_equal(mem.tidy().instance[b], mem_b.tidy().instance[0])


def test_a_workspace_plans_as_fresh_calls_whatever_the_obstacles_source():
    # A workspace's buffers are reused from call to call; obstacles packed by
    # the batch or passed in by the caller must plan alike.
    s = perturbed(load_scenario(CONDITION1), 4, 1)[0]
    moving = replace(s, obstacles=(*s.obstacles, ObstacleSpec((60.0, 10.0), 3.0, 1.0, velocity=(0.2, -0.1))))
    g = Guidance.from_scenario(moving)
    batch = Batch.pack([g.tasks], g.v_max)
    rng = np.random.default_rng(5)
    ws = Workspace(batch)
    fast = fresh = Memory.initial(batch, np.zeros((1, 5)))
    mine = batch.obstacles_at(3.0)
    for k in range(12):
        pos = moving.initial_positions()[None] + rng.uniform(-4, 4, (1, 5, 2))
        head, spd = rng.uniform(-3, 3, (1, 5)), rng.uniform(0, 1.5, (1, 5))
        # packed by the batch, the caller's same tuple, a caller's new tuple, in turn
        source = (None, mine, batch.obstacles_at(3.0))[k % 3]
        t = 3.0 if source is not None else 0.5 * k
        a, fast = plan(batch, pos, head, spd, t, fast, obstacles=source, workspace=ws)
        b, fresh = plan(batch, pos, head, spd, t, fresh, obstacles=source)
        for field in ("velocity", "heading", "speed", "unbounded_velocity", "left_out"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), (k, field)
        assert np.array_equal(fast.tidy().instance, fresh.tidy().instance)
        assert np.array_equal(fast.tidy().onset, fresh.tidy().onset, equal_nan=True)


def test_batched_runs_equal_runs_one_at_a_time():
    runs = perturbed(load_scenario(CONDITION1), 3, 8)
    together = run_batch(runs)
    serial = run_batch(runs, parallel=False)
    for b, s in enumerate(runs):
        alone = run_batch([s])
        for field in ("sailing_time_s", "max_expected_speed_mps", "min_inter_vessel_distance_m",
                      "min_obstacle_clearance_m", "formation_rms_error_m"):
            for other in (together, serial):
                assert abs(getattr(other, field)[b] - getattr(alone, field)[0]) <= 1e-9, field
        assert together.steps[b] == alone.steps[0]
    assert together.arrived.all()


@pytest.mark.parametrize("path", ["scenarios/paper/condition2.toml", "scenarios/paper/condition3.toml"])
@pytest.mark.parametrize("method", ["ansb", "nsb"])
def test_compiled_runs_reproduce_the_simulator(path, method):
    s = load_scenario(path)
    s = replace(s, guidance=replace(s.guidance, method=method))
    m = compute_metrics(simulate(s))
    r = run_batch([s])
    assert r.sailing_time_s[0] == m.sailing_time_s
    assert r.steps[0] == m.steps
    assert np.isclose(r.max_expected_speed_mps[0], m.max_expected_speed_mps, atol=1e-9)
    # One loop: the same trajectory; the metrics are summed in the loop on one
    # side and computed from the log by musv.metrics on the other.
    assert np.isclose(r.min_inter_vessel_distance_m[0], m.min_inter_vessel_distance_m, atol=1e-9)
    assert np.isclose(r.min_obstacle_clearance_m[0], m.min_obstacle_clearance_m, atol=1e-9)
    assert np.isclose(r.formation_rms_error_m[0], m.formation_rms_error_m, atol=1e-9)
    assert np.isclose(r.final_formation_error_m[0], m.final_formation_error_m, atol=1e-9)
    assert np.isclose(r.min_inter_vessel_time_s[0], m.min_inter_vessel_time_s, atol=1e-9)
    assert r.speed_bound_violations[0] == m.speed_bound_violations
    assert bool(r.bound_exceeded[0]) == (m.speed_bound_violations > 0)


def _crowd(n, seed, safe=5.0):
    rng = np.random.default_rng(seed)
    side = 6.0 * np.sqrt(n)  # dense enough that many pairs are inside the safe distance
    pos = rng.uniform(0, side, (n, 2))
    obstacles = [(tuple(rng.uniform(0, side, 2)), 4.0, 2.0) for _ in range(12)]
    s = make_scenario(pos, target=(side + 100, side / 2), obstacles=obstacles, safe=safe,
                      rule="symmetric")
    # and a polygon (the grid lists its candidates from its box)
    square = ObstacleSpec(shape="polygon", influence_radius=3.0, vertices=(
        (10.0, 10.0), (30.0, 10.0), (30.0, 30.0), (10.0, 30.0)))
    s = replace(s, obstacles=(*s.obstacles, square))
    return s, pos, rng.uniform(-3, 3, n), rng.uniform(0, 1.5, n)


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("layout", ["compact", "wide"])
def test_the_grid_finds_exactly_the_neighbours_of_the_dense_loop(monkeypatch, seed, layout):
    s, pos, head, spd = _crowd(300, seed)
    if layout == "wide":
        # one vessel far away: the fleet's box has more cells than the grid has
        # buckets, so the cells are hashed (and some share a bucket)
        pos = pos.copy()
        pos[0] = (3.0e5, -2.0e5)
    grid, mem_grid = _plan([s], pos[None], head[None], spd[None])
    assert grid.left_out.sum() == 0
    assert grid.active[0, :, :13].any()  # some vessels avoid obstacles
    monkeypatch.setattr(engine_batch, "table_size", lambda n: 1)  # force the dense loop
    dense, mem_dense = _plan([s], pos[None], head[None], spd[None])
    assert np.array_equal(mem_grid.tidy().instance, mem_dense.tidy().instance)
    assert np.array_equal(grid.velocity, dense.velocity)
    assert np.array_equal(grid.active, dense.active)


def test_batched_fleets_on_grids_equal_each_fleet_alone(monkeypatch):
    # Three crowded fleets of 50 (each on a grid, planned in cell order), so
    # the engine's blocks of 64 vessels start and end inside fleets; and the
    # same on two threads (a batch this small is otherwise planned on one).
    fleets = [_crowd(50, seed) for seed in range(3)]
    scenarios = [f[0] for f in fleets]
    pos, head, spd = (np.stack([f[k] for f in fleets]) for k in (1, 2, 3))
    together, mem = _plan(scenarios, pos, head, spd)
    monkeypatch.setattr(engine_batch, "PARALLEL_ABOVE", 0)
    threaded, mem_threaded = _plan(scenarios, pos, head, spd)
    for b, s in enumerate(scenarios):
        alone, mem_b = _plan([s], pos[b:b + 1], head[b:b + 1], spd[b:b + 1])
        assert alone.active[0].sum() > 50  # plenty of avoidance acting
        for field in ("velocity", "heading", "task_velocity", "contribution", "scale", "active"):
            assert np.array_equal(getattr(together, field)[b], getattr(alone, field)[0]), field
            assert np.array_equal(getattr(threaded, field)[b], getattr(alone, field)[0]), field
        assert np.array_equal(mem.tidy().instance[b], mem_b.tidy().instance[0])
        assert np.array_equal(mem_threaded.tidy().onset[b], mem_b.tidy().onset[0], equal_nan=True)


def test_a_vessel_short_of_slots_keeps_the_lowest_numbered_and_counts_the_rest():
    s = make_scenario([[0, 0], [0, 1], [1, 0], [1, 1], [0.5, 0.5]], safe=5.0)
    g = Guidance.from_scenario(s)
    batch = Batch.pack([g.tasks], g.v_max, max_neighbours=2)
    pos = s.initial_positions()[None]
    out, mem = plan(batch, pos, np.zeros((1, 5)), np.zeros((1, 5)), 0.0,
                    Memory.initial(batch, np.zeros((1, 5))))
    assert list(mem.instance[0, 4, :2]) == [0, 1]  # USV5 avoids USV1 and USV2 of USV1-4 (M = 0)
    assert out.left_out[0, 4] == 2


def test_a_batch_refuses_fleets_with_different_stacks():
    a = make_scenario([[0, 0], [5, 5]])
    b = replace(a, guidance=replace(a.guidance, priority=("target_reaching", "formation")))
    with pytest.raises(ValueError, match="stack"):
        Batch.pack([Guidance.from_scenario(a).tasks, Guidance.from_scenario(b).tasks],
                   np.ones((2, 2)))


def test_a_batch_refuses_fleets_with_different_inter_vessel_rules():
    # The rule is one option of the batch: two would silently become the last one.
    a = make_scenario([[0, 0], [5, 5]])
    params = dict(a.guidance.params)
    params["collision_avoidance"] = CollisionAvoidance.Params(inter_vessel_rule="symmetric")
    b = replace(a, guidance=replace(a.guidance, params=params))
    with pytest.raises(ValueError, match="inter-vessel rule"):
        Batch.pack([Guidance.from_scenario(a).tasks, Guidance.from_scenario(b).tasks], np.ones((2, 2)))


def test_runs_refuse_what_a_batch_cannot_step():
    s = load_scenario("scenarios/examples/reconfigure-gap.toml")
    assert s.n_legs > 1
    with pytest.raises(ValueError, match="waypoints"):
        run_batch([s])


def test_runs_group_scenarios_by_what_a_batch_must_share():
    base = load_scenario(CONDITION1)
    nsb = replace(base, guidance=replace(base.guidance, method="nsb"))
    nomoto = load_scenario("scenarios/paper/nominal/ansb-2m.toml")
    legs = load_scenario("scenarios/examples/reconfigure-gap.toml")
    # One speed bound per batch: NSB (unbounded) and ANSB cannot share one.
    with pytest.raises(ValueError, match="method"):
        run_batch([base, nsb])
    # nor one vessel model another
    with pytest.raises(ValueError, match="simulation"):
        run_batch([base, replace(base, simulation=replace(base.simulation, model="nomoto"))])
    moved = perturbed(base, 7, 1)[0]
    groups, refused = group_batches([base, nsb, nomoto, moved, legs])
    assert groups == [[0, 3], [1], [2]] and refused == [4]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 60), method=st.sampled_from(["ansb", "nsb"]))
def test_any_fleet_plans_finite_and_ansb_within_vmax(seed, n, method):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-40, 40, (n, 2))
    obstacles = [(tuple(rng.uniform(-40, 40, 2)), 5.0, 1.0)]
    s = make_scenario(pos, obstacles=obstacles, method=method, rule="symmetric")
    out, _ = _plan([s], pos[None], rng.uniform(-3, 3, (1, n)), rng.uniform(0, 1.5, (1, n)))
    assert np.all(np.isfinite(out.velocity))
    if method == "ansb":
        assert np.all(out.speed <= 1.5 * (1 + 1e-12))
    # the fused plan is the sum of what each level adds
    assert np.allclose(out.contribution.sum(axis=2), out.velocity, atol=1e-12)


def test_a_moving_obstacle_is_compensated_in_the_runs_as_in_the_simulator():
    s = make_scenario([[0, 0], [0, 10]], target=(200, 5))
    s = replace(s, obstacles=(ObstacleSpec((120.0, -40.0), 5.0, 5.0, velocity=(0.0, 0.5)),))
    s = replace(s, simulation=replace(s.simulation, dt=1.0, max_time=1000.0))
    m = compute_metrics(simulate(s))
    r = run_batch([s])
    assert r.sailing_time_s[0] == m.sailing_time_s
    assert np.isclose(r.min_obstacle_clearance_m[0], m.min_obstacle_clearance_m, atol=1e-6)


def test_a_simulation_warns_when_a_vessel_runs_out_of_avoidance_slots():
    from musv.exceptions import MusvWarning

    ring = tuple(ObstacleSpec((3 * float(np.cos(a)), 3 * float(np.sin(a))), 0.5, 5.0)
                 for a in np.linspace(0, 6, 20))  # 20 obstacles around USV1, all in reach
    s = make_scenario([[0, 0], [50, 0]], target=(100, 0))
    s = replace(s, obstacles=ring, simulation=replace(s.simulation, max_time=3.0))
    with pytest.warns(MusvWarning, match="vessel.s. 1 had more obstacles"):
        simulate(s)
