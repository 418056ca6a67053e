"""Command line: ``musv run``, ``validate``, ``reproduce``, ``sensitivity``, and the extra
commands of :data:`EXTRA_COMMANDS` (``sweep``, ``priority``, ``vessel-sim``).

Thin: it parses arguments, calls the library and prints. A user's mistake (a
malformed scenario, a missing file) is reported in one line naming the file and
the field, with exit status 2 and no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import shlex
import sys
import time
import warnings
from pathlib import Path

from musv import __version__
from musv.exceptions import MusvError, MusvWarning
from musv.metrics import compute_metrics
from musv.output.animation import write_animation
from musv.output.figures import write_run_figures
from musv.output.report import write_report
from musv.scenario import METHODS, load_scenario
from musv.simulate import simulate
from musv.studies.paper import GROUPS, reproduce


class _Progress:
    """A progress bar on stderr: share of the time limit simulated, and the time elapsed.

    Drawn only on a terminal (a log file or a pipe would fill with redraws)
    and at most every 0.2 s, so it costs nothing next to a simulation step.
    A run usually ends before its time limit (when every vessel has arrived),
    so the bar can stop short of 100 %.
    """

    WIDTH = 28

    def __init__(self, label: str) -> None:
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
        now = time.monotonic()
        if not self.tty or now - self.last < 0.2:
            return
        self.last = now
        text = self.line(t, t_max, now - self.start)
        sys.stderr.write("\r" + text.ljust(self.shown))
        sys.stderr.flush()
        self.shown = len(text)

    def close(self) -> None:
        if self.tty and self.shown:
            sys.stderr.write("\r" + " " * self.shown + "\r")
            sys.stderr.flush()


def _cmd_run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if args.method:
        scenario = scenario.with_method(args.method)
    method = scenario.guidance.method
    out = Path(args.out) if args.out else Path("results") / f"{scenario.name}-{method}"
    progress = _Progress(f"{scenario.name} ({method.upper()})")
    log = simulate(scenario, progress=progress)
    progress.close()
    out.mkdir(parents=True, exist_ok=True)
    # Cheapest and most needed first: a second Ctrl-C while the figures or the
    # animation are being made still leaves the log and the metrics on disk.
    log.save(out)
    m = compute_metrics(log)
    m.save(out / "metrics.json")
    state = "interrupted" if log.interrupted else ("arrived" if log.completed else "time limit")
    print(f"{scenario.name} ({method.upper()}): {state} after {log.time[-1]:.0f} s")
    print(f"  sailing time          {m.sailing_time_s:.0f} s")
    print(f"  max expected speed    {m.max_expected_speed_mps:.3f} m/s")
    print(f"  closest vessels       {m.min_inter_vessel_distance_m:.2f} m "
          f"(USV{m.min_inter_vessel_pair[0] if m.min_inter_vessel_pair else '-'}"
          f"-USV{m.min_inter_vessel_pair[1] if m.min_inter_vessel_pair else '-'})")
    print(f"  obstacle clearance    {m.min_obstacle_clearance_m:.2f} m")
    print(f"  formation RMS error   {m.formation_rms_error_m:.2f} m")
    if args.parquet:
        # pyarrow is optional (not a dependency): without it the run goes on with CSV.
        try:
            import pyarrow.csv as pa_csv
            import pyarrow.parquet as pa_parquet
        except ImportError:
            print("musv: warning: --parquet: log.parquet not written: Parquet needs the package "
                  "pyarrow (pip install pyarrow); log.csv has the same columns", file=sys.stderr)
        else:
            pa_parquet.write_table(pa_csv.read_csv(out / "log.csv"), out / "log.parquet")
            print("  log.parquet           written (the columns of log.csv)")
    t0 = time.perf_counter()
    figures = write_run_figures(log, scenario, out)
    print(f"  figures               {len(figures)} as PNG and SVG "
          f"({', '.join(f.stem for f in figures)}; {time.perf_counter() - t0:.1f} s)")
    anim = None
    if not args.no_animation:
        t0 = time.perf_counter()
        anim = write_animation(log, out)
        made = anim.gif.name + (f" and {anim.mp4.name}" if anim.mp4 else " (no ffmpeg: no MP4)")
        print(f"  animation             {made}, {anim.frames} frames, "
              f"{anim.gif.stat().st_size / 1e6:.1f} MB ({time.perf_counter() - t0:.1f} s)")
    command = " ".join(["musv run", shlex.quote(str(args.scenario)), "--method", method,
                        "--out", shlex.quote(str(out)),
                        *(["--parquet"] if args.parquet else []),
                        *(["--no-animation"] if args.no_animation else [])])
    report = write_report(log, m, scenario, out, figures, animation=anim.gif if anim else None,
                          mp4=anim.mp4 if anim else None, command=command)
    print(f"  report                {report} ({report.stat().st_size / 1e6:.1f} MB)")
    print(f"results in {out}/")
    return 130 if log.interrupted else 0


def _cmd_validate(args: argparse.Namespace) -> int:
    s = load_scenario(args.scenario)
    print(f"{args.scenario}: ok: {s.name}, {s.n_vessels} vessels, {len(s.obstacles)} obstacles, "
          f"method {s.guidance.method.upper()}, priority {' > '.join(s.guidance.priority)}")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    groups = GROUPS if args.only is None else (args.only,)
    reproduce(out=args.out, scenarios_dir=args.scenarios, workers=args.workers, groups=groups)
    return 0


def _cmd_sensitivity(args: argparse.Namespace) -> int:
    from musv.studies.sensitivity import paper_sensitivity

    paper_sensitivity(out=args.out, workers=args.workers)
    return 0


#: Subcommands that live in their own package: name -> (module, help). The
#: module provides ``add_arguments(parser)`` and ``run(args) -> int`` and is
#: imported only to build the parser, so it must stay light to import.
EXTRA_COMMANDS = {
    "sweep": ("musv.studies.sweep.cli", "parameter grids and Monte-Carlo runs on Dask"),
    "priority": ("musv.studies.priority.cli", "score every priority order of a scenario's behaviours"),
    "vessel-sim": ("musv.bridges.mavlink.cli",
                   "a Dolphin-I vessel behind a MAVLink endpoint, as ArduPilot Rover in GUIDED mode"),
    "live": ("musv.bridges.mavlink.live_cli",
             "run a scenario's guidance on live boats over MAVLink (ArduPilot Rover, GUIDED mode)"),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``musv``."""
    parser = argparse.ArgumentParser(
        prog="musv", description="Formation guidance of multiple USVs with NSB / ANSB.")
    parser.add_argument("--version", action="version", version=f"musv {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate one scenario file")
    run.add_argument("scenario", help="scenario file (TOML)")
    run.add_argument("--method", choices=METHODS, help="override the scenario's guidance.method")
    run.add_argument("--out", help="output folder (default results/<name>-<method>/)")
    run.add_argument("--parquet", action="store_true",
                     help="also write the per-step log as log.parquet (needs pyarrow)")
    run.add_argument("--no-animation", action="store_true",
                     help="skip animation.gif / animation.mp4 (the slowest output)")
    run.set_defaults(func=_cmd_run)

    val = sub.add_parser("validate", help="check a scenario file without running it")
    val.add_argument("scenario", help="scenario file (TOML)")
    val.set_defaults(func=_cmd_validate)

    rep = sub.add_parser("reproduce", help="reproduce the paper's Table 3 and figures")
    rep.add_argument("--out", default="results/paper", help="output folder (default results/paper/)")
    rep.add_argument("--scenarios", help="folder of paper scenario files (default: the bundled ones)")
    rep.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")
    rep.add_argument("--only", choices=GROUPS,
                     help="run only the kinematic (Table 3) or the nominal-model (IV.D) experiments")
    rep.set_defaults(func=_cmd_reproduce)

    sen = sub.add_parser("sensitivity", help="rerun the paper's conditions with each "
                         "interpretation varied (the tables of docs/paper-reproduction.md)")
    sen.add_argument("--out", default="results/sensitivity", help="output folder")
    sen.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")
    sen.set_defaults(func=_cmd_sensitivity)

    for name, (module_name, text) in EXTRA_COMMANDS.items():
        try:
            found = importlib.util.find_spec(module_name) is not None
        except ModuleNotFoundError:  # its parent package is absent
            found = False
        if not found:
            continue  # not part of this installation
        module = importlib.import_module(module_name)
        extra = sub.add_parser(name, help=text)
        module.add_arguments(extra)
        extra.set_defaults(func=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``musv`` command."""
    args = build_parser().parse_args(argv)

    def show(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001
        label = "warning" if issubclass(category, MusvWarning) else category.__name__
        print(f"musv: {label}: {message}", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.showwarning = show
        try:
            return int(args.func(args))
        except MusvError as exc:
            print(f"musv: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("musv: interrupted; results written so far are kept", file=sys.stderr)
            return 130


if __name__ == "__main__":
    sys.exit(main())
