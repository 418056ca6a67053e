"""``musv sweep SWEEP.toml``: the command line of :mod:`musv.studies.sweep`.

Imported by ``musv.cli`` to build its parser, so this module imports only the
standard library at the top; the engine, NumPy, matplotlib and Dask are
imported inside :func:`run`.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def _count(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text}")
    return value


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``musv sweep``."""
    parser.description = ("Run a grid of parameter values and random perturbations around a base "
                          "scenario on Dask, one row per run in OUT/runs.csv as runs finish; a rerun "
                          "resumes. See docs/sweeps.md.")
    parser.add_argument("sweep", help="sweep file (TOML)")
    parser.add_argument("--out", help="output folder (default results/sweeps/<name>/)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_count, default=None,
                       help="worker processes of the local Dask cluster (default 2); 0 runs in this "
                            "process without Dask")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on an existing Dask cluster, e.g. tcp://HOST:8786 (its workers "
                            "need the same musv installed)")
    parser.add_argument("--restart", action="store_true",
                        help="discard the results already in the output folder and start over")
    parser.add_argument("--limit", type=_count, metavar="N",
                        help="run at most N of the missing runs, then stop (rerun to continue)")
    parser.add_argument("--batch", type=_positive, metavar="N",
                        help="runs per Dask task (default: about ten tasks per worker thread, at most 10)")
    parser.add_argument("--no-plots", action="store_true", help="write the table and summary only")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--dry-run", action="store_true",
                      help="check the sweep file and show what would run, without running")
    mode.add_argument("--report-only", action="store_true",
                      help="rewrite summary.md and the plots from runs.csv without running")
    mode.add_argument("--replay", type=_count, metavar="RUN_ID",
                      help="rerun one run here and write its log and figures to OUT/replay-RUN_ID/")


def run(args: argparse.Namespace) -> int:
    """Run ``musv sweep``; 0 when done, 1 when runs were lost by the cluster (rerun to retry)."""
    from musv.studies.sweep.run import describe, replay, report_only, run_sweep
    from musv.studies.sweep.spec import load_sweep

    spec = load_sweep(args.sweep)
    out = Path(args.out) if args.out else Path("results") / "sweeps" / spec.name
    if args.dry_run:
        print(describe(spec))
        return 0
    if args.report_only:
        for path in report_only(spec, out, plots=not args.no_plots):
            print(f"wrote {path}")
        return 0
    if args.replay is not None:
        target = out / f"replay-{args.replay}"
        m = replay(spec, args.replay, target)
        state = "arrived" if m.completed else "time limit"
        print(f"run {args.replay} ({m.method.upper()}): {state}; sailing time {m.sailing_time_s:.0f} s, "
              f"closest vessels {m.min_inter_vessel_distance_m:.2f} m, obstacle clearance "
              f"{m.min_obstacle_clearance_m:.2f} m, formation RMS {m.formation_rms_error_m:.2f} m")
        print(f"results in {target}/")
        return 0
    outcome = run_sweep(spec, out, scheduler=args.scheduler,
                        workers=2 if args.workers is None else args.workers, restart=args.restart,
                        limit=args.limit, batch=args.batch, plots=not args.no_plots)
    rate = f" ({100 * outcome.successes / outcome.done:.0f} %)" if outcome.done else ""
    print(f"sweep {spec.name}: {outcome.done}/{outcome.total} runs done, {outcome.successes} "
          f"successful{rate}; {outcome.ran} run in {outcome.elapsed_s:.1f} s")
    print(f"table {out / 'runs.csv'}, summary {out / 'summary.md'}"
          + ("" if args.no_plots else f", plots {out / 'plots'}/"))
    if outcome.lost:
        print(f"{outcome.lost} run(s) did not finish (see the 'lost:' lines); rerun to retry them")
        return 1
    if not outcome.complete:
        print(f"{outcome.total - outcome.done} run(s) left; rerun the same command to continue")
    return 0
