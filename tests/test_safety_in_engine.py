"""The safety filter inside the engine (``[guidance.safety_filter]``, issue 17).

* One step: :meth:`musv.guidance.Guidance.step` with the filter on gives
  exactly what the standalone :func:`musv.safety.filter_velocities` gives for
  the same positions, current velocities and obstacles, its desired velocities
  the plan with the filter off (a dense fleet, a grid-sized fleet, unequal
  speed limits, a batch of fleets).
* The guarantee in the closed loop (kinematic model): on seeded random
  scenarios (2-8 vessels, 0-3 fixed circles, ANSB) no two vessels come closer
  than the separation less :data:`TOLERANCE`, at the samples or between them,
  and no vessel enters an obstacle, up to the first plan the filter reported
  INFEASIBLE_SAFEST; the counts print with ``-s``.
* Vessel 1 avoids nobody under the logical rule: a slow vessel on its course
  is run into with the filter off and kept apart with it on.
* Off (the default), the filter changes nothing: an explicit ``enabled = false``
  runs bit-identical to the default, and the statuses read PASSED.
* The scenario keys and their errors.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from musv.engine import Batch, plan
from musv.exceptions import ScenarioError
from musv.fleet import FleetState
from musv.guidance import Guidance, leg_tasks
from musv.metrics import compute_metrics
from musv.safety import FilterParameters, Status, filter_velocities
from musv.scenario.load import load_scenario, parse_scenario, read_toml
from musv.scenario.schema import Scenario
from musv.sim.runs import run_batch
from musv.simulate import simulate

#: [m] what the closed loop may fall short of the separation by. The kinematic
#: vessel sails the plan's speed along the plan's heading (eq. 7), the plan's
#: velocity to rounding, except where the plan is slower than the heading-hold
#: speed (1e-3 m/s), when it keeps its last heading: two vessels each off by at
#: most 1e-3 m/s over a step of 1 s.
TOLERANCE = 2 * 1e-3 * 1.0 + 1e-9

HORIZON = 5.0


def _with_filter(scenario: Scenario, **settings: Any) -> Scenario:
    spec = dataclasses.replace(scenario.guidance.safety_filter, enabled=True, **settings)
    return dataclasses.replace(scenario, guidance=dataclasses.replace(scenario.guidance, safety_filter=spec))


def _table(n: int, positions: np.ndarray, target: tuple[float, float], *, obstacles: tuple = (),
           enabled: bool = True, rule: str = "logical", size: float = 20.0, max_time: float = 300.0,
           dt: float = 1.0, every: int = 1, v_max: np.ndarray | None = None,
           priority: tuple[str, ...] = ("collision_avoidance", "target_reaching", "formation"),
           model: str = "kinematic") -> dict:
    vm = np.full(n, 1.5) if v_max is None else v_max
    return {
        "scenario": {"name": "safety-filter"},
        "simulation": {"model": model, "dt_s": dt, "max_time_s": max_time, "guidance_every": every},
        "mission": {"target_m": [float(target[0]), float(target[1])]},
        "formation": {"shape": "polygon", "size_m": size},
        "guidance": {"method": "ansb", "priority": list(priority),
                     "collision_avoidance": {"inter_vessel_rule": rule, "vessel_safe_distance_m": 5.0},
                     "safety_filter": {"enabled": enabled, "horizon_s": HORIZON}},
        "vessel": [{"position_m": [float(x), float(y)], "v_max_mps": float(v)}
                   for (x, y), v in zip(positions, vm, strict=True)],
        "obstacles": [{"centre_m": [float(cx), float(cy)], "radius_m": float(r)} for cx, cy, r in obstacles],
    }


def _circles(scenario: Scenario) -> np.ndarray:
    return np.array([(*o.centre, o.radius) for o in scenario.obstacles if o.shape == "circle"],
                    dtype=float).reshape(-1, 3)


def _current(fleet: FleetState) -> np.ndarray:
    return fleet.speeds[:, None] * np.stack([np.cos(fleet.headings), np.sin(fleet.headings)], axis=1)


def _neighbour_lists(positions: np.ndarray, v_max: np.ndarray, p: FilterParameters) -> tuple:
    """Each vessel's neighbours as the engine takes them: ``|r| < R + tau (v_i + v_j)``, nearest first."""
    n = len(positions)
    lists = np.zeros((n, p.max_neighbours), dtype=np.int64)
    counts = np.zeros(n, dtype=np.int64)
    for i in range(n):
        r = positions - positions[i]
        d = r[:, 0] * r[:, 0] + r[:, 1] * r[:, 1]
        limit = p.separation + p.tau * (v_max[i] + v_max)
        near = [j for j in range(n) if j != i and d[j] < limit[j] * limit[j]]
        near.sort(key=lambda j: (d[j], j))
        near = near[:p.max_neighbours]
        lists[i, :len(near)], counts[i] = near, len(near)
    return lists, counts


