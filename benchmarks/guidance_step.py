"""Benchmark: cost of one guidance step against fleet size, and ORCA on the same fleets.

Prints, for each fleet size N: nanoseconds per vessel-step of musv's guidance
step (target reaching, formation and collision avoidance active, random
obstacles), the same for the ORCA step of the ``pyrvo`` package (RVO2) when it
is installed, their ratio, and the peak memory of the process. Also prints the
microseconds per step of one 5-vessel fleet (the paper's).

Run: ``python benchmarks/guidance_step.py [--sizes 5 100 1000] [--repeat 5]``.
Not a test: numbers depend on the machine; docs/performance.md records them
with the machine they came from.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from musv.fleet import FleetState
from musv.guidance import Guidance
from musv.scenario import GuidanceSpec, ObstacleSpec, Scenario, VesselSpec
from musv.tasks import TASK_TYPES


def random_fleet(n: int, seed: int = 0) -> tuple[Scenario, FleetState]:
    """N vessels spread over a square with 25 m per vessel, a few obstacles, a far target."""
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
        guidance=GuidanceSpec(method="ansb", params=params),
    )
    fleet = FleetState(positions, rng.uniform(-np.pi, np.pi, n), rng.uniform(0.0, 1.5, n))
    return scenario, fleet


def time_musv(n: int, repeat: int) -> float:
    """Seconds per guidance step for a fleet of ``n``."""
    scenario, fleet = random_fleet(n)
    guidance = Guidance.from_scenario(scenario)
    memory = guidance.initial_memory(fleet)
    _, memory = guidance.step(fleet, memory)  # warm-up
    t0 = time.perf_counter()
    for _ in range(repeat):
        _, memory = guidance.step(fleet, memory)
    return (time.perf_counter() - t0) / repeat


def time_orca(n: int, repeat: int) -> float | None:
    """Seconds per ORCA step (pyrvo) for the same fleet, or None without pyrvo."""
    try:
        import pyrvo
    except ImportError:
        return None
    scenario, fleet = random_fleet(n)
    # time step, neighbour distance, max neighbours, time horizons, radius, max speed
    sim = pyrvo.RVOSimulator(1.0, 15.0, 10, 5.0, 5.0, 2.5, 1.5)
    goal = np.asarray(scenario.target)
    for p in fleet.positions:
        sim.add_agent((float(p[0]), float(p[1])))
    for k, p in enumerate(fleet.positions):
        d = goal - p
        v = 1.5 * d / np.linalg.norm(d)
        sim.set_agent_pref_velocity(k, (float(v[0]), float(v[1])))
    sim.do_step()  # warm-up
    t0 = time.perf_counter()
    for _ in range(repeat):
        sim.do_step()
    return (time.perf_counter() - t0) / repeat


def peak_memory_mb() -> float:
    """Peak resident memory of this process so far [MB] (Linux ru_maxrss is in kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[5, 100, 1000])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    single = time_musv(5, 2000)
    print(f"one 5-vessel fleet: {single * 1e6:.1f} us per guidance step")
    print(f"{'N':>8} {'musv ns/vessel-step':>20} {'ORCA ns/vessel-step':>20} {'musv/ORCA':>10} "
          f"{'peak MB':>9}")
    for n in args.sizes:
        repeat = max(1, min(args.repeat * 100, 20000 // n))
        t_musv = time_musv(n, repeat)
        t_orca = time_orca(n, repeat)
        orca = f"{t_orca / n * 1e9:20.0f}" if t_orca is not None else f"{'(no pyrvo)':>20}"
        ratio = f"{t_musv / t_orca:10.1f}" if t_orca else f"{'':>10}"
        print(f"{n:8d} {t_musv / n * 1e9:20.0f} {orca} {ratio} {peak_memory_mb():9.0f}")


if __name__ == "__main__":
    main()
