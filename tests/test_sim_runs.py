"""One loop: ``simulate`` and the batch runner give the same numbers, on 200 random scenarios.

Half on the kinematic vessel (paper condition 1), half on the Nomoto model
under its autopilot (the nominal 2 m case, its target brought closer), each
half under NSB and ANSB, with the obstacle moved, a second obstacle crossing
(on a constant velocity or a timed track) and, for some, a current. Every
scenario runs through :func:`musv.simulate.simulate`, its metrics computed
from the log by :mod:`musv.metrics`, and in batches through
:func:`musv.sim.runs.run_batch`, which sums them in the loop: the same
trajectory, so sailing times and step counts are equal and the distances
agree to round-off.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from musv.disturbances import Disturbance
from musv.metrics import compute_metrics
from musv.scenario import ObstacleSpec, load_scenario
from musv.sim.runs import group_batches, run_batch
from musv.simulate import simulate

#: [m, m/s, s] the metrics computed two ways from one trajectory: round-off only.
TOL = 1e-9
PER_CASE = 50  # x 2 models x 2 methods = 200 scenarios


def random_scenarios(model: str, method: str, seed: int) -> list:
    if model == "kinematic":
        base = load_scenario("scenarios/paper/condition1.toml")
    else:
        base = load_scenario("scenarios/paper/nominal/ansb-2m.toml")
        base = replace(base, target=(250.0, 150.0), simulation=replace(base.simulation, max_time=600.0))
    base = base.with_method(method)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(PER_CASE):
        vessels = tuple(replace(v, position=tuple(np.add(v.position, rng.uniform(-5, 5, 2))))
                        for v in base.vessels)
        moved = tuple(np.add(base.obstacles[0].centre, rng.uniform(-15, 15, 2)))
        first = replace(base.obstacles[0], centre=moved)
        t0 = float(rng.uniform(0, 60))
        start = tuple(rng.uniform([40, -60], [120, -20]))
        if k % 2:
            crossing = ObstacleSpec(start, 3.0, 2.0, velocity=tuple(rng.uniform([-0.2, 0.2], [0.2, 0.6])))
        else:
            end = (start[0] + float(rng.uniform(-40, 40)), start[1] + float(rng.uniform(60, 140)))
            crossing = ObstacleSpec(radius=3.0, influence_radius=2.0,
                                    track=((t0, *start), (t0 + 200.0, *end),
                                           (t0 + 400.0, end[0], end[1] + 50.0)))
        environment = (Disturbance(current=tuple(rng.uniform(-0.1, 0.1, 2))) if k % 3 == 0
                       else Disturbance())
        out.append(replace(base, name=f"{model}-{method}-{k}", vessels=vessels, obstacles=(first, crossing),
                           environment=environment))
    return out


@pytest.mark.parametrize("model", ["kinematic", "nomoto"])
@pytest.mark.parametrize("method", ["nsb", "ansb"])
def test_simulate_and_the_batch_runner_agree(model, method):
    scenarios = random_scenarios(model, method, seed=11 if model == "kinematic" else 12)
    groups, refused = group_batches(scenarios)
    assert not refused and len(groups) == 4  # a track or a velocity, with a current or without
    summaries = {}
    for group in groups:
        summary = run_batch([scenarios[q] for q in group])
        for r, q in enumerate(group):
            summaries[q] = (summary, r)
    arrived = 0
    for q, s in enumerate(scenarios):
        m = compute_metrics(simulate(s))
        summary, r = summaries[q]
        assert summary.steps[r] == m.steps, s.name
        if m.completed:
            arrived += 1
            assert summary.sailing_time_s[r] == m.sailing_time_s, s.name
        else:
            assert math.isnan(summary.sailing_time_s[r]), s.name
        assert summary.speed_bound_violations[r] == m.speed_bound_violations, s.name
        for ours, theirs in (
                (summary.max_expected_speed_mps[r], m.max_expected_speed_mps),
                (summary.min_inter_vessel_distance_m[r], m.min_inter_vessel_distance_m),
                (summary.min_inter_vessel_time_s[r], m.min_inter_vessel_time_s),
                (summary.min_obstacle_clearance_m[r], m.min_obstacle_clearance_m),
                (summary.formation_rms_error_m[r], m.formation_rms_error_m),
                (summary.final_formation_error_m[r], m.final_formation_error_m)):
            assert abs(ours - theirs) <= TOL, s.name
    if model == "kinematic" or method == "ansb":
        # The runs mostly sail to the end, or they test little (NSB under the Nomoto model,
        # slower by tens of times, is cut at 600 s, on its way).
        assert arrived >= PER_CASE // 2


def test_a_run_is_the_same_alone_and_in_a_batch():
    scenarios = [s for s in random_scenarios("nomoto", "ansb", seed=5)[:16]
                 if not s.environment.active and not s.obstacles[1].track]  # one batch
    assert len(scenarios) >= 4
    together = run_batch(scenarios)
    serial = run_batch(scenarios, parallel=False)
    for r, s in enumerate(scenarios):
        alone = run_batch([s])
        for field in ("sailing_time_s", "min_inter_vessel_distance_m", "min_obstacle_clearance_m",
                      "formation_rms_error_m", "max_expected_speed_mps"):
            for other in (together, serial):
                assert np.array_equal(getattr(other, field)[r], getattr(alone, field)[0],
                                      equal_nan=True), field