# --- one step against the standalone filter ---------------------------------------------------


def _step_pairs(scenario: Scenario, rng: np.random.Generator, spread: float, steps: int) -> list:
    """Random states of ``scenario``'s fleet: (fleet, filtered output, unfiltered output, guidance)."""
    on, off = Guidance.from_scenario(_with_filter(scenario)), Guidance.from_scenario(scenario)
    n = scenario.n_vessels
    out = []
    for _ in range(steps):
        centre = rng.uniform(-10.0, 10.0, 2)
        fleet = FleetState(centre + rng.uniform(-spread, spread, (n, 2)), rng.uniform(-math.pi, math.pi, n),
                           rng.uniform(0.0, 1.0, n) * scenario.v_max())
        filtered, _ = on.step(fleet, on.initial_memory(fleet))
        plain, _ = off.step(fleet, off.initial_memory(fleet))
        out.append((fleet, filtered, plain, on))
    return out


def test_step_equals_the_standalone_filter() -> None:
    """Guidance.step with the filter: the standalone filter of the unfiltered plan, bit for bit."""
    scenario = load_scenario("scenarios/paper/condition1.toml")
    rng = np.random.default_rng(17)
    statuses = []
    for fleet, filtered, plain, guidance in _step_pairs(scenario, rng, 15.0, 40):
        p = guidance.filter_parameters
        assert p is not None
        wide = dataclasses.replace(p, neighbour_range=p.separation + 2 * p.tau * 1.5)
        want, status = filter_velocities(fleet.positions, _current(fleet), plain.velocity, scenario.v_max(),
                                         wide, obstacles=_circles(scenario))
        np.testing.assert_array_equal(filtered.velocity, want)
        np.testing.assert_array_equal(filtered.filter_status, status)
        speed = np.sqrt(want[:, 0] * want[:, 0] + want[:, 1] * want[:, 1])
        np.testing.assert_array_equal(filtered.speed, speed)
        np.testing.assert_array_equal(plain.filter_status, np.full(scenario.n_vessels, Status.PASSED))
        # The unbounded (fused) velocity is the filter's input's, unchanged.
        np.testing.assert_array_equal(filtered.unbounded_velocity, plain.unbounded_velocity)
        statuses.append(status)
    statuses = np.concatenate(statuses)
    # Both verdicts were met: the comparison covers the safest velocity too.
    assert (statuses == Status.FEASIBLE).any() and (statuses == Status.INFEASIBLE_SAFEST).any()


def test_step_with_levels_and_unequal_speed_limits() -> None:
    """The dense-record path plans the same; unequal v_max: each pair's own range, lists given."""
    rng = np.random.default_rng(5)
    n = 6
    v_max = rng.uniform(0.5, 2.0, n)
    scenario = parse_scenario(_table(n, rng.uniform(-40.0, 40.0, (n, 2)), (300.0, 0.0),
                                     obstacles=((60.0, 0.0, 8.0),), enabled=False, v_max=v_max))
    for fleet, filtered, plain, guidance in _step_pairs(scenario, rng, 18.0, 30):
        p = guidance.filter_parameters
        assert p is not None
        lists, counts = _neighbour_lists(fleet.positions, v_max, p)
        want, status = filter_velocities(fleet.positions, _current(fleet), plain.velocity, v_max, p,
                                         obstacles=_circles(scenario), neighbours=lists, counts=counts)
        np.testing.assert_array_equal(filtered.velocity, want)
        np.testing.assert_array_equal(filtered.filter_status, status)
        levels, _ = guidance.step(fleet, guidance.initial_memory(fleet), levels=True)
        np.testing.assert_array_equal(levels.velocity, filtered.velocity)
        np.testing.assert_array_equal(levels.filter_status, filtered.filter_status)


