"""Benchmark: the paths users call, each printed against its target.

Prints the machine (CPU model, cores, AVX2 / AVX-512 from the CPU flags,
Numba's and NumPy's versions, threads, load average), then one line per
figure with its target and whether it is met:

1. **step**: ``musv.guidance.Guidance.step`` on the paper's 5-vessel fleet
   (``scenarios/paper/condition1.toml``, ANSB), called from Python as a
   user's own loop calls it: ``Guidance.from_scenario``, ``initial_memory``,
   then ``step(fleet, memory)`` with the default arguments, a
   ``FleetState(...)`` built for every call and the plan's ``heading`` and
   ``speed`` (the commands an autopilot is sent) read after it. The fleet state changes from call
   to call: the plan is sailed kinematically (``p <- p + v dt``, heading and
   speed those of the plan) from the start until every vessel is within the
   arrival tolerance of its goal; that mission's states are computed once,
   and each round replays them from a fresh ``initial_memory`` (the replay is
   checked to give the same plans), ``--step-cycles`` times. µs per call,
   the best of ``--rounds`` rounds. In the same rounds, taking turns with it,
   ``pyrvo``'s ORCA ``do_step`` (RVO2; an optional benchmark dependency) on 5
   agents starting at the fleet's start positions, sailing toward the target
   for as many steps as the mission (a fresh simulator for each mission;
   neighbour distance 15 m, 10 neighbours, time horizons 5 s, radius 2.5 m,
   1.5 m/s, as in ``benchmarks/guidance_step.py``), agents only. Target:
   musv's call at most 4x ORCA's. For information: the call with
   ``levels=True`` and with ``levels=False``, and ORCA given the obstacle
   too (as a 16-gon).
2. **closed-loop**: ``musv.simulate.simulate`` on
   ``scenarios/paper/nominal/ansb-10m.toml`` (Nomoto model under the PID
   autopilot, dt 0.1 s), its ``max_time`` cut to ``--loop-time`` seconds
   of simulated time with ``dataclasses.replace``, on one thread of the
   compiled engine (``numba.set_num_threads(1)``), after a warm-up run. µs
   per vessel-step: wall time of one ``simulate`` call over (steps x
   vessels), the steps being the samples of its log; the best of
   ``--loop-rounds`` calls. Target: at most 5 µs.
3. **reproduce**: wall time of ``python -m musv reproduce --out TMP``
   (default workers), run twice into fresh temporary folders; the first run
   fills Numba's cache, the second is timed. Target: at most 20 s on 2
   cores. ``--skip-reproduce`` leaves it out.
4. **monte-carlo**: ``python -m musv sweep`` on
   ``scenarios/sweeps/nominal-ansb-10m-monte-carlo.toml`` (1000 runs of the
   nominal 10 m ANSB case, the starts perturbed, a fixed seed), into a
   temporary folder, ``--mc-workers`` local workers. With ``--mc-runs K``
   below 1000 the command runs a temporary copy of the sweep file with
   ``samples = K`` (the same seed: the first K runs of the 1000); either
   comes after a one-run warm-up sweep (``max_time_s`` cut) that fills
   Numba's cache for the workers. The line gives the measured wall time for
   K and, labelled as an extrapolation, the time for 1000: what of the
   measured wall time is not the runs' compute (``runs.csv``'s
   ``wall_time_s``, summed over the runs and divided by the workers:
   start-up, reporting, the last runs' imbalance), counted once, plus 1000
   times the mean compute time per run over the workers. With
   ``--mc-runs 1000`` it measures the whole. Target: at most 120 s for 1000.
5. **fleet**: the N = 10 000 fleet step of ``benchmarks/guidance_step.py``
   (its ``time_engine``: a random fleet with obstacles, ANSB, through the
   engine with a reused workspace, default threads), ns per vessel-step.
   Target: at most 50 ns. For information, the same on one thread.

Run: ``python benchmarks/user_paths.py [--only step,closed-loop,reproduce,monte-carlo,fleet]
[--skip-reproduce] [--mc-runs 8] [--profile]``. ``--profile`` also profiles
figures 1 and 2 (cProfile: the top functions by own and by cumulative time,
per call or per step, and the share of the time spent in compiled calls).
Not a test: the numbers depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import platform
import pstats
import re
import subprocess
import sys
import tempfile
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numba
import numpy as np

import musv
from musv.fleet import FleetState
from musv.guidance import Guidance
from musv.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parent.parent
CONDITION1 = ROOT / "scenarios" / "paper" / "condition1.toml"
NOMINAL = ROOT / "scenarios" / "paper" / "nominal" / "ansb-10m.toml"
MONTE_CARLO = ROOT / "scenarios" / "sweeps" / "nominal-ansb-10m-monte-carlo.toml"
FIGURES = ("step", "closed-loop", "reproduce", "monte-carlo", "fleet")

#: The targets (figure -> bound); each figure is met when at or below its bound.
TARGET_STEP_OVER_ORCA = 4.0      # Guidance.step over pyrvo's 5-agent do_step
TARGET_LOOP_US = 5.0             # closed-loop nominal model, µs per vessel-step, one thread
TARGET_REPRODUCE_S = 20.0        # musv reproduce, warm, 2 cores
TARGET_MONTE_CARLO_S = 120.0     # 1000 nominal runs through musv sweep
TARGET_FLEET_NS = 50.0           # N = 10 000, ns per vessel-step
MC_TOTAL = 1000                  # runs of the Monte-Carlo target


# --- the machine ------------------------------------------------------------------------------


def cpu_info() -> tuple[str, set[str]]:
    """The CPU's model name and flags, from /proc/cpuinfo (Linux; elsewhere the platform's name)."""
    model, flags = platform.processor() or platform.machine(), set()
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return model, flags
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and value.strip():
            model = value.strip()
        elif key == "flags" and not flags:
            flags = set(value.split())
    return model, flags


def load() -> str:
    """The load average over 1, 5 and 15 minutes."""
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "unknown"


def revision() -> str:
    """The source's git revision, ``+`` marking uncommitted changes (``unknown`` outside git)."""
    try:
        done = subprocess.run(["git", "describe", "--always", "--dirty=+"], capture_output=True,
                              text=True, cwd=ROOT, check=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return done.stdout.strip() or "unknown"


def machine_lines() -> list[str]:
    """What the figures were measured on."""
    model, flags = cpu_info()
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    avx512 = sorted(f for f in flags if f.startswith("avx512"))

    def has(flag: str) -> str:
        return "yes" if flag in flags else ("no" if flags else "unknown")

    try:
        import llvmlite.binding as llvm
        host = f"; LLVM host CPU {llvm.get_host_cpu_name()}"
    except Exception:  # noqa: BLE001 - the name is information only
        host = ""
    layer = numba.config.THREADING_LAYER
    return [
        f"musv {musv.__version__} (revision {revision()}), Python {sys.version.split()[0]}, "
        f"{platform.system()} {platform.release()}",
        f"CPU {model}: {os.cpu_count()} cores ({usable} usable); AVX2 {has('avx2')}, AVX-512 "
        f"{'yes (' + ' '.join(avx512) + ')' if avx512 else has('avx512f')}{host}",
        f"Numba {numba.__version__} ({numba.get_num_threads()} threads, threading layer {layer}), "
        f"NumPy {np.__version__}; load average {load()} (1, 5, 15 min)",
    ]


def verdict(value: float, bound: float) -> str:
    """``met`` or ``not met`` for a figure that must be at most ``bound``."""
    return "met" if value <= bound else "not met"


# --- timing -----------------------------------------------------------------------------------

#: One contender of an interleaved measurement: called before every round (untimed), it
#: returns the round's body, which makes its calls and returns how many it made.
Round = Callable[[], Callable[[], int]]


def best_of_interleaved(contenders: Sequence[Round], rounds: int) -> list[float]:
    """Seconds per call of each contender, the best of ``rounds`` rounds.

    The contenders take turns within every round (as ``best_of_each`` of
    ``benchmarks/guidance_step.py``), so that a spell of other load on the
    machine slows them alike and their ratio holds; each round's preparation
    is outside the timing.
    """
    best = [float("inf")] * len(contenders)
    for _ in range(rounds):
        for k, prepare in enumerate(contenders):
            body = prepare()
            t0 = time.perf_counter()
            calls = body()
            best[k] = min(best[k], (time.perf_counter() - t0) / calls)
    return best


# --- 1. Guidance.step ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Mission:
    """A mission sailed kinematically by the plan: the state before every call."""

    guidance: Guidance
    scenario: Scenario
    positions: np.ndarray   # (T, N, 2)
    headings: np.ndarray    # (T, N)
    speeds: np.ndarray      # (T, N)
    times: np.ndarray       # (T,)
    velocity: np.ndarray    # (T, N, 2) the plan of every call

    def first_memory(self):  # noqa: ANN201 - musv.guidance.GuidanceMemory
        return self.guidance.initial_memory(self.state(0))

    def state(self, k: int) -> FleetState:
        return FleetState(self.positions[k], self.headings[k], self.speeds[k], time=float(self.times[k]))


def sail(scenario: Scenario) -> Mission:
    """Sail ``scenario``'s plan kinematically from the start to arrival (or its max time)."""
    g = Guidance.from_scenario(scenario)
    dt, tol = scenario.simulation.dt, scenario.simulation.arrival_tolerance
    goals = scenario.goals()
    p, h, s = scenario.initial_positions(), scenario.initial_headings(), np.zeros(scenario.n_vessels)
    fleet = FleetState(p, h, s, time=0.0)
    memory = g.initial_memory(fleet)
    rec: dict[str, list] = {"p": [], "h": [], "s": [], "t": [], "v": []}
    for k in range(int(np.floor(scenario.simulation.max_time / dt + 1e-9)) + 1):
        t = k * dt
        fleet = FleetState(p, h, s, time=t)
        plan, memory = g.step(fleet, memory)
        for key, value in zip("phstv", (p, h, s, t, plan.velocity), strict=True):
            rec[key].append(np.copy(value))
        if np.all(np.linalg.norm(p - goals, axis=1) <= tol):
            break
        p, h, s = p + plan.velocity * dt, plan.heading.copy(), plan.speed.copy()
    return Mission(g, scenario, *(np.stack(rec[key]) for key in "phstv"))


def replay_matches(mission: Mission) -> bool:
    """Whether replaying the mission's states from a fresh memory gives the same plans."""
    memory = mission.first_memory()
    for k in range(len(mission.times)):
        plan, memory = mission.guidance.step(mission.state(k), memory)
        if not np.array_equal(plan.velocity, mission.velocity[k]):
            return False
    return True


def step_round(mission: Mission, cycles: int, **kwargs: object) -> Round:
    """A round of ``cycles`` replays of the mission through ``Guidance.step(fleet, memory, **kwargs)``."""
    g, n = mission.guidance, len(mission.times)
    positions, headings, speeds = mission.positions, mission.headings, mission.speeds
    times = [float(t) for t in mission.times]

    def prepare() -> Callable[[], int]:
        memories = [mission.first_memory() for _ in range(cycles)]

        def body() -> int:
            for memory in memories:
                for k in range(n):  # the user's loop: a FleetState, the step, its commands read
                    fleet = FleetState(positions[k], headings[k], speeds[k], time=times[k])
                    plan, memory = g.step(fleet, memory, **kwargs)
                    plan.heading, plan.speed  # noqa: B018 - what an autopilot is sent
            return cycles * n

        return body

    return prepare


def orca_simulator(scenario: Scenario, obstacles: bool, sides: int = 16):  # noqa: ANN201 - pyrvo's
    """pyrvo's ORCA on the scenario's vessels at their start, sailing toward its target
    (``benchmarks/guidance_step.py``'s simulator and settings)."""
    import guidance_step
    import pyrvo

    return guidance_step.orca_simulator(pyrvo, scenario, scenario.initial_positions(), obstacles, sides,
                                        dt=scenario.simulation.dt)


def orca_round(scenario: Scenario, steps: int, cycles: int, obstacles: bool) -> Round:
    """A round of ``cycles`` missions of ``steps`` ORCA steps, each from a fresh simulator."""

    def prepare() -> Callable[[], int]:
        steppers = [orca_simulator(scenario, obstacles).do_step for _ in range(cycles)]

        def body() -> int:
            for do_step in steppers:
                for _ in range(steps):
                    do_step()
            return cycles * steps

        return body

    return prepare


def have_pyrvo() -> bool:
    try:
        import pyrvo  # noqa: F401
    except ImportError:
        return False
    return True


def figure_step(args: argparse.Namespace) -> None:
    scenario = load_scenario(CONDITION1)
    if scenario.guidance.method != "ansb":
        scenario = replace(scenario, guidance=replace(scenario.guidance, method="ansb"))
    mission = sail(scenario)
    filtered = sail(scenario.with_safety_filter("musv"))  # issue 17: the filter within the target too
    n_calls = len(mission.times)
    same = replay_matches(mission) and replay_matches(filtered)  # also the warm-up
    contenders = [step_round(mission, args.step_cycles), step_round(mission, args.step_cycles, levels=True),
                  step_round(mission, args.step_cycles, levels=False), step_round(filtered, args.step_cycles)]
    orca = have_pyrvo()
    if orca:
        contenders += [orca_round(scenario, n_calls, 10 * args.step_cycles, obstacles)
                       for obstacles in (False, True)]
    before = load()
    t = best_of_interleaved(contenders, args.rounds)
    head = (f"1. Guidance.step, paper's 5-vessel fleet (condition 1, ANSB), from Python, default "
            f"arguments, FleetState per call, {n_calls}-call mission x {args.step_cycles} per round: "
            f"{t[0] * 1e6:.1f} us per call")
    if orca:
        ratio = t[0] / t[4]
        print(f"{head}; pyrvo ORCA do_step, 5 agents: {t[4] * 1e6:.2f} us; ratio {ratio:.1f}x; "
              f"target <= {TARGET_STEP_OVER_ORCA:g}x pyrvo ({TARGET_STEP_OVER_ORCA * t[4] * 1e6:.1f} us "
              f"here): {verdict(ratio, TARGET_STEP_OVER_ORCA)} [load {before} -> {load()}]", flush=True)
    else:
        print(f"{head}; target <= {TARGET_STEP_OVER_ORCA:g}x pyrvo's step: not measured (no pyrvo) "
              f"[load {before} -> {load()}]", flush=True)
    info = (f"   information: levels=True {t[1] * 1e6:.1f} us per call, levels=False {t[2] * 1e6:.1f} us; "
            f"with the safety filter ([guidance.safety_filter] enabled, its mission) {t[3] * 1e6:.1f} us")
    if orca:
        info += (f" ({t[3] / t[4]:.1f}x pyrvo: {verdict(t[3] / t[4], TARGET_STEP_OVER_ORCA)}); "
                 f"pyrvo with the obstacle too (16-gon) {t[5] * 1e6:.2f} us")
    if not same:
        info += "; WARNING: the replayed mission planned differently from the sailed one"
    print(info, flush=True)
    if args.profile:
        profile_step(mission)


# --- 2. the closed loop -------------------------------------------------------------------------


def nominal_short(seconds: float) -> Scenario:
    """The nominal 10 m ANSB case cut to ``seconds`` of simulated time."""
    base = load_scenario(NOMINAL)
    return replace(base, simulation=replace(base.simulation, max_time=seconds))


def figure_closed_loop(args: argparse.Namespace) -> None:
    from musv.simulate import simulate

    scenario = nominal_short(args.loop_time)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        log = simulate(scenario)  # warm-up: compiles or loads from the cache
        steps, vessels = len(log.time), scenario.n_vessels
        before = load()
        best = float("inf")
        for _ in range(args.loop_rounds):
            t0 = time.perf_counter()
            simulate(scenario)
            best = min(best, time.perf_counter() - t0)
        per = best / (steps * vessels)
        print(f"2. closed loop, simulate() on the nominal 10 m ANSB case (Nomoto + PID, dt "
              f"{scenario.simulation.dt:g} s), {args.loop_time:g} s simulated ({steps} steps x {vessels} "
              f"vessels), one thread: {per * 1e6:.1f} us per vessel-step ({best:.2f} s per run, best "
              f"of {args.loop_rounds}); target <= {TARGET_LOOP_US:g} us: "
              f"{verdict(per * 1e6, TARGET_LOOP_US)} [load {before} -> {load()}]", flush=True)
        if args.profile:
            profile_loop(scenario, steps)
    finally:
        numba.set_num_threads(threads)


# --- 3. musv reproduce --------------------------------------------------------------------------


def musv_command(*argv: str) -> tuple[float, subprocess.CompletedProcess]:
    """Run ``python -m musv ARGV`` here; its wall time and result."""
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "musv", *argv], capture_output=True, text=True,
                          cwd=ROOT, check=False)
    return time.perf_counter() - t0, done


