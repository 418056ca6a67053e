"""``musv priority SCENARIO``: rank every priority order of a scenario's behaviours.

Light to import (the ``musv`` parser imports it to build its subcommands):
only the standard library and :mod:`musv.studies.priority.orders` at the top; NumPy,
matplotlib and the engine are imported inside :func:`run`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from musv.studies.priority.orders import DEFAULT_PIN, MAX_BEHAVIOURS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``musv priority``.

    Args:
        parser: the subcommand's parser (filled in place).
    """
    parser.description = (
        "Enumerate every priority order of the scenario's behaviours (its guidance.priority, "
        f"2 to {MAX_BEHAVIOURS}), compare their fusions at states sampled along a run of the "
        "scenario's own order (the paper's vector graphs, II.B and Figs. 2-3), simulate each "
        "order and the weighted-sum baseline over the whole mission, and rank them.")
    parser.add_argument("scenario", help="scenario file (TOML)")
    parser.add_argument("--out", help="output folder (default results/priority/<scenario name>/)")
    pin = parser.add_mutually_exclusive_group()
    pin.add_argument("--pin", metavar="KIND", default=None,
                     help=f"behaviour kept on top of every order (default {DEFAULT_PIN}, when the "
                          "scenario has it: an order that may run into obstacles is no candidate)")
    pin.add_argument("--no-pin", action="store_true", help="rank all k! orders, pinning nothing")
    parser.add_argument("--workers", type=int, default=2,
                        help="parallel processes for the whole runs (default 2; 1: in this process)")
    parser.add_argument("--vessel", type=int, default=1,
                        help="vessel drawn in the vector graphs, 1-based (default 1, USV 1)")
    parser.add_argument("--samples", type=int, default=11,
                        help="states sampled along the reference run, the first at t = 0 (default 11)")
    parser.add_argument("--max-time", type=float, default=None, metavar="S",
                        help="time limit of every run [s] (default the scenario's max_time_s)")
    parser.add_argument("--min-separation", type=float, default=None, metavar="M",
                        help="two vessels closer than this [m] make an order unsafe "
                             "(default half the inter-vessel safe distance)")
    parser.add_argument("--form-tolerance", type=float, default=None, metavar="M",
                        help="formed up while every vessel is this close [m] to its formation "
                             "point (default 10%% of the formation radius, at least the arrival "
                             "tolerance)")
    parser.add_argument("--formation-weight", type=float, default=1.0, metavar="W",
                        help="score = sailing time + W x formation IAE / formation radius "
                             "(default 1)")


def run(args: argparse.Namespace) -> int:
    """Run the analysis, write the files, print the table and the recommendation.

    Returns:
        0. User mistakes raise :class:`musv.exceptions.MusvError` subclasses,
        which ``musv``'s ``main`` prints as one line.
    """
    from musv.scenario import load_scenario
    from musv.studies.priority.analysis import Settings, analyse
    from musv.studies.priority.report import ranking_table_md, write_outputs

    scenario = load_scenario(args.scenario)
    settings = Settings.for_scenario(
        scenario, min_separation_m=args.min_separation, form_up_tolerance_m=args.form_tolerance,
        formation_weight=args.formation_weight, max_time_s=args.max_time)
    pin = None if args.no_pin else (args.pin or DEFAULT_PIN)

    def progress(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    analysis = analyse(scenario, pin=pin, pin_explicit=args.pin is not None, workers=args.workers,
                       vessel=args.vessel - 1, n_samples=args.samples, settings=settings,
                       report=progress)
    out = Path(args.out) if args.out else Path("results") / "priority" / scenario.name
    write_outputs(analysis, out)
    print(ranking_table_md(analysis.ranked), end="")
    print(analysis.recommendation.line)
    print(f"results in {out}/")
    return 0