def test_grid_sized_fleet_equals_the_standalone_filter() -> None:
    """A fleet large enough for the neighbour grid (48 vessels) finds the brute force's neighbours."""
    rng = np.random.default_rng(3)
    n = 48
    scenario = parse_scenario(_table(n, rng.uniform(-200.0, 200.0, (n, 2)), (600.0, 0.0), enabled=False,
                                     size=60.0))
    for fleet, filtered, plain, guidance in _step_pairs(scenario, rng, 60.0, 6):
        p = guidance.filter_parameters
        assert p is not None
        wide = dataclasses.replace(p, neighbour_range=p.separation + 2 * p.tau * 1.5)
        want, status = filter_velocities(fleet.positions, _current(fleet), plain.velocity, scenario.v_max(),
                                         wide)
        np.testing.assert_array_equal(filtered.velocity, want)
        np.testing.assert_array_equal(filtered.filter_status, status)


def test_batch_of_fleets() -> None:
    """musv.engine.plan on a batch of fleets: each fleet as the standalone filter has it."""
    scenario = load_scenario("scenarios/paper/condition2.toml")
    guidance = Guidance.from_scenario(_with_filter(scenario))
    p = guidance.filter_parameters
    assert p is not None
    tasks = leg_tasks(scenario)[0]
    b, n = 4, scenario.n_vessels
    rng = np.random.default_rng(11)
    positions = rng.uniform(-12.0, 12.0, (b, n, 2))
    headings, speeds = rng.uniform(-math.pi, math.pi, (b, n)), rng.uniform(0.0, 1.5, (b, n))
    plain_batch = Batch.pack([tasks] * b, scenario.v_max())
    batch = Batch.pack([tasks] * b, scenario.v_max(), safety=p)
    plain, _ = plan(plain_batch, positions, headings, speeds, 0.0, plain_batch.initial_memory(headings))
    desired = plain.velocity.copy()
    filtered, _ = plan(batch, positions, headings, speeds, 0.0, batch.initial_memory(headings))
    assert filtered.filter_status is not None
    wide = dataclasses.replace(p, neighbour_range=p.separation + 2 * p.tau * 1.5)
    for q in range(b):
        fleet = FleetState(positions[q], headings[q], speeds[q])
        want, status = filter_velocities(positions[q], _current(fleet), desired[q], scenario.v_max(), wide,
                                         obstacles=_circles(scenario))
        np.testing.assert_array_equal(filtered.velocity[q], want)
        np.testing.assert_array_equal(filtered.filter_status[q], status)


def test_threaded_batch() -> None:
    """A batch large enough for several threads (2100 vessels) filters each fleet as the standalone filter."""
    from musv.engine.batch import PARALLEL_ABOVE
    scenario = load_scenario("scenarios/paper/condition2.toml")
    guidance = Guidance.from_scenario(_with_filter(scenario))
    p = guidance.filter_parameters
    assert p is not None
    tasks = leg_tasks(scenario)[0]
    n = scenario.n_vessels
    b = PARALLEL_ABOVE // n + 10
    rng = np.random.default_rng(23)
    positions = rng.uniform(-12.0, 12.0, (b, n, 2))
    headings, speeds = rng.uniform(-math.pi, math.pi, (b, n)), rng.uniform(0.0, 1.5, (b, n))
    plain_batch = Batch.pack([tasks] * b, scenario.v_max())
    batch = Batch.pack([tasks] * b, scenario.v_max(), safety=p)
    plain, _ = plan(plain_batch, positions, headings, speeds, 0.0, plain_batch.initial_memory(headings))
    desired = plain.velocity.copy()
    filtered, _ = plan(batch, positions, headings, speeds, 0.0, batch.initial_memory(headings))
    assert filtered.filter_status is not None
    wide = dataclasses.replace(p, neighbour_range=p.separation + 2 * p.tau * 1.5)
    for q in range(0, b, 37):
        fleet = FleetState(positions[q], headings[q], speeds[q])
        want, status = filter_velocities(positions[q], _current(fleet), desired[q], scenario.v_max(), wide,
                                         obstacles=_circles(scenario))
        np.testing.assert_array_equal(filtered.velocity[q], want)
        np.testing.assert_array_equal(filtered.filter_status[q], status)