def failed(what: str, done: subprocess.CompletedProcess) -> bool:
    if done.returncode == 0:
        return False
    tail = (done.stderr or done.stdout).strip().splitlines()[-5:]
    print(f"   {what} failed (exit {done.returncode}):", *tail, sep="\n   ", flush=True)
    return True


def figure_reproduce(args: argparse.Namespace) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        first, done = musv_command("reproduce", "--out", str(Path(tmp) / "first"))
        if failed("musv reproduce (first run)", done):
            return
        before = load()
        warm, done = musv_command("reproduce", "--out", str(Path(tmp) / "warm"))
        if failed("musv reproduce (warm run)", done):
            return
    print(f"3. musv reproduce, warm (second run; the first took {first:.1f} s), {os.cpu_count()} cores: "
          f"{warm:.1f} s; target <= {TARGET_REPRODUCE_S:g} s on 2 cores: "
          f"{verdict(warm, TARGET_REPRODUCE_S)} [load {before} -> {load()}]", flush=True)


# --- 4. Monte-Carlo through musv sweep ----------------------------------------------------------


def sweep_copy(folder: Path, samples: int, max_time_s: float | None = None) -> Path:
    """A copy of the Monte-Carlo sweep file in ``folder`` with ``samples`` runs (and the
    runs cut at ``max_time_s``), its base scenario by absolute path."""
    text = MONTE_CARLO.read_text()
    spec = tomllib.loads(text)["sweep"]
    base = (MONTE_CARLO.parent / spec["base"]).resolve()
    lines = []
    for line in text.splitlines():
        key = line.split("=", 1)[0].strip()
        if key == "base":
            line = f"base = {str(base)!r}".replace("'", '"')
        elif key == "samples":
            line = f"samples = {samples}"
            if max_time_s is not None:
                line += f"\nmax_time_s = {max_time_s!r}"
        lines.append(line)
    copy = folder / MONTE_CARLO.name
    copy.write_text("\n".join(lines) + "\n")
    check = tomllib.loads(copy.read_text())["sweep"]
    if check["samples"] != samples or Path(check["base"]) != base:
        raise RuntimeError(f"could not rewrite {MONTE_CARLO.name} for {samples} runs")
    return copy


