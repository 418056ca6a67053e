"""Benchmark: the two phases of a batch's step, on one thread and on two.

A batch of B fleets is planned in two phases (``musv.engine.batch.plan``):
each fleet's preparation (its grid, or none for a small fleet, and each
behaviour's ``prepare``), then the vessels in chunks. This prints the time of
each phase for a batch of randomised condition-1 fleets (five vessels each),
through the compiled entries a ``Workspace`` uses and its thread team, on one
thread and on two, and the time of one thread's share alone: what
docs/performance.md quotes about threads slowing each other.

Run: ``python benchmarks/batch_phases.py [--fleets 1000] [--repeat 300]``. Not a
test: numbers depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import functools
import time
from collections.abc import Callable

import numpy as np
from guidance_step import randomised_condition1

from musv.engine import Batch, Memory, Workspace
from musv.engine.batch import world
from musv.engine.plan import plan_share, prepare_share, prepare_small_share
from musv.guidance import Guidance


def per_call_us(call: Callable[[], object], repeat: int) -> float:
    """Microseconds per call, after one call to warm up."""
    call()
    t0 = time.perf_counter()
    for _ in range(repeat):
        call()
    return (time.perf_counter() - t0) / repeat * 1e6


def main() -> None:
    """Print each phase's time on one thread and on two."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fleets", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=300)
    args = parser.parse_args()
    runs = randomised_condition1(args.fleets, seed=1)
    guidances = [Guidance.from_scenario(s) for s in runs]
    batch = Batch.pack([g.tasks for g in guidances], np.stack([g.v_max for g in guidances]))
    n = batch.n_vessels
    pos = np.stack([s.initial_positions() for s in runs])
    head, spd = np.zeros((args.fleets, n)), np.zeros((args.fleets, n))
    memory = Memory.initial(batch, head)
    ws = Workspace(batch)
    w = world(batch, pos, head, spd, batch.obstacles_at(0.0))
    new, out, diag = ws.next_memory(memory), ws.output, ws.no_diagnostics
    prepare = prepare_share if ws.grid.start.shape[1] > 2 else prepare_small_share
    print(f"{args.fleets} fleets of {n} vessels, {prepare.__name__} then plan_share, the mean of "
          f"{args.repeat} calls each")
    for threads in (1, 2):
        team = ws.team(threads)
        first = (0, threads, w, batch.stack, ws.grid)
        prep = ws.entry(prepare, memory, *first)
        second = (0, threads, 8 * threads, w, batch.stack, ws.grid, memory, new, out, diag)
        plan = ws.entry(plan_share, memory, *second)
        t_prep = per_call_us(functools.partial(team.run, prep, *first[2:]), args.repeat)
        t_plan = per_call_us(functools.partial(team.run, plan, *second[2:]), args.repeat)
        t_share = per_call_us(functools.partial(plan, 0, threads, *second[2:]), args.repeat)
        print(f"{threads} thread(s): prepare {t_prep:.1f} us, plan {t_plan:.1f} us "
              f"(one thread's share alone {t_share:.1f} us)", flush=True)


if __name__ == "__main__":
    main()