# --- the guarantee in the closed loop -----------------------------------------------------------


def _random_scenario(seed: int) -> Scenario:
    """2-8 vessels at least 8 m apart, 0-3 fixed circles on the course clear of starts and goals."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 9))
    starts: list[np.ndarray] = []
    while len(starts) < n:
        p = rng.uniform(-25.0, 25.0, 2)
        if all(np.linalg.norm(p - q) >= 8.0 for q in starts):
            starts.append(p)
    positions = np.array(starts)
    target = (float(rng.uniform(120.0, 200.0)), float(rng.uniform(-60.0, 60.0)))
    rule = "logical" if rng.random() < 0.7 else "symmetric"
    every = 1 if rng.random() < 0.7 else 2
    dt = 1.0 / every
    base = dict(rule=rule, size=float(rng.uniform(12.0, 25.0)), max_time=220.0, dt=dt, every=every)
    goals = parse_scenario(_table(n, positions, target, **base)).goals()
    obstacles = []
    for _ in range(int(rng.integers(0, 4))):
        for _ in range(50):
            s = rng.uniform(0.3, 0.8)
            centre = (1 - s) * positions.mean(axis=0) + s * np.array(target) + rng.uniform(-15.0, 15.0, 2)
            radius = float(rng.uniform(3.0, 15.0))
            clear = np.concatenate([positions, goals])
            if np.min(np.linalg.norm(clear - centre, axis=1)) > radius + 8.0 and all(
                    np.linalg.norm(centre - np.array(o[:2])) > radius + o[2] + 8.0 for o in obstacles):
                obstacles.append((float(centre[0]), float(centre[1]), radius))
                break
    return parse_scenario(_table(n, positions, target, obstacles=tuple(obstacles), **base))


def _closest(log: Any, end: int) -> tuple[float, float]:
    """Closest vessel pair and deepest obstacle approach [m] over samples ``0 .. end`` and between them."""
    pos = log.positions[:end + 1]
    n = pos.shape[1]
    pair = math.inf
    for i in range(n):
        for j in range(i):
            rel = pos[:, i] - pos[:, j]
            pair = min(pair, _segments(rel))
    obstacle = math.inf
    for spec in log.obstacle_specs:
        if spec["shape"] != "circle":
            continue
        for i in range(n):
            rel = pos[:, i] - np.asarray(spec["centre"])
            obstacle = min(obstacle, _segments(rel) - spec["radius"])
    return pair, obstacle


def _segments(rel: np.ndarray) -> float:
    """The least ``|rel|`` on the straight segments between consecutive rows."""
    if len(rel) == 1:
        return float(np.linalg.norm(rel[0]))
    a, d = rel[:-1], np.diff(rel, axis=0)
    dd = np.sum(d * d, axis=1)
    t = np.clip(np.where(dd > 0, -np.sum(a * d, axis=1) / np.where(dd > 0, dd, 1.0), 0.0), 0.0, 1.0)
    c = a + t[:, None] * d
    return float(np.sqrt(np.sum(c * c, axis=1)).min())


def _off(scenario: Scenario) -> Scenario:
    spec = dataclasses.replace(scenario.guidance.safety_filter, enabled=False)
    return dataclasses.replace(scenario, guidance=dataclasses.replace(scenario.guidance, safety_filter=spec))


def test_closed_loop_keeps_the_separation() -> None:
    """Kinematic loop, 16 random scenarios: separation and obstacles kept while every plan is FEASIBLE.

    The same scenarios without the filter come closer than the separation (or
    into a circle) in some runs: the check is not vacuous.
    """
    runs = infeasible = vessel_steps = 0
    worst_pair, worst_obstacle = math.inf, math.inf
    off_pair, off_obstacle, off_short = math.inf, math.inf, 0
    for seed in range(16):
        scenario = _random_scenario(seed)
        separation = scenario.guidance.safety_filter.separation
        plain = compute_metrics(simulate(_off(scenario)))
        off_pair = min(off_pair, plain.min_inter_vessel_distance_m)
        if not math.isnan(plain.min_obstacle_clearance_m):
            off_obstacle = min(off_obstacle, plain.min_obstacle_clearance_m)
        off_short += plain.min_inter_vessel_distance_m < separation
        log = simulate(scenario)
        assert log.filter_status is not None
        status = log.filter_status
        bad = np.flatnonzero((status == Status.INFEASIBLE_SAFEST).any(axis=1))
        # The guarantee covers the steps sailed on FEASIBLE plans: up to the sample the
        # first infeasible plan was made at (the segment into it was planned feasibly).
        end = int(bad[0]) if bad.size else len(log.time) - 1
        pair, obstacle = _closest(log, end)
        assert pair >= separation - TOLERANCE, (seed, pair, end)
        assert obstacle >= -TOLERANCE, (seed, obstacle, end)
        metrics = compute_metrics(log)
        assert metrics.safety_filter_infeasible_steps == int(np.sum(status == Status.INFEASIBLE_SAFEST))
        runs += 1
        infeasible += int(np.sum(status == Status.INFEASIBLE_SAFEST))
        vessel_steps += status.size
        worst_pair, worst_obstacle = min(worst_pair, pair), min(worst_obstacle, obstacle)
    assert off_short > 0 and off_pair < 5.0
    print(f"\nsafety filter, kinematic loop: {runs} random scenarios, {vessel_steps} vessel-steps, "
          f"{infeasible} infeasible; closest pair 5 m {worst_pair - 5.0:+.1e} m, "
          f"deepest obstacle approach {worst_obstacle:.3e} m (0: the boundary); without the filter: "
          f"{off_short} runs closer than 5 m, closest pair {off_pair:.3f} m, deepest obstacle approach "
          f"{off_obstacle:.3f} m")


def _avoids_nobody(enabled: bool, slow: float = 0.35) -> Scenario:
    """Vessel 1 sails straight at a slow vessel 2 (``slow`` m/s) on its course: under the
    logical rule vessel 1 avoids nobody, and vessel 2 cannot get away in time."""
    positions = np.array([[-60.0, 0.0], [0.0, 0.0], [-10.0, 20.0], [-10.0, -20.0], [-20.0, 10.0]])
    stack = ("collision_avoidance", "target_reaching")
    table = _table(5, positions, (150.0, 0.0), enabled=enabled, priority=stack)
    start, goal = positions[0], parse_scenario(table).goals()[0]
    on_course = start + 100.0 * (goal - start) / np.linalg.norm(goal - start)
    positions[1] = on_course
    v_max = np.array([1.5, slow, 1.5, 1.5, 1.5])
    return parse_scenario(_table(5, positions, (150.0, 0.0), enabled=enabled, v_max=v_max, priority=stack))


def test_vessel_that_avoids_nobody_is_kept_apart() -> None:
    """Off: vessel 1 runs into vessel 2's safe distance (< 4 m); on: 5 m kept, every plan FEASIBLE."""
    off = compute_metrics(simulate(_avoids_nobody(False)))
    on = compute_metrics(simulate(_avoids_nobody(True)))
    assert off.min_inter_vessel_pair == [1, 2]
    assert off.min_inter_vessel_distance_m < 4.0
    assert off.safety_filter_infeasible_steps is None
    assert on.safety_filter_infeasible_steps == 0
    assert on.min_inter_vessel_distance_m >= 5.0 - TOLERANCE
    # Slower still, vessel 2 cannot take its half: infeasible plans, reported.
    slower = compute_metrics(simulate(_avoids_nobody(True, 0.25)))
    assert slower.safety_filter_infeasible_steps
    print(f"\nvessel 1 avoids nobody: closest {off.min_inter_vessel_distance_m:.3f} m with the filter off, "
          f"{on.min_inter_vessel_distance_m:.6f} m with it on; vessel 2 at 0.25 m/s: "
          f"{slower.min_inter_vessel_distance_m:.3f} m, {slower.safety_filter_infeasible_steps} "
          "infeasible vessel-steps")


