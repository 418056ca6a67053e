"""Benchmark: the guidance engine against fleet size and batch size, and ORCA on the same fleets.

Prints:

* ns per vessel-step of one guidance step (target reaching, formation and
  collision avoidance active, random obstacles) for fleets of N vessels; the
  ORCA step of the ``pyrvo`` package (RVO2, an optional benchmark
  dependency: ``pip install pyrvo``) on the same fleet, once with the agents
  alone and once with the fleet's obstacles too, each with its ratio to
  musv's step, and the cores ORCA kept busy; and the peak memory of the
  process so far;
* µs per guidance step of one 5-vessel fleet, called from Python and inside
  the compiled run loop (paper condition 1, ANSB);
* ns per vessel-step of batches of 1000 and 10 000 five-vessel fleets;
* the wall time of randomised runs of paper condition 1 (ANSB, kinematic,
  to arrival).

Run: ``python benchmarks/guidance_step.py [--sizes 5 100 1000 10000 100000] [--runs 10000]
[--threads 1] [--orca-sides 16]``.
Not a test: numbers depend on the machine; docs/performance.md records them
with the machine they came from. The first call of each kernel compiles it
(or loads it from Numba's cache); every figure is taken after a warm-up, and
each per-step figure (musv and ORCA alike) is the best of five rounds.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numba
import numpy as np

from musv.engine import Batch, Memory, Workspace, plan
from musv.engine.batch import world
from musv.engine.plan import prepare_share
from musv.guidance import Guidance
from musv.scenario import FormationSpec, GuidanceSpec, ObstacleSpec, Scenario, VesselSpec, load_scenario
from musv.sim.runs import run_batch
from musv.tasks import TASK_TYPES

#: Each step timing is the best of this many rounds (the machine's other load only slows a round).
ROUNDS = 5
#: Sides of the polygon that stands for a circular obstacle in ORCA's step, by
#: default (its corners 2 % out of the circle; ``--orca-sides`` to try others).
ORCA_SIDES = 16
CONDITION1 = Path(__file__).resolve().parent.parent / "scenarios" / "paper" / "condition1.toml"


def random_fleet(n: int, seed: int = 0) -> tuple[Scenario, np.ndarray, np.ndarray, np.ndarray]:
    """N vessels spread over a square with 25 m per vessel, one obstacle per 50, a far target."""
    rng = np.random.default_rng(seed)
    side = 25.0 * np.sqrt(n)
    positions = rng.uniform(0.0, side, size=(n, 2))
    n_obs = max(1, n // 50)
    obstacles = tuple(ObstacleSpec(tuple(rng.uniform(0.0, side, 2)), 5.0, 1.0) for _ in range(n_obs))
    params = {kind: t.Params() for kind, t in TASK_TYPES.items()}
    scenario = Scenario(
        name=f"bench-{n}",
        vessels=tuple(VesselSpec(f"USV{i + 1}", tuple(p), 0.0, 1.5) for i, p in enumerate(positions)),
        target=(side + 500.0, side / 2),
        obstacles=obstacles,
        # A grid of slots 25 m apart, vessel k in slot k: an optimal assignment
        # of 100 000 slots is a study of its own, not the step's cost.
        formation=FormationSpec(shape="line_abreast", size=25.0, assignment="fixed"),
        guidance=GuidanceSpec(method="ansb", params=params),
    )
    return scenario, positions, rng.uniform(-np.pi, np.pi, n), rng.uniform(0.0, 1.5, n)


def best_of(step: Callable[[], object], repeat: int) -> float:
    """Seconds per call of ``step``: the best of :data:`ROUNDS` rounds of ``repeat`` calls
    (the machine's other load only slows a round)."""
    return best_of_each([step], [repeat])[0][0]


def best_of_each(steps: Sequence[Callable[[], object]],
                 repeats: Sequence[int]) -> tuple[list[float], list[float]]:
    """Seconds per call of each of ``steps`` (the best of :data:`ROUNDS` rounds of its
    ``repeats`` calls), and the cores each kept busy (CPU time over wall time).

    The steps take turns within every round, so that a spell of other load
    on the machine slows them alike and their ratio holds.
    """
    best, cpu, wall = [float("inf")] * len(steps), [0.0] * len(steps), [0.0] * len(steps)
    for _ in range(ROUNDS):
        for k, (step, repeat) in enumerate(zip(steps, repeats, strict=True)):
            c0, t0 = time.process_time(), time.perf_counter()
            for _ in range(repeat):
                step()
            c1, t1 = time.process_time(), time.perf_counter()
            best[k] = min(best[k], (t1 - t0) / repeat)
            cpu[k], wall[k] = cpu[k] + c1 - c0, wall[k] + t1 - t0
    return best, [c / w for c, w in zip(cpu, wall, strict=True)]


def time_grid(n: int, repeat: int) -> float:
    """Seconds to bin a random fleet of ``n`` on its grid and list its candidate obstacles
    (``musv.engine.plan.prepare_fleet``, one thread, part of every step of a large fleet)."""
    scenario, pos, head, spd = random_fleet(n)
    g = Guidance.from_scenario(scenario)
    batch = Batch.pack([g.tasks], g.v_max)
    ws = Workspace(batch)
    fleet = world(batch, pos[None], head[None], spd[None], batch.obstacles_at(0.0))
    memory_in, memory_out = ws.memories
    args = (0, 1, fleet, batch.stack, ws.grid, memory_in, memory_out, ws.output)
    prepare_share(*args)
    return best_of(lambda: prepare_share(*args), repeat)


def time_engine(n: int, repeat: int, part: str = "all") -> float:
    """Seconds per guidance step (no diagnostics) for a random fleet of ``n``
    (:func:`engine_step`)."""
    return best_of(engine_step(random_fleet(n), part), repeat)


Fleet = tuple[Scenario, np.ndarray, np.ndarray, np.ndarray]  # what random_fleet returns


def engine_step(fleet: Fleet, part: str = "all") -> Callable[[], None]:
    """One guidance step (no diagnostics) for ``fleet`` (:func:`random_fleet`), ready to time.

    ``part``: ``"all"``; ``"no obstacles"``; ``"no avoidance"`` (target reaching
    and formation only).
    """
    scenario, pos, head, spd = fleet
    if part != "all":
        scenario = replace(scenario, obstacles=())
    if part == "no avoidance":
        scenario = replace(scenario, guidance=replace(scenario.guidance,
                                                      priority=("target_reaching", "formation")))
    g = Guidance.from_scenario(scenario)
    batch = Batch.pack([g.tasks], g.v_max)
    memory = Memory.initial(batch, head[None])
    obstacles = batch.obstacles_at(0.0)
    workspace = Workspace(batch)
    pos, head, spd = pos[None], head[None], spd[None]
    memory = [plan(batch, pos, head, spd, 0.0, memory, obstacles=obstacles, workspace=workspace)[1]]

    def step() -> None:  # the call as a user's loop makes it
        _, memory[0] = plan(batch, pos, head, spd, 0.0, memory[0], obstacles=obstacles, workspace=workspace)

    return step


def orca_simulator(pyrvo: Any, scenario: Scenario, positions: np.ndarray, obstacles: bool,  # noqa: ANN401
                   sides: int = ORCA_SIDES, dt: float = 1.0) -> Any:
    """pyrvo's ORCA simulator with an agent at each of ``positions`` (N, 2) [m], each
    sailing toward ``scenario``'s target at 1.5 m/s; with ``obstacles``, each of its
    circles as the regular polygon of ``sides`` sides whose sides touch it (RVO2 takes
    polygons, counter-clockwise)."""
    # time step, neighbour distance, max neighbours, time horizons (vessels,
    # obstacles), radius (two vessels touch at the 5 m safe distance), max speed
    sim = pyrvo.RVOSimulator(dt, 15.0, 10, 5.0, 5.0, 2.5, 1.5)
    goal = np.asarray(scenario.target, dtype=float)
    for p in positions:
        sim.add_agent((float(p[0]), float(p[1])))
    for k, p in enumerate(positions):
        d = goal - p
        v = 1.5 * d / np.linalg.norm(d)
        sim.set_agent_pref_velocity(k, (float(v[0]), float(v[1])))
    if obstacles:
        angles = 2.0 * np.pi * np.arange(sides) / sides  # counter-clockwise, as RVO2 wants
        for o in scenario.obstacles:
            r = o.radius / np.cos(np.pi / sides)  # the polygon's sides touch the circle
            sim.add_obstacle([(float(o.centre[0] + r * np.cos(a)), float(o.centre[1] + r * np.sin(a)))
                              for a in angles])
        sim.process_obstacles()
    return sim


def orca_step(fleet: Fleet, obstacles: bool, sides: int = ORCA_SIDES) -> Callable[[], None] | None:
    """One ORCA step (pyrvo) for ``fleet`` (:func:`random_fleet`), ready to time, or
    None without pyrvo.

    ``obstacles``: also give ORCA the fleet's obstacles, each circle as the
    regular polygon of ``sides`` sides around it (RVO2 takes polygons).
    """
    try:
        import pyrvo
    except ImportError:
        return None
    scenario, pos, _, _ = fleet
    sim = orca_simulator(pyrvo, scenario, pos, obstacles, sides)
    sim.do_step()  # warm-up
    return sim.do_step


def time_batch(n_fleets: int, repeat: int) -> float:
    """Seconds per guidance step of ``n_fleets`` randomised condition-1 fleets at their start."""
    runs = randomised_condition1(n_fleets, seed=1)
    guidances = [Guidance.from_scenario(s) for s in runs]
    batch = Batch.pack([g.tasks for g in guidances], np.stack([g.v_max for g in guidances]))
    pos = np.stack([s.initial_positions() for s in runs])
    head, spd = np.zeros((n_fleets, 5)), np.zeros((n_fleets, 5))
    memory = Memory.initial(batch, head)
    obstacles = batch.obstacles_at(0.0)
    workspace = Workspace(batch)
    memory = [plan(batch, pos, head, spd, 0.0, memory, obstacles=obstacles, workspace=workspace)[1]]

    def step() -> None:
        _, memory[0] = plan(batch, pos, head, spd, 0.0, memory[0], obstacles=obstacles, workspace=workspace)

    return best_of(step, repeat)


def randomised_condition1(n_runs: int, seed: int = 0) -> list[Scenario]:
    """Paper condition 1 (ANSB) with every start position moved by up to 5 m and the
    obstacle by up to 10 m per axis, uniformly at random."""
    base = load_scenario(CONDITION1)
    rng = np.random.default_rng(seed)
    shift_v = rng.uniform(-5.0, 5.0, (n_runs, len(base.vessels), 2))
    shift_o = rng.uniform(-10.0, 10.0, (n_runs, len(base.obstacles), 2))
    out = []
    for r in range(n_runs):
        vessels = tuple(replace(v, position=(v.position[0] + shift_v[r, i, 0],
                                             v.position[1] + shift_v[r, i, 1]))
                        for i, v in enumerate(base.vessels))
        obstacles = tuple(replace(o, centre=(o.centre[0] + shift_o[r, k, 0],
                                             o.centre[1] + shift_o[r, k, 1]))
                          for k, o in enumerate(base.obstacles))
        out.append(replace(base, vessels=vessels, obstacles=obstacles))
    return out


def peak_memory_mb() -> float:
    """Peak resident memory of this process so far [MB] (Linux ru_maxrss is in kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[5, 100, 1000, 10_000, 100_000])
    parser.add_argument("--batches", type=int, nargs="+", default=[1000, 10_000])
    parser.add_argument("--runs", type=int, default=10_000,
                        help="randomised condition-1 runs to arrival (0: skip)")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--breakdown", type=int, default=10_000, metavar="N",
                        help="also time a fleet of N with parts of the law switched off (0: skip)")
    parser.add_argument("--orca-sides", type=int, default=ORCA_SIDES, metavar="K",
                        help="sides of the polygon ORCA gets for each circular obstacle")
    parser.add_argument("--threads", type=int, default=0,
                        help="threads for the compiled engine (0: Numba's default, every core)")
    args = parser.parse_args()
    if args.threads:
        numba.set_num_threads(args.threads)
    print(f"musv engine benchmark: {os.cpu_count()} CPUs, Numba {numba.__version__} "
          f"({numba.get_num_threads()} threads), NumPy {np.__version__}, Python "
          f"{sys.version.split()[0]}", flush=True)

    single = time_engine(5, 20_000)
    base = load_scenario(CONDITION1)
    run_batch([base])  # warm-up
    t0 = time.perf_counter()
    alone = run_batch([base] * 50, parallel=False)
    in_loop = (time.perf_counter() - t0) / alone.steps.sum()
    print(f"one 5-vessel fleet: {single * 1e6:.1f} us per guidance step called from Python, "
          f"{in_loop * 1e6:.2f} us per step in the compiled run loop (condition 1, ANSB)", flush=True)

    print("ORCA: pyrvo's step on the same fleet, agents only and with the fleet's obstacles "
          f"({args.orca_sides}-gons), ns per vessel-step; 'ORCA/musv' is ORCA's time over musv's "
          "(whose step always has the obstacles)", flush=True)
    print(f"{'N':>8} {'musv ns/vessel-step':>20} {'ORCA, agents':>13} {'ORCA/musv':>10} "
          f"{'ORCA, + obstacles':>18} {'ORCA/musv':>10} {'ORCA cores':>11} {'peak MB':>9}", flush=True)
    for n in args.sizes:
        repeat = max(3, min(args.repeat * 200, 2_000_000 // n))
        fleet = random_fleet(n)
        orca = [orca_step(fleet, with_obstacles, args.orca_sides) for with_obstacles in (False, True)]
        steps = [engine_step(fleet)] + [s for s in orca if s is not None]
        # musv and ORCA take turns (best_of_each), so that load on the machine slows both
        times, cores = best_of_each(steps, [repeat] + [max(1, repeat // 5)] * (len(steps) - 1))
        t_musv = times[0]
        row = f"{n:8d} {t_musv / n * 1e9:20.1f}"
        if len(steps) == 1:
            row += f" {'(no pyrvo)':>13} {'':>10} {'(no pyrvo)':>18} {'':>10} {'':>11}"
        else:
            row += (f" {times[1] / n * 1e9:13.0f} {times[1] / t_musv:10.1f}"
                    f" {times[2] / n * 1e9:18.0f} {times[2] / t_musv:10.1f} {max(cores[1:]):11.2f}")
        print(f"{row} {peak_memory_mb():9.0f}", flush=True)

    if args.breakdown:
        n = args.breakdown
        repeat = max(3, min(args.repeat * 200, 2_000_000 // n))
        parts = {part: time_engine(n, repeat, part) / n * 1e9
                 for part in ("no avoidance", "no obstacles", "all")}
        grid = time_grid(n, repeat) / n * 1e9
        print(f"N = {n}, ns per vessel-step: target reaching and formation only "
              f"{parts['no avoidance']:.1f}; with vessel avoidance {parts['no obstacles']:.1f}; "
              f"with the obstacles too {parts['all']:.1f}, of which the grid (one thread) "
              f"{grid:.1f}", flush=True)

    for n_fleets in args.batches:
        t = time_batch(n_fleets, max(3, 20_000 // n_fleets))
        print(f"batch of {n_fleets} five-vessel fleets: {t * 1e3:.2f} ms per step, "
              f"{t / (5 * n_fleets) * 1e9:.1f} ns per vessel-step", flush=True)

    if args.runs:
        run_batch(randomised_condition1(4))  # warm-up: the parallel driver compiles or loads
        t0 = time.perf_counter()
        runs = randomised_condition1(args.runs)
        t1 = time.perf_counter()
        summary = run_batch(runs)
        t2 = time.perf_counter()
        ok = summary.arrived
        print(f"{args.runs} randomised runs of condition 1 (ANSB, kinematic, to arrival): "
              f"{t2 - t1:.1f} s to run ({t1 - t0:.1f} s to build the scenarios), "
              f"{summary.steps.sum() / (t2 - t1) / 1e6:.2f} M fleet-steps/s; "
              f"{ok.mean() * 100:.1f} % arrived, sailing time median "
              f"{np.nanmedian(summary.sailing_time_s):.0f} s "
              f"(5-95 %: {np.nanpercentile(summary.sailing_time_s, 5):.0f}-"
              f"{np.nanpercentile(summary.sailing_time_s, 95):.0f} s), two vessels within 1 m in "
              f"{np.mean(summary.min_inter_vessel_distance_m < 1.0) * 100:.1f} % of runs (closest "
              f"{np.nanmin(summary.min_inter_vessel_distance_m):.2f} m), closest to the obstacle "
              f"{np.nanmin(summary.min_obstacle_clearance_m):.2f} m; peak memory "
              f"{peak_memory_mb():.0f} MB", flush=True)


if __name__ == "__main__":
    main()