def runs_compute_s(out: Path) -> np.ndarray:
    """Each run's compute time [s] from a finished sweep's ``runs.csv`` (empty if absent)."""
    import csv

    with open(out / "runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return np.array([float(r["wall_time_s"]) for r in rows if r.get("wall_time_s")])


def figure_monte_carlo(args: argparse.Namespace) -> None:
    k, workers = args.mc_runs, args.mc_workers
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "warm-up").mkdir()
        warm = sweep_copy(folder / "warm-up", 1, max_time_s=5.0)
        _, done = musv_command("sweep", str(warm), "--out", str(folder / "warm-up-out"),
                               "--workers", str(workers))
        if failed("musv sweep (warm-up)", done):
            return
        if k >= MC_TOTAL:
            sweep = MONTE_CARLO
        else:
            (folder / "measured").mkdir()
            sweep = sweep_copy(folder / "measured", k)
        before = load()
        wall, done = musv_command("sweep", str(sweep), "--out", str(folder / "out"),
                                  "--workers", str(workers))
        if failed("musv sweep", done):
            return
        found = re.search(r"(\d+) run in ([0-9.]+) s", done.stdout)
        compute = runs_compute_s(folder / "out")
    head = (f"4. musv sweep, nominal 10 m ANSB Monte-Carlo (starts perturbed), {workers} workers: "
            f"{len(compute)} runs measured in {wall:.1f} s wall")
    runs_s = float(found.group(2)) if found else wall
    if compute.size:
        head += (f" (runs {runs_s:.1f} s; compute per run median {np.median(compute):.1f} s, "
                 f"{compute.min():.1f}-{compute.max():.1f} s)")
    if k >= MC_TOTAL:
        print(f"{head}; target <= {TARGET_MONTE_CARLO_S:g} s for {MC_TOTAL}: "
              f"{verdict(wall, TARGET_MONTE_CARLO_S)} [load {before} -> {load()}]", flush=True)
        return
    if compute.size:  # what is not the runs' compute, spread over the workers, is paid once
        fixed, per_run = wall - compute.sum() / workers, compute.mean() / workers
        how = f"{MC_TOTAL} x mean compute per run / {workers} workers"
    else:
        fixed, per_run = wall - runs_s, runs_s / k
        how = f"{MC_TOTAL} / {k} x the runs' time"
    estimate = fixed + MC_TOTAL * per_run
    print(f"{head}; EXTRAPOLATED to {MC_TOTAL} runs (not measured): about {estimate:.0f} s "
          f"({estimate / 3600:.1f} h = the rest of the wall time, {fixed:.1f} s, once + {how}); "
          f"target <= {TARGET_MONTE_CARLO_S:g} s: "
          f"{verdict(estimate, TARGET_MONTE_CARLO_S)} (by the extrapolation) [load {before} -> {load()}]",
          flush=True)


