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


class Progress:
    """A progress bar on stderr: share of the time limit simulated, and the time elapsed.

    Drawn only on a terminal (a log file or a pipe would fill with redraws)
    and at most every 0.2 s, so it costs nothing next to a simulation step.
    A run usually ends before its time limit (when every vessel has arrived),
    so the bar can stop short of 100 %.
    """

    WIDTH = 28

    def __init__(self, label: str) -> None:
        """A bar named ``label`` (the scenario and the method), its clock started now."""
        self.label = label
        self.start = time.monotonic()
        self.last = 0.0
        self.shown = 0
        self.tty = sys.stderr.isatty()

    def line(self, t: float, t_max: float, elapsed: float) -> str:
        """The bar's text for simulated time ``t`` of ``t_max`` after ``elapsed`` seconds."""
        share = min(1.0, max(0.0, t / t_max)) if t_max > 0 else 1.0
        filled = int(round(share * self.WIDTH))
        bar = "#" * filled + "." * (self.WIDTH - filled)
        return (f"{self.label} [{bar}] {share:4.0%}  t = {t:.0f}/{t_max:.0f} s  "
                f"{elapsed:.0f} s elapsed")

    def __call__(self, t: float, t_max: float) -> None:
        """Redraw the bar for simulated time ``t`` of ``t_max`` [s] (at most every 0.2 s, on a terminal)."""
        now = time.monotonic()
        if not self.tty or now - self.last < 0.2:
            return
        self.last = now
        text = self.line(t, t_max, now - self.start)
        sys.stderr.write("\r" + text.ljust(self.shown))
        sys.stderr.flush()
        self.shown = len(text)

    def close(self) -> None:
        """Erase the bar (the summary lines follow on a clean line)."""
        if self.tty and self.shown:
            sys.stderr.write("\r" + " " * self.shown + "\r")
            sys.stderr.flush()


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
        "the part sailed), 2 for a mistake in the input. See docs/outputs.md.")
    parser.add_argument("scenario", help="scenario file (TOML)")
    parser.add_argument("--method", choices=METHODS, help="override the scenario's guidance.method")
    parser.add_argument("--out", help="output folder (default results/<name>-<method>/)")
    parser.add_argument("--parquet", action="store_true",
                        help="also write the per-step log as log.parquet (needs pyarrow)")
    parser.add_argument("--no-animation", action="store_true",
                        help="skip animation.gif / animation.mp4 (the slowest output)")


def run(args: argparse.Namespace) -> int:
    """Simulate, write the run folder, print the main metrics; 130 when interrupted."""
    import musv.simulate
    from musv.exceptions import MusvError
    from musv.metrics import hold_text
    from musv.output.run_folder import write_run_folder
    from musv.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.method:
        scenario = scenario.with_method(args.method)
    method = scenario.guidance.method
    out = Path(args.out) if args.out else Path("results") / f"{scenario.name}-{method}"
    if out.exists() and not out.is_dir():
        # Said before the run, not after it (the folder is written at the end).
        raise MusvError(f"--out {out}: is a file, not a folder; give a folder for the run's results")
    progress = Progress(f"{scenario.name} ({method.upper()})")
    log = musv.simulate.simulate(scenario, progress=progress)
    progress.close()

    def summary(m: Any) -> None:
        state = "interrupted" if log.interrupted else ("arrived" if log.completed else "time limit")
        pair = m.min_inter_vessel_pair
        print(f"{scenario.name} ({method.upper()}): {state} after {log.time[-1]:.0f} s")
        print(f"  sailing time          {_value(m.sailing_time_s, 0, 's', 'not every vessel arrived')}")
        print(f"  max expected speed    {m.max_expected_speed_mps:.3f} m/s")
        names = log.vessel_names
        who = f" ({names[pair[0] - 1]}-{names[pair[1] - 1]})" if pair else ""
        print(f"  closest vessels       {_value(m.min_inter_vessel_distance_m, 2, 'm', 'one vessel')}{who}")
        print(f"  obstacle clearance    {_value(m.min_obstacle_clearance_m, 2, 'm', 'no obstacles')}")
        print(f"  formation RMS error   {m.formation_rms_error_m:.2f} m "
              f"(in transit {_value(m.formation_transit_rms_m, 2, 'm', 'no transit')})")
        held.extend(m.holds)

    held: list[dict] = []
    command = " ".join(["musv run", shlex.quote(str(args.scenario)), "--method", method,
                        "--out", shlex.quote(str(out)),
                        *(["--parquet"] if args.parquet else []),
                        *(["--no-animation"] if args.no_animation else [])])
    write_run_folder(log, scenario, out, animation=not args.no_animation, parquet=args.parquet,
                     command=command, on_record=summary, say=print)
    print(f"results in {out}/")
    for hold in held:  # the watchdog's finds (musv.metrics.holds)
        print(f"musv: warning: {hold_text(hold)}", file=sys.stderr)
    if log.interrupted:
        return 130
    if not log.completed:
        end = float(log.time[-1])
        stuck = sorted({h["name"] for h in held if h["until_s"] >= end - log.dt})
        one = len(stuck) == 1
        why = (f": {', '.join(stuck)} {'was' if one else 'were'} held short of "
               f"{'its goal' if one else 'their goals'} (above)") if stuck else ""
        print(f"musv: warning: the run reached its time limit ({scenario.simulation.max_time:g} s) "
              f"before every vessel arrived{why} (exit status 3)", file=sys.stderr)
        return 3
    return 0


def _value(x: float, digits: int, unit: str, undefined: str) -> str:
    """``x`` with its unit, or why it has no value (NaN)."""
    return f"{x:.{digits}f} {unit}" if x == x else f"n/a ({undefined})"
