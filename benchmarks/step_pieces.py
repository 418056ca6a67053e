"""Benchmark: where one ``Guidance.step`` call's time goes, piece by piece.

On one mid-mission state of the paper's condition 1 (ANSB; the fleet 30 m
along x and 5 m along y from its start, sailing at 1 m/s, at t = 10 s, after
100 steps from the initial memory), each piece is called in a loop of
``--calls`` calls, the best of ``--rounds`` rounds, in µs per call:

1. ``FleetState(positions, headings, speeds, time)``, as a user's loop builds it;
2. ``Guidance.step(fleet, memory)``;
3. the same and the plan's ``heading`` and ``speed`` read (what an autopilot is sent);
4. the planner's call (``musv.engine.step.FleetPlanner``: the compiled entry
   and the two copies of the packed plan and memory);
5. the compiled entry alone (``plan_step``, on the planner's state).

Pieces 4 and 5 reach into the guidance's private planner: they are for
reading where the time goes, not an interface. ``benchmarks/user_paths.py
--only step`` times the user's whole loop against its target.

Run: ``python benchmarks/step_pieces.py [--calls 20000] [--rounds 7]``.
Not a test: the numbers depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import timeit
from collections.abc import Callable
from pathlib import Path

import numpy as np
from user_paths import machine_lines

from musv.fleet import FleetState
from musv.guidance import Guidance
from musv.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def best_us(call: Callable[[], object], calls: int, rounds: int) -> float:
    """µs per call of ``call``, the best of ``rounds`` rounds of ``calls`` calls."""
    return min(timeit.repeat(call, number=calls, repeat=rounds)) / calls * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20_000)
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()
    for line in machine_lines():
        print(line)
    scenario = load_scenario(ROOT / "scenarios" / "paper" / "condition1.toml")
    g = Guidance.from_scenario(scenario)
    n = scenario.n_vessels
    start = scenario.initial_positions()
    memory = g.initial_memory(FleetState(start, np.zeros(n), np.zeros(n)))
    positions, headings, speeds = start + np.array([30.0, 5.0]), np.zeros(n), np.ones(n)
    fleet = FleetState(positions, headings, speeds, 10.0)
    for _ in range(100):
        _, memory = g.step(fleet, memory)
    planner = g._planners[0]  # noqa: SLF001 - the pieces inside the call
    arrays = (fleet.positions, fleet.headings, fleet.speeds, float(fleet.time), memory._packed)  # noqa: SLF001

    def with_reads() -> object:
        plan, _ = g.step(fleet, memory)
        return plan.heading, plan.speed

    pieces: list[tuple[str, Callable[[], object]]] = [
        ("FleetState(...)", lambda: FleetState(positions, headings, speeds, 10.0)),
        ("Guidance.step(fleet, memory)", lambda: g.step(fleet, memory)),
        ("Guidance.step, then plan.heading and plan.speed read", with_reads),
        ("the planner's call (compiled entry, two copies)", lambda: planner(*arrays)),
        ("the compiled entry alone", lambda: planner._entry(planner._state, *arrays)),  # noqa: SLF001
    ]
    print(f"one state of condition 1 (ANSB, {n} vessels), {args.calls} calls a round, best of {args.rounds}:")
    for label, call in pieces:
        print(f"  {label:55s} {best_us(call, args.calls, args.rounds):6.2f} us per call")


if __name__ == "__main__":
    main()
