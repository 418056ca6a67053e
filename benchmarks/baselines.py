"""Study: musv's safety filter against the comparison methods, ORCA (pyrvo) and the CBF-QP (Clarabel).

The same runs are sailed with ``[guidance.safety_filter]`` off, on with
musv's compiled filter (``method = "musv"``), and on with each comparison
method (``"pyrvo"``: RVO2's ORCA; ``"cbf-qp"``: the barrier certificate of
Wang, Ames and Egerstedt), every one through :func:`musv.simulate.simulate`,
the path of ``musv run`` (the comparison methods run its Python loop,
:mod:`musv.sim.baseline`):

* **Randomised condition 1**: the paper's condition 1 (ANSB, kinematic), every
  start moved by up to 5 m and the obstacle by up to 10 m per axis (the runs
  of ``benchmarks/guidance_step.py --runs``);
* **Random scenarios**: those of ``benchmarks/separation.py`` (2-8 vessels,
  0-3 fixed circles on the course, ANSB, kinematic).

For each set and filter it prints the runs that arrived, the median sailing
time and formation RMS error, the runs in which two vessels came closer than
the separation less 1 cm and than they started, and closer than 1 m, the
closest approach of any two and to an obstacle's boundary, the vessel-steps
on an infeasible program, and the wall time per run and per vessel-step
(one thread, this machine: its CPU flags print first).

Run: ``python benchmarks/baselines.py [--condition1 N] [--random N] [--seed S]``
(defaults 200 and 200; about 6 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from guidance_step import randomised_condition1
from separation import random_scenario, start_separation
from user_paths import machine_lines

from musv.metrics import compute_metrics
from musv.scenario import Scenario
from musv.simulate import simulate

FILTERS = ("off", "musv", "pyrvo", "cbf-qp")


def report(label: str, scenarios: list[Scenario]) -> None:
    """A line per filter over ``scenarios``."""
    for kind in FILTERS:
        rows = []
        wall = steps = 0.0
        for s in scenarios:
            run = s.with_safety_filter(kind)
            t0 = time.perf_counter()
            log = simulate(run)
            wall += time.perf_counter() - t0
            steps += log.n_steps * s.n_vessels
            m = compute_metrics(log)
            rows.append((m.sailing_time_s, m.formation_rms_error_m, m.min_inter_vessel_distance_m,
                         m.min_obstacle_clearance_m, m.safety_filter_infeasible_steps or 0,
                         start_separation(s), s.guidance.safety_filter.separation))
        sail, rms, pair, clear, bad, start, sep = (np.array(c, dtype=float) for c in zip(*rows, strict=True))
        arrived = np.isfinite(sail)
        below = pair < np.minimum(sep - 0.01, start - 1e-6)
        one = pair < np.minimum(1.0, start - 1e-6)
        obstacle = f"{np.nanmin(clear):.3f} m" if np.isfinite(clear).any() else "-"
        print(f"{label}, {kind:>6}: {len(scenarios)} runs, {int(arrived.sum())} arrived, sailing time median "
              f"{np.nanmedian(sail):.0f} s, formation RMS median {np.nanmedian(rms):.1f} m; closer than the "
              f"separation less 1 cm (and than at the start) in {int(below.sum())} runs, than 1 m in "
              f"{int(one.sum())}; closest pair {np.nanmin(pair):.3f} m, to an obstacle {obstacle} "
              f"({int(np.sum(clear < 0.0))} runs inside); infeasible vessel-steps {int(bad.sum())}; "
              f"{wall / len(scenarios) * 1e3:.1f} ms a run, {wall / steps * 1e6:.2f} us a vessel-step",
              flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--condition1", type=int, default=200, help="randomised condition-1 runs (0: skip)")
    parser.add_argument("--random", type=int, default=200, help="random scenarios (0: skip)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    for line in machine_lines():
        print(line)
    # Warm-up: compile the engine and the loop before any run is timed.
    for kind in FILTERS:
        simulate(randomised_condition1(1, seed=99)[0].with_safety_filter(kind))
    if args.condition1:
        report("randomised condition 1", randomised_condition1(args.condition1, seed=args.seed))
    if args.random:
        rng = np.random.default_rng(args.seed)
        report("random scenarios", [random_scenario(rng) for _ in range(args.random)])


if __name__ == "__main__":
    main()
