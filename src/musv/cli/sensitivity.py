"""``musv sensitivity``: the paper's cases rerun with each interpretation changed in turn.

Light to import (the ``musv`` parser imports it): :mod:`musv.studies.sensitivity`
is imported inside :func:`run`.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``musv sensitivity``.

    Args:
        parser: the subcommand's parser (filled in place).
    """
    parser.description = (
        "Rerun the paper's kinematic conditions with one interpretation of what the paper leaves "
        "open changed at a time (r_c, r_f, pentagon size, safe distance, arrival tolerance, "
        "moving-vessel compensation, projection, inter-vessel rule, condition 3's obstacle), and "
        "the nominal-model ANSB cases with the speed reference changed. Writes sensitivity.md and "
        "sensitivity.csv, the tables of docs/paper-reproduction.md.")
    parser.add_argument("--out", default="results/sensitivity",
                        help="output folder (default results/sensitivity/)")
    parser.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")


def run(args: argparse.Namespace) -> int:
    """Run every variation; 0."""
    from musv.studies.sensitivity import paper_sensitivity

    paper_sensitivity(out=args.out, workers=args.workers)
    return 0
