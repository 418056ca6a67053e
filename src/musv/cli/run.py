"""``musv run SCENARIO``: simulate one scenario file and write its run folder (``docs/outputs.md``).

Light to import (the ``musv`` parser imports it): the simulation and the
run-folder writer are imported inside :func:`run`.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path
from typing import Any

#: The guidance methods ``--method`` takes: :data:`musv.scenario.METHODS`, repeated here
#: so that building the parser imports no NumPy (a test keeps the two equal).
METHODS = ("ansb", "nsb")
#: The safety filters ``--safety-filter`` takes: :data:`musv.scenario.schema.SAFETY_FILTERS`, likewise.
SAFETY_FILTERS = ("musv", "pyrvo", "cbf-qp")


class Progress:
    """Progress of a run on stderr: share of the time limit simulated, time elapsed, time left at most.

    On a terminal, a bar redrawn in place at most every 0.2 s, so it costs
    nothing next to a simulation step. Elsewhere (a log file, a pipe, a batch
    job) redraws would fill the file, so one plain line is written now and
    then instead: when both :attr:`PLAIN_EVERY_S` of wall time and
    :attr:`PLAIN_EVERY_SHARE` of the time limit have passed since the last one
    (the rarer of the two), so a long run says it is alive and a short one
    stays silent.

    The time left is an estimate from the simulated-time rate so far, and the
    worst case: a run usually ends before its time limit (when every vessel
    has arrived), so the bar can stop short of 100 % and the run sooner.
    """

    WIDTH = 28
    #: Wall time between two redraws of the bar on a terminal [s].
    REDRAW_S = 0.2
    #: Least wall time between two plain lines (no terminal) [s].
    PLAIN_EVERY_S = 10.0
    #: Least share of the time limit simulated between two plain lines (no terminal).
    PLAIN_EVERY_SHARE = 0.1

    def __init__(self, label: str, enabled: bool = True) -> None:
        """Progress named ``label`` (the scenario and the method), its clock started now.

        Args:
            label: what is running.
            enabled: ``False`` writes nothing at all (``--quiet``).
        """
        self.label = label
        self.enabled = enabled
        self.start = time.monotonic()
        self.last = 0.0
        self.shown = 0
        self.tty = sys.stderr.isatty()
        self.plain_at = self.start  # wall time of the last plain line [s]
        self.plain_share = 0.0  # share of the time limit at the last plain line

    @staticmethod
    def share(t: float, t_max: float) -> float:
        """Share of ``t_max`` that ``t`` is, within [0, 1]."""
        return min(1.0, max(0.0, t / t_max)) if t_max > 0 else 1.0

    @staticmethod
    def left(t: float, t_max: float, elapsed: float) -> float | None:
        """Wall time left [s] to reach ``t_max`` at the simulated-time rate so far, or ``None`` if unknown."""
        if t <= 0.0 or elapsed <= 0.0:
            return None
        return max(0.0, t_max - t) * elapsed / t

    def line(self, t: float, t_max: float, elapsed: float) -> str:
        """The bar's text for simulated time ``t`` of ``t_max`` after ``elapsed`` seconds."""
        share = self.share(t, t_max)
        filled = int(round(share * self.WIDTH))
        bar = "#" * filled + "." * (self.WIDTH - filled)
        left = self.left(t, t_max, elapsed)
        # "at most ~": an estimate, and the worst case (to the time limit).
        rest = f", at most ~{duration(left)} left" if left is not None and share < 1.0 else ""
        return (f"{self.label} [{bar}] {share:4.0%}  t = {t:.0f}/{t_max:.0f} s  "
                f"{duration(elapsed)} elapsed{rest}")

    def plain_line(self, t: float, t_max: float, elapsed: float) -> str:
        """One line of progress for a log file: simulated time, share of the limit, wall time, time left."""
        left = self.left(t, t_max, elapsed)
        rest = (f"; at most ~{duration(left)} left (an estimate, if the run goes on to its time limit; "
                "it usually ends sooner, when every vessel has arrived)") if left is not None else ""
        return (f"musv: progress: {self.label}: t = {t:.0f} s of max_time {t_max:.0f} s "
                f"({self.share(t, t_max):.0%}) after {duration(elapsed)} of wall time{rest}")

    def __call__(self, t: float, t_max: float) -> None:
        """Report simulated time ``t`` of ``t_max`` [s]: redraw the bar, or now and then a plain line."""
        if not self.enabled:
            return
        now = time.monotonic()
        if self.tty:
            if now - self.last < self.REDRAW_S:
                return
            self.last = now
            text = self.line(t, t_max, now - self.start)
            self._write("\r" + text.ljust(self.shown))
            self.shown = len(text)
            return
        share = self.share(t, t_max)
        if now - self.plain_at < self.PLAIN_EVERY_S or share - self.plain_share < self.PLAIN_EVERY_SHARE:
            return
        self.plain_at, self.plain_share = now, share
        self._write(self.plain_line(t, t_max, now - self.start) + "\n")

    def close(self) -> None:
        """Erase the bar (the summary lines follow on a clean line)."""
        if self.enabled and self.tty and self.shown:
            self._write("\r" + " " * self.shown + "\r")

    def _write(self, text: str) -> None:
        try:
            sys.stderr.write(text)
            sys.stderr.flush()
        except (BrokenPipeError, ValueError):
            # stderr's reader has gone (or it was closed): the run goes on without progress.
            self.enabled = False


