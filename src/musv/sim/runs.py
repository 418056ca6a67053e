"""Many runs to arrival in one call, stepped in compiled code: the engine of Monte-Carlo studies.

:func:`run_batch` runs B scenarios that share what
:func:`musv.sim.setup.batch_traits` lists (usually perturbations of one base
scenario) through the closed loop of :func:`musv.simulate.simulate`, the
same compiled :func:`musv.sim.loop.run_fleet`, in parallel over the fleets.
Nothing is logged but each run's summary, summed as the steps go:

* sailing time (the last vessel within the arrival tolerance of its goal) and
  each vessel's arrival time;
* the largest planned speed, and how often a plan exceeded ``v_max``;
* the closest approach of two vessels (and when) and to any obstacle's
  boundary (at the samples and, as in :mod:`musv.metrics`, on the straight
  segments between them for vessel pairs and fixed circles);
* the RMS formation error (distance to ``c + delta_f,d``, eq. 17) and the
  largest at the end.

One loop: a run gives the same trajectory alone, in a batch of thousands or
through :func:`musv.simulate.simulate`, and the summary the metrics
:mod:`musv.metrics` computes from that run's log (tests/test_sim_runs.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from musv.engine.threads import in_threads, thread_count
from musv.geometry import FloatArray
from musv.scenario.schema import Scenario
from musv.sim.loop import (
    CLEARANCE,
    CLOSEST_PAIR,
    CLOSEST_PAIR_TIME,
    EXCEEDED,
    FINAL_FORMATION,
    FORMATION_SUM,
    INFEASIBLE,
    LEFT_OUT,
    PEAK_SPEED,
    SAILING,
    SAMPLES,
    VIOLATIONS,
    run_share,
)
from musv.sim.setup import batch_traits, prepare


@dataclass(frozen=True)
class RunSummary:
    """One row per run (B runs of N vessels). Times [s], distances [m], speeds [m/s].

    Attributes:
        sailing_time_s: (B,) when the last vessel arrived; NaN if not by ``max_time``.
        arrival_time_s: (B, N) each vessel's first time at its goal (NaN: never).
        steps: (B,) samples taken (the last one is the arrival).
        max_expected_speed_mps: (B,) largest expected (planned) speed of any vessel, as in ``metrics.json``.
        bound_exceeded: (B,) whether any plan exceeded its ``v_max`` (by
            ``musv.metrics.SPEED_TOL``); speed_bound_violations: (B,) in how
            many (sample, vessel) pairs.
        min_inter_vessel_distance_m: (B,) closest approach of two vessels (NaN for one vessel),
            at the samples and between them; min_inter_vessel_time_s: (B,) when.
        min_obstacle_clearance_m: (B,) closest approach to an obstacle's boundary (NaN: none).
        formation_rms_error_m: (B,) RMS over samples and vessels of the formation error;
            final_formation_error_m: (B,) the largest at the last sample.
        left_out: (B,) vessel-avoidance instances left out for want of slots (0 for small fleets).
        safety_filter_infeasible_steps: (B,) vessel-steps sailed on a plan the
            safety filter found no safe velocity for (the safest one; 0 with it off).
    """

    sailing_time_s: FloatArray
    arrival_time_s: FloatArray
    steps: np.ndarray
    max_expected_speed_mps: FloatArray
    bound_exceeded: np.ndarray
    speed_bound_violations: np.ndarray
    min_inter_vessel_distance_m: FloatArray
    min_inter_vessel_time_s: FloatArray
    min_obstacle_clearance_m: FloatArray
    formation_rms_error_m: FloatArray
    final_formation_error_m: FloatArray
    left_out: np.ndarray
    safety_filter_infeasible_steps: np.ndarray | None = None

    @property
    def arrived(self) -> np.ndarray:
        """(B,) whether every vessel of the run reached its goal."""
        return np.isfinite(self.sailing_time_s)


def batch_problems(scenario: Scenario) -> list[str]:
    """What keeps ``scenario`` from :func:`run_batch` at all (empty: nothing)."""
    problems = []
    if scenario.n_legs != 1:
        problems.append("mission waypoints (one leg only: each leg is a stack of its own)")
    f = scenario.guidance.safety_filter
    if f.enabled and f.kind != "musv":
        problems.append(f'the comparison filter method = "{f.kind}" (it runs in Python: musv.sim.baseline)')
    return problems


def group_batches(scenarios: Sequence[Scenario]) -> tuple[list[list[int]], list[int]]:
    """``scenarios`` sorted for :func:`run_batch`.

    Returns groups (indices, in order) that can run as one batch each, and
    the scenarios it cannot run at all.
    """
    groups: dict[tuple, list[int]] = {}
    refused = []
    for k, scenario in enumerate(scenarios):
        if batch_problems(scenario):
            refused.append(k)
        else:
            groups.setdefault(tuple(batch_traits(scenario).values()), []).append(k)
    return list(groups.values()), refused


def _check(scenario: Scenario, first_traits: dict[str, tuple]) -> None:
    problems = batch_problems(scenario)
    mine = batch_traits(scenario)
    problems += [f"{name} unlike the first scenario's" for name in mine if mine[name] != first_traits[name]]
    if problems:
        raise ValueError(f"scenario {scenario.name!r} cannot run in a batch: " + "; ".join(problems))


def run_batch(scenarios: Sequence[Scenario], *, parallel: bool = True) -> RunSummary:
    """Run every scenario to arrival (or ``max_time``); one summary row each.

    The scenarios must share what :func:`musv.sim.setup.batch_traits` lists
    and be free of :func:`batch_problems`; they may differ in start positions,
    goals, obstacle placement and motion, currents, vessel parameters, gains
    and safe distances.

    Args:
        scenarios: B scenarios.
        parallel: run the fleets on every core (else on one thread; the
            results are the same).
    """
    scenarios = list(scenarios)
    if not scenarios:
        raise ValueError("no scenarios to run")
    first_traits = batch_traits(scenarios[0])
    for s in scenarios:
        _check(s, first_traits)
    loop = prepare(scenarios)
    b = len(scenarios)
    threads = min(b, thread_count()) if parallel else 1
    in_threads(threads, run_share, loop.course.max_steps + 1, loop.planner, loop.vessels, loop.course,
               loop.sailing, loop.summary, loop.record(0, 0))
    return summarise(loop.summary.arrival, loop.summary.floats, loop.summary.ints,
                     n_obstacles=loop.planner.world.shapes.shape[0])


def summarise(arrival: np.ndarray, floats: np.ndarray, ints: np.ndarray, *, n_obstacles: int) -> RunSummary:
    """The :class:`RunSummary` of the loop's sums (:class:`musv.sim.loop.Summary`)."""
    n = arrival.shape[1]
    samples = ints[:, SAMPLES]
    pair = floats[:, CLOSEST_PAIR] if n > 1 else np.full(len(samples), math.nan)
    pair_time = floats[:, CLOSEST_PAIR_TIME] if n > 1 else np.full(len(samples), math.nan)
    clearance = floats[:, CLEARANCE] if n_obstacles > 0 else np.full(len(samples), math.nan)
    return RunSummary(sailing_time_s=floats[:, SAILING].copy(), arrival_time_s=arrival.copy(),
                      steps=samples.copy(), max_expected_speed_mps=floats[:, PEAK_SPEED].copy(),
                      bound_exceeded=ints[:, EXCEEDED] != 0,
                      speed_bound_violations=ints[:, VIOLATIONS].copy(),
                      min_inter_vessel_distance_m=pair.copy(), min_inter_vessel_time_s=pair_time.copy(),
                      min_obstacle_clearance_m=clearance.copy(),
                      formation_rms_error_m=np.sqrt(floats[:, FORMATION_SUM] / (samples * n)),
                      final_formation_error_m=np.sqrt(floats[:, FINAL_FORMATION]),
                      left_out=ints[:, LEFT_OUT].copy(),
                      safety_filter_infeasible_steps=ints[:, INFEASIBLE].copy())