def test_batch_runs_count_as_the_log() -> None:
    """run_batch (the loop over a batch of fleets) filters as simulate does and counts as the log."""
    scenarios = [_avoids_nobody(True, 0.25), _avoids_nobody(True, 0.3)]
    summary = run_batch(scenarios, parallel=False)
    assert summary.safety_filter_infeasible_steps is not None
    for q, scenario in enumerate(scenarios):
        metrics = compute_metrics(simulate(scenario))
        assert metrics.safety_filter_infeasible_steps
        assert summary.safety_filter_infeasible_steps[q] == metrics.safety_filter_infeasible_steps
        assert summary.min_inter_vessel_distance_m[q] == pytest.approx(metrics.min_inter_vessel_distance_m,
                                                                       abs=1e-9)


def test_report_shows_the_count_only_with_the_filter() -> None:
    """The report's metrics table has the infeasible count with the filter on, no row with it off."""
    from musv.output.report import METRIC_LABELS, _metrics_section
    label = METRIC_LABELS["safety_filter_infeasible_steps"]
    on, off = simulate(_avoids_nobody(True, 0.25)), simulate(_avoids_nobody(False, 0.25))
    section = _metrics_section(compute_metrics(on), on)
    assert label in section
    row = section[section.index(label):].split("</tr>")[0]
    count = compute_metrics(on).safety_filter_infeasible_steps
    assert count and row.endswith(f">{count}</td>"), row
    assert label not in _metrics_section(compute_metrics(off), off)