def duration(seconds: float) -> str:
    """A wall time for a person: ``"42 s"``, ``"4 min 05 s"``, ``"2 h 07 min"``."""
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``musv run``.

    Args:
        parser: the subcommand's parser (filled in place).
    """
    parser.description = (
        "Simulate one scenario file with its guidance method (NSB or ANSB) and vessel model, and "
        "write a run folder: log.csv and log.npz (one row per step and vessel), metrics.json, the "
        "figures as PNG and SVG, animation.gif (and .mp4 with ffmpeg) and report.html, one "
        "self-contained page. Ctrl-C stops the simulation and still writes everything for the part "
        "that was sailed. Exit status: 0 when every vessel arrived, 3 when the run reached its "
        "time limit first, 130 when interrupted by Ctrl-C, 143 by SIGTERM (the folder is written for "
        "the part sailed), 141 when standard output was closed early (| head; the folder is still "
        "written), 2 for a mistake in the input. See docs/outputs.md.")
    parser.add_argument("scenario", help="scenario file (TOML)")
    parser.add_argument("--method", choices=METHODS, help="override the scenario's guidance.method")
    parser.add_argument("--safety-filter", choices=("off", *SAFETY_FILTERS), metavar="FILTER",
                        help="override [guidance.safety_filter]: off, musv (the engine's own), or a "
                             "comparison method, pyrvo (RVO2's ORCA) or cbf-qp (barrier certificate, "
                             "Clarabel), which run the kinematic model (docs/safety.md)")
    parser.add_argument("--out", help="output folder (default results/<name>-<method>/)")
    parser.add_argument("--parquet", action="store_true",
                        help="also write the per-step log as log.parquet (needs pyarrow)")
    parser.add_argument("--no-animation", action="store_true",
                        help="skip animation.gif / animation.mp4 (the slowest output)")
    talk = parser.add_mutually_exclusive_group()
    talk.add_argument("-q", "--quiet", action="store_true",
                      help="print only warnings and errors (no progress, no summary)")
    talk.add_argument("-v", "--verbose", action="store_true",
                      help="also print the scenario, the simulation's time and each output's time")


def run(args: argparse.Namespace) -> int:
    """Simulate, write the run folder, print the main metrics; 130 when interrupted."""
    import musv.simulate
    from musv.cli import Stdout
    from musv.encounters import encounter_text
    from musv.exceptions import MusvError
    from musv.metrics import hold_text, short_text
    from musv.output.run_folder import write_run_folder
    from musv.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.method:
        scenario = scenario.with_method(args.method)
    if args.safety_filter:
        scenario = scenario.with_safety_filter(args.safety_filter)
    method = scenario.guidance.method
    out = Path(args.out) if args.out else Path("results") / f"{scenario.name}-{method}"
    if out.exists() and not out.is_dir():
        # Said before the run, not after it (the folder is written at the end).
        raise MusvError(f"--out {out}: is a file, not a folder; give a folder for the run's results")
    # Every line of results goes through say: a reader that leaves early (| head) loses
    # the rest of them, not the run folder.
    say = Stdout(quiet=args.quiet)
    verbose = bool(args.verbose) and not args.quiet
    sim = scenario.simulation
    if verbose:
        n, k = scenario.n_vessels, len(scenario.obstacles)
        say(f"{scenario.name}: {n} vessel{'' if n == 1 else 's'}, {k} obstacle{'' if k == 1 else 's'}, "
            f"method {method.upper()}, model {sim.model}, dt {sim.dt:g} s, max_time {sim.max_time:g} s; "
            f"writing to {out}/")
    progress = Progress(f"{scenario.name} ({method.upper()})", enabled=not args.quiet)
    t0 = time.perf_counter()
    log = musv.simulate.simulate(scenario, progress=progress)
    progress.close()
    if verbose:
        say(f"  simulated             {log.n_steps} steps of {log.dt:g} s in "
            f"{time.perf_counter() - t0:.1f} s")

    def summary(m: Any) -> None:
        held.extend(m.holds)
        short.extend(m.short_of_goal)
        state = "interrupted" if log.interrupted else ("arrived" if log.completed else "time limit")
        pair = m.min_inter_vessel_pair
        say(f"{scenario.name} ({method.upper()}): {state} after {log.time[-1]:.0f} s")
        say(f"  sailing time          {_value(m.sailing_time_s, 0, 's', 'not every vessel arrived')}")
        say(f"  max expected speed    {m.max_expected_speed_mps:.3f} m/s")
        names = log.vessel_names
        who = f" ({names[pair[0] - 1]}-{names[pair[1] - 1]})" if pair else ""
        say(f"  closest vessels       {_value(m.min_inter_vessel_distance_m, 2, 'm', 'one vessel')}{who}")
        say(f"  obstacle clearance    {_value(m.min_obstacle_clearance_m, 2, 'm', 'no obstacles')}")
        say(f"  formation RMS error   {m.formation_rms_error_m:.2f} m "
            f"(in transit {_value(m.formation_transit_rms_m, 2, 'm', 'no transit')})")
        for e in m.traffic_encounters:  # musv.encounters.assess_encounters
            if e["onset_s"] is not None or e["breaches"]:
                say(f"  traffic               {encounter_text(e)}")

    held: list[dict] = []
    short: list[dict] = []
    command = " ".join(["musv run", shlex.quote(str(args.scenario)), "--method", method,
                        *(["--safety-filter", args.safety_filter] if args.safety_filter else []),
                        "--out", shlex.quote(str(out)),
                        *(["--parquet"] if args.parquet else []),
                        *(["--no-animation"] if args.no_animation else [])])
    write_run_folder(log, scenario, out, animation=not args.no_animation, parquet=args.parquet,
                     command=command, on_record=summary, say=say, verbose=verbose)
    say(f"results in {out}/")
    for hold in held:  # the watchdog's finds (musv.metrics.holds)
        print(f"musv: warning: {hold_text(hold)}", file=sys.stderr)
    if log.interrupted:
        return say.status(130)
    if not log.completed:
        # Each vessel short of its goal, held (the watchdog) or still under way.
        why = "".join(f"\n  {short_text(e)}" for e in short)
        # The status is 141 instead when stdout was cut short (musv.cli.BROKEN_PIPE).
        note = "" if say.broken else " (exit status 3)"
        print(f"musv: warning: the run reached its time limit ({sim.max_time:g} s) "
              f"before every vessel arrived{note}:{why}", file=sys.stderr)
        return say.status(3)
    return say.status(0)


def _value(x: float, digits: int, unit: str, undefined: str) -> str:
    """``x`` with its unit, or why it has no value (NaN)."""
    return f"{x:.{digits}f} {unit}" if x == x else f"n/a ({undefined})"