# --- 5. the N = 10 000 fleet step ---------------------------------------------------------------


def figure_fleet(args: argparse.Namespace) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    try:
        import guidance_step
    finally:
        sys.path.pop(0)
    n = 10_000
    repeat = max(3, min(5 * 200, 2_000_000 // n))  # as guidance_step.py's own table
    before = load()
    t = guidance_step.time_engine(n, repeat)
    ns = t / n * 1e9
    print(f"5. N = {n} fleet step (guidance_step.py's time_engine, {numba.get_num_threads()} threads): "
          f"{ns:.1f} ns per vessel-step; target <= {TARGET_FLEET_NS:g} ns: {verdict(ns, TARGET_FLEET_NS)} "
          f"[load {before} -> {load()}]", flush=True)
    threads = numba.get_num_threads()
    if threads > 1:
        numba.set_num_threads(1)
        try:
            one = guidance_step.time_engine(n, repeat) / n * 1e9
        finally:
            numba.set_num_threads(threads)
        print(f"   information: on one thread {one:.1f} ns per vessel-step (a parallel step waits for "
              "its slowest thread, so other load on the cores slows it more)", flush=True)


# --- profiles -------------------------------------------------------------------------------------


class CompiledTimes:
    """Wraps every compiled (Numba) function that musv's modules call from Python, so that
    each shows by name in a profile and its time adds up in :attr:`seconds`.

    Install only after a warm-up: a kernel compiled while the wrappers are in place
    would see a wrapper where it expects compiled code.
    """

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._patched: list[tuple[object, str, object]] = []

    def _wrap(self, name: str, dispatcher: Callable) -> Callable:
        seconds, clock = self.seconds, time.perf_counter
        seconds.setdefault(name, 0.0)

        def call(*a: object, **kw: object) -> object:
            t0 = clock()
            try:
                return dispatcher(*a, **kw)
            finally:
                seconds[name] += clock() - t0

        call.__code__ = call.__code__.replace(co_name=f"[compiled] {name}")
        for attr in ("typeof_pyval", "get_overload", "py_func", "signatures", "overloads"):
            if hasattr(dispatcher, attr):
                setattr(call, attr, getattr(dispatcher, attr))
        return call

    def __enter__(self) -> CompiledTimes:
        from numba.core.dispatcher import Dispatcher

        wrappers: dict[int, Callable] = {}
        for mod_name, module in list(sys.modules.items()):
            if not (mod_name == "musv" or mod_name.startswith("musv.")) or module is None:
                continue
            for attr, value in list(vars(module).items()):
                if isinstance(value, Dispatcher):
                    if id(value) not in wrappers:
                        name = f"{value.py_func.__module__}.{value.py_func.__qualname__}"
                        wrappers[id(value)] = self._wrap(name, value)
                    self._patched.append((module, attr, value))
                    setattr(module, attr, wrappers[id(value)])
        return self

    def __exit__(self, *exc: object) -> None:
        for module, attr, value in self._patched:
            setattr(module, attr, value)
        self._patched.clear()

    def total(self) -> float:
        return sum(self.seconds.values())


def print_profile(profile: cProfile.Profile, per: int, unit: str, top: int = 15) -> None:
    """The top functions by own and by cumulative time, in µs per ``unit`` (``per`` of them)."""
    stats = pstats.Stats(profile).stats  # (file, line, name) -> (cc, nc, tt, ct, callers)

    def where(key: tuple[str, int, str]) -> str:
        file, line, name = key
        if file == "~":
            return name
        parts = Path(file).parts
        short = "/".join(parts[parts.index("musv"):]) if "musv" in parts else Path(file).name
        return f"{short}:{line}({name})"

    total = max(ct for _, nc, tt, ct, _ in stats.values())
    for title, index in (("own time", 2), ("cumulative time", 3)):
        print(f"   top {top} by {title} (us per {unit}; calls per {unit}; share of the whole):")
        rows = sorted(stats.items(), key=lambda kv: kv[1][index], reverse=True)[:top]
        for key, (_, nc, tt, ct, _) in rows:
            print(f"     own {tt / per * 1e6:9.1f}  cum {ct / per * 1e6:9.1f}  calls {nc / per:7.2f}  "
                  f"{(tt if index == 2 else ct) / total * 100:5.1f} %  {where(key)}")


def profile_step(mission: Mission) -> None:
    """Where one ``Guidance.step`` call's time goes: the compiled calls' share (timed without
    the profiler), then a cProfile of the replayed mission."""
    prepare = step_round(mission, 3)
    body = prepare()
    body()  # warm-up
    with CompiledTimes() as compiled:
        body = prepare()
        t0 = time.perf_counter()
        calls = body()
        whole = time.perf_counter() - t0
        print(f"   profile of Guidance.step: {whole / calls * 1e6:.1f} us per call, of which compiled calls "
              f"{compiled.total() / calls * 1e6:.1f} us ({compiled.total() / whole * 100:.0f} %, "
              f"Numba's dispatch included) and Python around them the rest:")
        for name, s in sorted(compiled.seconds.items(), key=lambda kv: -kv[1]):
            if s:
                print(f"     {s / calls * 1e6:9.1f} us  {name}")
        body = prepare()
        profile = cProfile.Profile()
        profile.enable()
        calls = body()
        profile.disable()
    print_profile(profile, calls, "call")


def profile_loop(scenario: Scenario, steps: int) -> None:
    """Where ``simulate``'s time goes, per step (one thread; the caller set it)."""
    from musv.simulate import simulate

    with CompiledTimes() as compiled:
        t0 = time.perf_counter()
        simulate(scenario)
        whole = time.perf_counter() - t0
        print(f"   profile of simulate(): {whole / steps * 1e6:.0f} us per step, of which compiled calls "
              f"{compiled.total() / steps * 1e6:.0f} us ({compiled.total() / whole * 100:.0f} %)")
        profile = cProfile.Profile()
        profile.enable()
        simulate(scenario)
        profile.disable()
    print_profile(profile, steps, "step")


# --- main -----------------------------------------------------------------------------------------


def figures(text: str) -> list[str]:
    chosen = [f.strip() for f in text.split(",") if f.strip()]
    unknown = [f for f in chosen if f not in FIGURES]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown figure(s) {', '.join(unknown)}; choose from "
                                         f"{', '.join(FIGURES)}")
    return chosen


def main(argv: Sequence[str] | None = None) -> None:
    first, _, rest = __doc__.partition("\n")
    parser = argparse.ArgumentParser(description=first, epilog=rest.strip(),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", type=figures, default=list(FIGURES), metavar="LIST",
                        help=f"comma-separated figures to run, of {','.join(FIGURES)} (default: all)")
    parser.add_argument("--skip-reproduce", action="store_true",
                        help="leave out 'musv reproduce' (two runs of a minute or more)")
    parser.add_argument("--rounds", type=int, default=5, help="rounds of figure 1 (the best is kept)")
    parser.add_argument("--step-cycles", type=int, default=3,
                        help="replays of the condition-1 mission per round in figure 1")
    parser.add_argument("--loop-time", type=float, default=60.0,
                        help="simulated seconds of the closed-loop run of figure 2")
    parser.add_argument("--loop-rounds", type=int, default=3,
                        help="timed runs of figure 2 (the best is kept)")
    parser.add_argument("--mc-runs", type=int, default=8, metavar="K",
                        help=f"Monte-Carlo runs to measure in figure 4 ({MC_TOTAL}: the whole sweep, "
                             "no extrapolation)")
    parser.add_argument("--mc-workers", type=int, default=2, help="local workers of 'musv sweep' in figure 4")
    parser.add_argument("--profile", action="store_true",
                        help="also profile figures 1 and 2 (cProfile; compiled calls' share)")
    args = parser.parse_args(argv)
    chosen = [f for f in args.only if not (f == "reproduce" and args.skip_reproduce)]
    print("musv user-path benchmark", *machine_lines(), sep="\n", flush=True)
    run: dict[str, Callable[[argparse.Namespace], None]] = {
        "step": figure_step, "closed-loop": figure_closed_loop, "reproduce": figure_reproduce,
        "monte-carlo": figure_monte_carlo, "fleet": figure_fleet}
    for figure in FIGURES:
        if figure in chosen:
            run[figure](args)
    print(f"load average at the end: {load()}", flush=True)


if __name__ == "__main__":
    main()
