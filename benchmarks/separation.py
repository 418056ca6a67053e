"""Study: separation with and without the safety filter, on many runs (issue 17).

Two sets of runs, each sailed twice with the compiled batch runner
(:func:`musv.sim.runs.run_batch`, the path of ``musv sweep``): once as the
scenario is (the filter off) and once with ``[guidance.safety_filter]``
switched on (its defaults: the collision avoidance's vessel safe distance,
a 5 s horizon).

* **Randomised condition 1**: the paper's condition 1 (ANSB, kinematic), every
  start moved by up to 5 m and the obstacle by up to 10 m per axis (the runs
  of ``benchmarks/guidance_step.py --runs``).
* **Random scenarios**: 2-8 vessels started at least 8 m apart, 0-3 fixed
  circles (radius 3-15 m, influence margin 0.5-5 m) between the fleet and
  its target, clear of the starts and goals by 8 m, a 12-25 m polygon
  formation, the logical or symmetric rule between vessels, ANSB, kinematic,
  dt 1 s, to arrival or 3000 s.

For each set and setting it prints the share of runs that arrived, the
sailing time (median and 5-95 %), the share of runs in which two vessels came
within 1 m (and how many runs start two vessels that close) and the closest
approach of any two (at the samples and between them, as ``metrics.json``
gives it), the runs in which two came closer than both 1 m and their start,
the closest approach to an obstacle's boundary (negative: inside it), and the
vessel-steps sailed on a plan the filter found infeasible.

Run: ``python benchmarks/separation.py [--condition1 N] [--random N] [--seed S]``
(defaults 10 000 and 1000). Not a speed benchmark: every figure is a
property of the runs, the same on every machine; the wall time is printed
for orientation only.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from conduct import with_safety_filter
from guidance_step import randomised_condition1

from musv.scenario import Scenario, parse_scenario
from musv.sim.runs import run_batch
from musv.sim.setup import batch_traits

ROOT = Path(__file__).resolve().parent.parent


def random_scenario(rng: np.random.Generator) -> Scenario:
    """One random mission: 2-8 vessels, 0-3 circles on the course, ANSB, kinematic."""
    n = int(rng.integers(2, 9))
    starts: list[np.ndarray] = []
    while len(starts) < n:
        p = rng.uniform(-25.0, 25.0, 2)
        if all(np.linalg.norm(p - q) >= 8.0 for q in starts):
            starts.append(p)
    positions = np.array(starts)
    target = np.array([rng.uniform(120.0, 200.0), rng.uniform(-60.0, 60.0)])
    table = {
        "scenario": {"name": "random"},
        "simulation": {"model": "kinematic", "dt_s": 1.0, "max_time_s": 3000.0},
        "mission": {"target_m": [float(target[0]), float(target[1])]},
        "formation": {"shape": "polygon", "size_m": float(rng.uniform(12.0, 25.0))},
        "guidance": {"method": "ansb", "collision_avoidance": {
            "inter_vessel_rule": "logical" if rng.random() < 0.7 else "symmetric"}},
        "vessel": [{"position_m": [float(x), float(y)]} for x, y in positions],
    }
    goals = parse_scenario(table).goals()
    clear = np.concatenate([positions, goals])
    obstacles: list[tuple[float, float, float, float]] = []
    for _ in range(int(rng.integers(0, 4))):
        for _ in range(50):
            s = rng.uniform(0.3, 0.8)
            centre = (1 - s) * positions.mean(axis=0) + s * target + rng.uniform(-15.0, 15.0, 2)
            radius, margin = float(rng.uniform(3.0, 15.0)), float(rng.uniform(0.5, 5.0))
            if (np.min(np.linalg.norm(clear - centre, axis=1)) > radius + margin + 8.0
                    and all(np.hypot(centre[0] - o[0], centre[1] - o[1]) > radius + o[2] + 8.0
                            for o in obstacles)):
                obstacles.append((float(centre[0]), float(centre[1]), radius, margin))
                break
    table["obstacles"] = [{"centre_m": [cx, cy], "radius_m": r, "influence_radius_m": m}
                          for cx, cy, r, m in obstacles]
    return parse_scenario(table)


def run_grouped(scenarios: list[Scenario]) -> dict[str, np.ndarray]:
    """Every scenario through :func:`run_batch`, in batches of what they must share (vessels, rule...)."""
    groups: dict[str, list[int]] = defaultdict(list)
    for k, s in enumerate(scenarios):
        groups[repr(batch_traits(s))].append(k)
    names = ("sailing_time_s", "min_inter_vessel_distance_m", "min_obstacle_clearance_m",
             "safety_filter_infeasible_steps")
    out = {name: np.full(len(scenarios), np.nan) for name in names}
    for members in groups.values():
        summary = run_batch([scenarios[k] for k in members])
        for name in names:
            values = getattr(summary, name)
            out[name][members] = np.nan if values is None else values
    return out


def report(label: str, scenarios: list[Scenario]) -> None:
    """One line each for the filter off and on."""
    filtered = [with_safety_filter(s, True) for s in scenarios]
    for setting, runs in (("filter off", scenarios), ("filter on ", filtered)):
        t0 = time.perf_counter()
        r = run_grouped(runs)
        wall = time.perf_counter() - t0
        sail, pair = r["sailing_time_s"], r["min_inter_vessel_distance_m"]
        clear = r["min_obstacle_clearance_m"]
        infeasible = r["safety_filter_infeasible_steps"]
        arrived = np.isfinite(sail)
        times = (f"median {np.nanmedian(sail):.0f} s (5-95 %: {np.nanpercentile(sail, 5):.0f}-"
                 f"{np.nanpercentile(sail, 95):.0f} s)") if arrived.any() else "none arrived"
        has_obstacle = np.isfinite(clear)
        obstacle = f"{np.nanmin(clear):.3f} m" if has_obstacle.any() else "-"
        # A pair that starts closer than 1 m cannot be kept 1 m apart: what a filter can
        # promise is no closer than min(1 m, where they started).
        start = np.array([start_separation(s) for s in runs])
        closer = pair < np.minimum(1.0, start) - 1e-6
        print(f"{label}, {setting}: {len(runs)} runs, {arrived.mean() * 100:.1f} % arrived, sailing time "
              f"{times}; two vessels within 1 m in {np.mean(pair < 1.0) * 100:.2f} % of runs "
              f"({int(np.sum(pair < 1.0))}, {int(np.sum(start < 1.0))} runs start so), closest "
              f"{np.nanmin(pair):.3f} m; closer than 1 m and than they started in {int(closer.sum())} runs"
              + (f" (closest {np.min(pair[closer]):.3f} m)" if closer.any() else "")
              + f"; closest to an obstacle {obstacle} ({int(np.sum(clear < 0.0))} runs inside one, "
              f"{int(np.sum(clear < -0.01))} by more than 1 cm); infeasible vessel-steps "
              f"{int(np.nansum(infeasible))} in {int(np.sum(infeasible > 0))} runs  [{wall:.0f} s wall]",
              flush=True)


def start_separation(scenario: Scenario) -> float:
    """[m] the closest two vessels' distance at the start (inf for one vessel)."""
    p = scenario.initial_positions()
    d = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1))
    return float(np.min(d + np.diag(np.full(len(p), np.inf))))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--condition1", type=int, default=10_000,
                        help="randomised condition-1 runs (0: skip)")
    parser.add_argument("--random", type=int, default=1000, help="random scenarios (0: skip)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.condition1:
        report("randomised condition 1", randomised_condition1(args.condition1, seed=args.seed))
    if args.random:
        rng = np.random.default_rng(args.seed)
        report("random scenarios", [random_scenario(rng) for _ in range(args.random)])


if __name__ == "__main__":
    main()
