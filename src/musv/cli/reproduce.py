"""``musv reproduce``: the paper's experiments, Table 3 and the figures (``docs/paper-reproduction.md``).

Light to import (the ``musv`` parser imports it): :mod:`musv.studies.paper`
is imported inside :func:`run`.
"""

from __future__ import annotations

import argparse

#: The experiment groups ``--only`` takes: :data:`musv.studies.paper.GROUPS`, repeated
#: here so that building the parser imports no NumPy (a test keeps the two equal).
GROUPS = ("kinematic", "nominal")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``musv reproduce``.

    Args:
        parser: the subcommand's parser (filled in place).
    """
    parser.description = (
        "Run the paper's experiments: NSB and ANSB on the kinematic conditions 1-3 (Table 3, "
        "Figs. 7-18) and the four nominal-model cases with Dolphin-I dynamics under PID control "
        "(Figs. 20-27), on a few processes. Writes table3.md, table3.csv, nominal.md, summary.json "
        "(rewritten after each run, so an interrupted reproduction keeps what finished), one run "
        "folder per run and the figures fig07-... to fig27-... See docs/paper-reproduction.md.")
    parser.add_argument("--out", default="results/paper", help="output folder (default results/paper/)")
    parser.add_argument("--scenarios",
                        help="folder of paper scenario files (default: the bundled ones)")
    parser.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")
    parser.add_argument("--only", choices=GROUPS,
                        help="run only the kinematic (Table 3) or the nominal-model (IV.D) experiments")


def run(args: argparse.Namespace) -> int:
    """Run the reproduction; 0."""
    from musv.studies.paper import reproduce

    groups = GROUPS if args.only is None else (args.only,)
    reproduce(out=args.out, scenarios_dir=args.scenarios, workers=args.workers, groups=groups)
    return 0