def test_nomoto_runs_with_the_filter() -> None:
    """The Nomoto loop takes the filter too; no guarantee (the hull does not sail the plan at once).

    The random scenarios of the kinematic test under Dolphin-I's eq. 6 and
    autopilot (``dt`` 0.1 s, ``v_max`` 1 m/s, the projected speed reference),
    with and without the filter: the numbers print with ``-s``.
    """
    r = dataclasses.replace
    pairs, obstacles, infeasible, vessel_steps, short = [], [], 0, 0, [0, 0]
    for seed in range(16):
        kinematic = _random_scenario(seed)
        sim = r(kinematic.simulation, model="nomoto", dt=0.1, guidance_every=1, speed_reference="projected")
        scenario = r(kinematic, simulation=sim, vessels=tuple(r(v, v_max=1.0) for v in kinematic.vessels))
        logs = simulate(_off(scenario)), simulate(scenario)
        assert logs[0].filter_status is None and logs[1].filter_status is not None
        assert logs[1].filter_status.shape == logs[1].time.shape + (scenario.n_vessels,)
        assert set(np.unique(logs[1].filter_status)) <= {Status.FEASIBLE, Status.INFEASIBLE_SAFEST}
        metrics = [compute_metrics(log) for log in logs]
        pairs.append([m.min_inter_vessel_distance_m for m in metrics])
        obstacles.append([m.min_obstacle_clearance_m for m in metrics])
        for k, m in enumerate(metrics):
            short[k] += m.min_inter_vessel_distance_m < 5.0
        infeasible += metrics[1].safety_filter_infeasible_steps or 0
        vessel_steps += logs[1].filter_status.size
    pair, obstacle = np.nanmin(np.array(pairs), axis=0), np.nanmin(np.array(obstacles), axis=0)
    print(f"\nnomoto loop, 16 random scenarios: without the filter {short[0]} runs closer than 5 m, closest "
          f"pair {pair[0]:.3f} m, deepest obstacle approach {obstacle[0]:.3f} m; with it {short[1]} runs, "
          f"{pair[1]:.3f} m, {obstacle[1]:.3f} m, {infeasible} infeasible of {vessel_steps} vessel-steps")


