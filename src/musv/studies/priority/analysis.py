"""Whole-run priority analysis: every order simulated, scored and ranked.

The paper argues the order "target reaching above cooperative formation" from
vector graphs (II.B, Figs. 2-3) at one instant. Over a mission what matters is
whether the fleet stays safe, arrives, and how fast and how well in formation;
this module measures exactly that for every order of a scenario's behaviours
(:mod:`musv.studies.priority.orders`) and for the weighted-sum baseline of
weight-based helms (``guidance.projection = "weighted"``, no null-space
projection).

Each run is a pure function of its scenario, so the runs go side by side in a
process pool. The ranking rule, the thresholds and why they were chosen are in
``docs/priority.md``; in short, lexicographic:

1. *safe* first: no vessel inside an obstacle's disc and no two vessels closer
   than ``min_separation_m``;
2. then *arrived* (every vessel at its goal before the time limit);
3. then *within the speed bound* (no planned speed above ``v_max``: a plan the
   vessel cannot sail makes its sailing time fictitious);
4. then the lowest *score*, the formation-weighted sailing time
   ``T_sail + w * IAE_f / R`` [s] (``R`` the formation radius);
5. ties: the enumeration order (the scenario's own order first).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace

import numpy as np

from musv.geometry import FloatArray
from musv.log import SimLog
from musv.metrics import compute_metrics, formation_errors
from musv.scenario import Scenario
from musv.simulate import simulate
from musv.studies.priority.orders import (
    DEFAULT_PIN,
    Candidate,
    PriorityError,
    candidates,
    validate_behaviours,
)
from musv.studies.priority.vector_graph import InstantFusion, instantaneous
from musv.tasks import TASK_TYPES

#: Form-up tolerance as a fraction of the formation radius (10 %).
FORM_UP_FRACTION = 0.1
#: Minimum separation between vessels as a fraction of the inter-vessel safe distance.
SEPARATION_FRACTION = 0.5

Report = Callable[[str], None]


@dataclass(frozen=True)
class Settings:
    """Thresholds and weights of the scoring and the ranking.

    Attributes:
        min_separation_m: [m] two vessels closer than this is a collision (unsafe).
        form_up_tolerance_m: [m] the formation is "formed up" while every
            vessel is within this distance of its desired formation point.
        formation_radius_m: [m] ``R``, the largest slot distance from the
            formation centre (1 m for a formation without extent); the unit
            of formation error in the score.
        formation_weight: ``w``, seconds of score per second spent on
            average one formation radius off the slots.
        max_time_s: [s] time limit of every run (the scenario's unless overridden).
    """

    min_separation_m: float
    form_up_tolerance_m: float
    formation_radius_m: float
    formation_weight: float
    max_time_s: float

    @classmethod
    def for_scenario(cls, scenario: Scenario, *, min_separation_m: float | None = None,
                     form_up_tolerance_m: float | None = None, formation_weight: float = 1.0,
                     max_time_s: float | None = None) -> Settings:
        """The defaults for ``scenario``, each overridable (``docs/priority.md``).

        * ``min_separation_m``: half the inter-vessel safe distance ``d`` of
          collision avoidance (avoidance acts from ``d``; losing more than half
          of that margin is a failure of the behaviour, not a close pass).
        * ``form_up_tolerance_m``: 10 % of the formation radius, but not below
          the arrival tolerance: a fleet whose every vessel is within the
          tolerance of its goal can still be twice that off its slots.
        * ``formation_weight``: 1.
        * ``max_time_s``: the scenario's ``simulation.max_time_s``.

        Raises:
            PriorityError: a given value is not positive (or negative weight).
        """
        radius = float(np.max(np.hypot(*scenario.slot_offsets().T), initial=0.0))
        if min_separation_m is None:
            params = scenario.guidance.params.get("collision_avoidance") or \
                TASK_TYPES["collision_avoidance"].Params()
            min_separation_m = SEPARATION_FRACTION * float(params.vessel_safe_distance_m)
        if form_up_tolerance_m is None:
            form_up_tolerance_m = max(FORM_UP_FRACTION * radius, scenario.simulation.arrival_tolerance)
        if max_time_s is None:
            max_time_s = scenario.simulation.max_time
        for name, value in (("--min-separation", min_separation_m),
                            ("--form-tolerance", form_up_tolerance_m), ("--max-time", max_time_s)):
            if not (math.isfinite(value) and value > 0.0):
                raise PriorityError(f"{name}: expected a positive number, got {value!r}")
        if not (math.isfinite(formation_weight) and formation_weight >= 0.0):
            raise PriorityError(f"--formation-weight: expected a number >= 0, got {formation_weight!r}")
        return cls(min_separation_m=float(min_separation_m),
                   form_up_tolerance_m=float(form_up_tolerance_m),
                   formation_radius_m=radius if radius > 0.0 else 1.0,
                   formation_weight=float(formation_weight), max_time_s=float(max_time_s))


@dataclass(frozen=True)
class RunScore:
    """What one whole run of a candidate achieved. Times [s], distances [m]; NaN where undefined.

    Attributes:
        candidate: the order (or baseline) simulated.
        arrived: every vessel reached its goal before the time limit.
        end_time_s: time of the last sample.
        sailing_time_s: time at which the last vessel reached its goal.
        time_to_form_up_s: first time after which the largest formation error
            stays below the form-up tolerance until the end of the run.
        formation_iae_m_s: [m s] integral over the run of the fleet-mean
            formation error (distance to the desired formation point, eq. 17).
        min_inter_vessel_distance_m: closest approach of two vessels;
            ``closest_pair`` their 1-based numbers.
        min_obstacle_clearance_m: closest approach to an obstacle's disc
            (negative inside); ``closest_obstacle`` its 1-based number.
        speed_bound_violations: samples where a planned speed exceeds ``v_max``.
        max_expected_speed_mps: [m/s] the largest expected (planned) speed, as in ``metrics.json``.
    """

    candidate: Candidate
    arrived: bool
    end_time_s: float
    sailing_time_s: float
    time_to_form_up_s: float
    formation_iae_m_s: float
    min_inter_vessel_distance_m: float
    closest_pair: tuple[int, ...]
    min_obstacle_clearance_m: float
    closest_obstacle: int
    speed_bound_violations: int
    max_expected_speed_mps: float


def time_to_form_up(time_s: FloatArray, errors: FloatArray, tolerance: float) -> float:
    """First time after which every vessel stays within ``tolerance`` of its formation point.

    Args:
        time_s: (T,) [s] sample times.
        errors: (T, N) [m] formation errors (:func:`musv.metrics.formation_errors`).
        tolerance: [m].

    Returns:
        [s] the time of the first sample of the final stretch with
        ``max_i e_i < tolerance``; NaN if the run ends outside it.
    """
    below = np.max(errors, axis=1) < tolerance
    if below.size == 0 or not below[-1]:
        return math.nan
    outside = np.flatnonzero(~below)
    return float(time_s[0 if outside.size == 0 else outside[-1] + 1])


def formation_iae(errors: FloatArray, dt: float) -> float:
    """[m s] integral of the fleet-mean formation error, each sample held over its step.

    Sample ``k`` of a log is the state the plan of step ``k`` starts from
    (:mod:`musv.log`), hence the rectangle rule, as ``musv.metrics`` uses.
    """
    return float(np.sum(np.mean(errors, axis=1)) * dt)


def score_run(log: SimLog, candidate: Candidate, settings: Settings) -> RunScore:
    """Score one run (pure)."""
    m = compute_metrics(log)
    errors = formation_errors(log)
    return RunScore(
        candidate=candidate,
        arrived=bool(m.completed),
        end_time_s=float(log.time[-1]),
        sailing_time_s=float(m.sailing_time_s),
        time_to_form_up_s=time_to_form_up(log.time, errors, settings.form_up_tolerance_m),
        formation_iae_m_s=formation_iae(errors, log.dt),
        min_inter_vessel_distance_m=float(m.min_inter_vessel_distance_m),
        closest_pair=tuple(int(x) for x in m.min_inter_vessel_pair),
        min_obstacle_clearance_m=float(m.min_obstacle_clearance_m),
        closest_obstacle=int(m.min_obstacle_clearance_obstacle),
        speed_bound_violations=int(m.speed_bound_violations),
        max_expected_speed_mps=float(m.max_expected_speed_mps),
    )


def candidate_scenario(scenario: Scenario, candidate: Candidate, max_time_s: float) -> Scenario:
    """``scenario`` with the candidate's order and fusion, and the analysis' time limit."""
    guidance = replace(scenario.guidance, priority=candidate.order, projection=candidate.projection)
    simulation = replace(scenario.simulation, max_time=max_time_s)
    return replace(scenario, guidance=guidance, simulation=simulation)


@dataclass(frozen=True)
class RankedRun:
    """A run with its place in the ranking.

    Attributes:
        rank: 1 = best.
        run: the scores.
        safe: no obstacle entered, no two vessels closer than the minimum separation.
        within_bound: no speed-bound violation.
        score_s: [s] ``T_sail + w IAE_f / R``; NaN if the run did not arrive.
        verdict: why it sits where it does, in words.
    """

    rank: int
    run: RunScore
    safe: bool
    within_bound: bool
    score_s: float
    verdict: str

    @property
    def ok(self) -> bool:
        """Safe, arrived and within the speed bound: a candidate worth sailing."""
        return self.safe and self.run.arrived and self.within_bound


def _safety(run: RunScore, settings: Settings) -> tuple[bool, list[str]]:
    problems = []
    clear = run.min_obstacle_clearance_m
    if math.isfinite(clear) and clear < 0.0:
        problems.append(f"enters obstacle {run.closest_obstacle} ({-clear:.2f} m deep)")
    sep = run.min_inter_vessel_distance_m
    if math.isfinite(sep) and sep < settings.min_separation_m:
        i, j = run.closest_pair
        problems.append(f"USV{i} and USV{j} come {sep:.2f} m apart "
                        f"(< {settings.min_separation_m:g} m)")
    return not problems, problems


def rank_runs(runs: Sequence[RunScore], settings: Settings) -> tuple[RankedRun, ...]:
    """Rank runs by the lexicographic rule of the module docstring (pure, deterministic).

    Args:
        runs: in enumeration order (the tie-break).
        settings: thresholds and weights.
    """
    rows = []
    for index, run in enumerate(runs):
        safe, problems = _safety(run, settings)
        within = run.speed_bound_violations == 0
        score = (run.sailing_time_s + settings.formation_weight * run.formation_iae_m_s
                 / settings.formation_radius_m) if run.arrived else math.nan
        notes = [f"unsafe: {'; '.join(problems)}"] if problems else []
        if not run.arrived:
            notes.append(f"does not arrive within {run.end_time_s:.0f} s")
        if not within:
            notes.append(f"plans above v_max at {run.speed_bound_violations} samples")
        if not notes:
            notes.append("safe, arrives, within the speed bound")
        key = (not safe, not run.arrived, not within, score if run.arrived else math.inf, index)
        rows.append((key, run, safe, within, score, "; ".join(notes)))
    rows.sort(key=lambda r: r[0])
    return tuple(RankedRun(rank=i + 1, run=run, safe=safe, within_bound=within, score_s=score,
                           verdict=verdict)
                 for i, (_, run, safe, within, score, verdict) in enumerate(rows))


@dataclass(frozen=True)
class Recommendation:
    """The recommended priority order and the reason, in one sentence.

    Attributes:
        order: the best-ranked priority order (never the baseline).
        ok: whether it is safe, arrives and stays within the speed bound.
        sentence: the reason.
    """

    order: tuple[str, ...]
    ok: bool
    sentence: str

    @property
    def line(self) -> str:
        """``recommendation: a > b > c: <reason>``."""
        return f"recommendation: {' > '.join(self.order)}: {self.sentence}"


def _facts(r: RankedRun) -> str:
    run = r.run
    form = ("formed up at " + f"{run.time_to_form_up_s:.0f} s"
            if math.isfinite(run.time_to_form_up_s) else "never formed up")
    return (f"sailing time {run.sailing_time_s:.0f} s, {form}, "
            f"formation IAE {run.formation_iae_m_s:.0f} m s")


def _why_not(rest: Sequence[RankedRun]) -> str:
    """``", while ..."``: what keeps the other orders out, by their first failed criterion."""
    if not rest:
        return ""
    if len(rest) == 1:
        r = rest[0]
        why = r.verdict.removeprefix("unsafe: ")
        return f", while {r.run.candidate.label} " + (why if r.safe else f"is unsafe ({why})")
    unsafe = sum(not r.safe for r in rest)
    late = sum(r.safe and not r.run.arrived for r in rest)
    fast = sum(r.safe and r.run.arrived and not r.within_bound for r in rest)
    limit = f" within {max(r.run.end_time_s for r in rest):.0f} s"
    forms = ((unsafe, "is unsafe", "are unsafe"), (late, "does not arrive" + limit,
             "do not arrive" + limit), (fast, "plans above v_max", "plan above v_max"))
    parts = [f"{n} {one if n == 1 else many}" for n, one, many in forms if n]
    return f", while of the other {len(rest)} orders " + (
        ", ".join(parts[:-1]) + " and " + parts[-1] if len(parts) > 1 else parts[0])


def recommend(ranked: Sequence[RankedRun]) -> Recommendation:
    """The best-ranked priority order and why (the baseline is not an order to recommend)."""
    orders = [r for r in ranked if not r.run.candidate.baseline]
    best = orders[0]
    baseline = next((r for r in ranked if r.run.candidate.baseline), None)
    beaten = (f"; the weighted-sum baseline ranks higher ({baseline.verdict})"
              if baseline is not None and baseline.rank < best.rank else "")
    if not best.ok:
        return Recommendation(best.run.candidate.order, False,
                              f"no order is safe, arrives and stays within the speed bound; this "
                              f"one ranks first ({best.verdict}){beaten}.")
    others = [r for r in orders[1:] if r.ok]
    if not others:
        sentence = (f"the only order that is safe, arrives and stays within the speed bound "
                    f"({_facts(best)})" + _why_not(orders[1:]))
    else:
        second = others[0]
        sentence = (f"safe, arrives within the speed bound and has the best score, "
                    f"{best.score_s:.0f} s ({_facts(best)}), against {second.score_s:.0f} s for "
                    f"{second.run.candidate.label}")
    return Recommendation(best.run.candidate.order, True, sentence + beaten + ".")


@dataclass(frozen=True)
class PriorityAnalysis:
    """Everything ``musv priority`` computes for one scenario.

    Attributes:
        scenario: the scenario as loaded (its own order is the reference).
        behaviours: its behaviours, in its order.
        pin: the behaviour pinned on top, or ``None``.
        settings: thresholds and weights used.
        candidates: the orders analysed, then the baseline.
        ranked: the ranked runs.
        recommendation: the recommended order.
        instants: the instantaneous analysis (:func:`musv.studies.priority.vector_graph.instantaneous`).
        reference_time_s: [s] length of the reference run.
        vessel: 0-based vessel drawn in the vector graphs.
    """

    scenario: Scenario
    behaviours: tuple[str, ...]
    pin: str | None
    settings: Settings
    candidates: tuple[Candidate, ...]
    ranked: tuple[RankedRun, ...]
    recommendation: Recommendation
    instants: tuple[InstantFusion, ...]
    reference_time_s: float
    vessel: int


def _job(args: tuple[int, Scenario, Candidate | None, Settings]) -> tuple[int, RunScore | None,
                                                                        SimLog | None, float]:
    """One whole run in a worker: ``(index, score, log if reference, seconds)``.

    ``candidate`` is ``None`` for the reference run when it is not itself a
    candidate; the reference run (index 0) also returns its log.
    """
    index, scenario, candidate, settings = args
    t0 = time.perf_counter()
    log = simulate(scenario)
    score = None if candidate is None else score_run(log, candidate, settings)
    return index, score, (log if index == 0 else None), time.perf_counter() - t0


def resolve_pin(behaviours: Sequence[str], pin: str | None, explicit: bool) -> str | None:
    """The pin actually used: the default pin is dropped when the scenario lacks it.

    Args:
        behaviours: the scenario's behaviours.
        pin: requested pin (``None``: ``--no-pin``).
        explicit: whether the user named it (then a missing kind is an error,
            raised by :func:`musv.studies.priority.orders.candidate_orders`).
    """
    if pin is not None and not explicit and pin not in behaviours:
        return None
    return pin


def analyse(scenario: Scenario, *, pin: str | None = DEFAULT_PIN, pin_explicit: bool = False,
            workers: int = 2, vessel: int = 0, n_samples: int = 11,
            settings: Settings | None = None, report: Report | None = None) -> PriorityAnalysis:
    """Run the whole priority analysis of ``scenario``.

    Args:
        scenario: loaded scenario; its ``guidance.priority`` are the behaviours
            and its own order is the reference run of the instantaneous analysis.
        pin: behaviour kept on top of every order (``None``: all ``k!`` orders).
        pin_explicit: the user named ``pin`` (a missing kind is then an error).
        workers: processes running the simulations side by side (1: in this process).
        vessel: 0-based vessel of the vector graphs.
        n_samples: states sampled along the reference run for the instantaneous analysis.
        settings: thresholds (defaults from :meth:`Settings.for_scenario`).
        report: where progress lines go (nothing if ``None``).

    Raises:
        ScenarioError: fewer than two or more than five behaviours.
        PriorityError: a bad option (pin, vessel, workers, samples, projection).
    """
    say = report or (lambda _line: None)
    behaviours = validate_behaviours(scenario.guidance.priority, source=scenario.source)
    pin = resolve_pin(behaviours, pin, pin_explicit)
    cands = candidates(behaviours, pin, scenario.guidance.projection)
    if workers < 1:
        raise PriorityError(f"--workers: expected at least 1, got {workers}")
    if n_samples < 1:
        raise PriorityError(f"--samples: expected at least 1, got {n_samples}")
    if not 0 <= vessel < scenario.n_vessels:
        raise PriorityError(f"--vessel: expected 1 to {scenario.n_vessels}, got {vessel + 1}")
    settings = settings or Settings.for_scenario(scenario)

    reference = Candidate(behaviours, scenario.guidance.projection)
    # Job 0 is the reference run (the scenario's own order), whose log the
    # instantaneous analysis samples; it doubles as a candidate when it is one.
    ref_is_candidate = reference in cands
    jobs: list[tuple[Candidate | None, Candidate]] = [(reference if ref_is_candidate else None,
                                                        reference)]
    jobs += [(c, c) for c in cands if c != reference]
    work = [(i, candidate_scenario(scenario, run_as, settings.max_time_s), cand, settings)
            for i, (cand, run_as) in enumerate(jobs)]
    pinned = f", {pin} pinned on top" if pin else ", nothing pinned"
    say(f"priority: {scenario.name}: {len(cands) - 1} orders of {len(behaviours)} behaviours"
        f"{pinned}, plus the weighted-sum baseline: {len(work)} runs "
        f"(limit {settings.max_time_s:.0f} s) on {workers} process(es) ...")
    scores: dict[int, RunScore] = {}
    logs: list[SimLog] = []
    done = 0
    start = time.perf_counter()

    def record(index: int, score: RunScore | None, log: SimLog | None, elapsed: float) -> None:
        nonlocal done
        if log is not None:
            logs.append(log)
        if score is not None:
            scores[index] = score
        run_as = jobs[index][1]
        if score is None:
            state = "reference run only, not a candidate"
        elif score.arrived:
            state = f"arrived at {score.sailing_time_s:.0f} s"
        else:
            state = f"no arrival by {score.end_time_s:.0f} s"
        done += 1
        say(f"  [{done}/{len(work)}] {run_as.label}: {state} ({elapsed:.1f} s)")

    if workers == 1:
        for w in work:
            record(*_job(w))
    else:
        with ProcessPoolExecutor(max_workers=min(workers, len(work))) as pool:
            futures = [pool.submit(_job, w) for w in work]
            for future in as_completed(futures):
                record(*future.result())
    ref_log = logs[0]
    # Rank in enumeration order (the tie-break), independent of completion order.
    index_of = {c: i for i, (c, _) in enumerate(jobs) if c is not None}
    runs = [scores[index_of[c]] for c in cands]
    ranked = rank_runs(runs, settings)
    say(f"  whole runs done in {time.perf_counter() - start:.1f} s; sampling the reference run ...")
    instants = instantaneous(scenario, ref_log, cands, n_samples)
    return PriorityAnalysis(scenario=scenario, behaviours=behaviours, pin=pin, settings=settings,
                            candidates=cands, ranked=ranked, recommendation=recommend(ranked),
                            instants=instants, reference_time_s=float(ref_log.time[-1]),
                            vessel=vessel)

