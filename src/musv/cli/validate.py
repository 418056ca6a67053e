"""``musv validate SCENARIO``: check a scenario file without running it.

Light to import (the ``musv`` parser imports it): the loader is imported inside :func:`run`.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``musv validate``.

    Args:
        parser: the subcommand's parser (filled in place).
    """
    parser.description = (
        "Read and check a scenario file as musv run would, without simulating: every key and "
        "value, and the checks across fields (starts outside the obstacles, every leg reachable). A "
        "mistake is reported in one line naming the file, the field and what was expected (exit "
        "status 2); a good file gets one line saying what it holds. See docs/scenario-format.md.")
    parser.add_argument("scenario", help="scenario file (TOML)")


def run(args: argparse.Namespace) -> int:
    """Load the scenario and print one line about it; 0 (a malformed file raises, status 2)."""
    from musv.scenario import load_scenario

    s = load_scenario(args.scenario)
    reading = "" if s.guidance.task_set == "per-vessel" else f" (task set {s.guidance.task_set})"
    print(f"{args.scenario}: ok: {s.name}, {s.n_vessels} vessels, {len(s.obstacles)} obstacles, "
          f"method {s.guidance.method.upper()}, priority {' > '.join(s.guidance.stack)}{reading}")
    return 0