# --- off changes nothing ------------------------------------------------------------------------


def test_off_is_the_default_and_changes_nothing() -> None:
    """An explicit ``enabled = false`` runs bit-identical to no table at all; statuses PASSED, no metric."""
    path = "scenarios/paper/condition3.toml"
    default = load_scenario(path)
    assert not default.guidance.safety_filter.enabled
    data = read_toml(path)
    data["guidance"]["safety_filter"] = {"enabled": False, "horizon_s": 9.0}
    explicit = parse_scenario(data, source=path)
    a, b = simulate(default), simulate(explicit)
    for name, value in a.__dict__.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, getattr(b, name), err_msg=name)
    assert a.filter_status is None and b.filter_status is None
    assert compute_metrics(a).to_dict() == compute_metrics(b).to_dict()
    assert compute_metrics(a).safety_filter_infeasible_steps is None
    guidance = Guidance.from_scenario(default)
    fleet = FleetState(default.initial_positions(), default.initial_headings(), np.zeros(default.n_vessels))
    out, _ = guidance.step(fleet, guidance.initial_memory(fleet))
    np.testing.assert_array_equal(out.filter_status, np.full(default.n_vessels, Status.PASSED))


# --- the scenario keys --------------------------------------------------------------------------


def _loaded(**keys: Any) -> Scenario:
    table = _table(3, np.array([[0.0, 0.0], [0.0, 10.0], [0.0, -10.0]]), (100.0, 0.0))
    table["guidance"]["safety_filter"] = keys
    return parse_scenario(table, source="fleet.toml")


def test_scenario_keys_and_defaults() -> None:
    spec = _loaded().guidance.safety_filter
    assert not spec.enabled and spec.separation == 5.0 and spec.horizon == 5.0
    assert spec.obstacle_horizon == 5.0 and spec.max_neighbours == 16 and spec.obstacle_margin == 0.0
    keys = {"enabled": True, "horizon_s": 8.0, "max_neighbours": 4, "obstacle_margin_m": 1.5}
    spec = _loaded(**keys).guidance.safety_filter
    assert spec.enabled and spec.horizon == 8.0 and spec.obstacle_horizon == 8.0
    assert spec.max_neighbours == 4 and spec.obstacle_margin == 1.5
    table = _table(3, np.array([[0.0, 0.0], [0.0, 10.0], [0.0, -10.0]]), (100.0, 0.0))
    table["guidance"]["collision_avoidance"]["vessel_safe_distance_m"] = 7.0
    del table["guidance"]["safety_filter"]
    assert parse_scenario(table).guidance.safety_filter.separation == 7.0  # the avoidance's safe distance


@pytest.mark.parametrize(("keys", "field", "words"), [
    ({"enabled": "yes"}, "guidance.safety_filter.enabled", "true or false"),
    ({"separation_m": 0.0}, "guidance.safety_filter.separation_m", "> 0"),
    ({"horizon_s": 0.5}, "guidance.safety_filter.horizon_s", "at least the plan's step"),
    ({"obstacle_horizon_s": 0.2}, "guidance.safety_filter.obstacle_horizon_s", "at least the plan's step"),
    ({"max_neighbours": 0}, "guidance.safety_filter.max_neighbours", "integer >= 1"),
    ({"obstacle_margin_m": -1.0}, "guidance.safety_filter.obstacle_margin_m", ">= 0"),
    ({"horizon": 5.0}, "guidance.safety_filter.horizon", "horizon_s"),
])
def test_scenario_errors(keys: dict, field: str, words: str) -> None:
    with pytest.raises(ScenarioError) as caught:
        _loaded(**keys)
    text = str(caught.value)
    assert field in text and words in text and "fleet.toml" in text, text
