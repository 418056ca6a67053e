"""``musv validate SCENARIO...``: check scenario files without running them.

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
        "Read and check scenario files as musv run would, without simulating: every key and "
        "value, and the checks across fields (starts outside the obstacles, every leg reachable). A "
        "mistake is reported in one line naming the file, the field and what was expected; a good "
        "file gets one line saying what it holds. Every file is checked; the exit status is 2 if "
        "any had a mistake. See docs/scenario-format.md.")
    parser.add_argument("scenario", nargs="+", help="scenario files (TOML)")


def run(args: argparse.Namespace) -> int:
    """Load each scenario and print one line about it; 0, or 2 if any file had a mistake."""
    import sys

    from musv.exceptions import ScenarioError
    from musv.scenario import load_scenario

    status = 0
    for path in args.scenario:
        try:
            s = load_scenario(path)
        except ScenarioError as exc:
            print(f"musv: error: {exc}", file=sys.stderr)
            status = 2
            continue
        reading = "" if s.guidance.task_set == "per-vessel" else f" (task set {s.guidance.task_set})"
        obstacles = f"{len(s.obstacles)} obstacle{'' if len(s.obstacles) == 1 else 's'}"
        route = ""
        if s.path is not None:
            start, end = s.path_progress()
            laps = f", {s.path.laps} lap{'' if s.path.laps == 1 else 's'}" if s.path.is_closed else ""
            route = f", path: {s.path.kind}, {end - start:.0f} m to sail{laps}"
        vessels = f"{s.n_vessels} vessel{'' if s.n_vessels == 1 else 's'}"
        print(f"{path}: ok: {s.name}, {vessels}, {obstacles}{route}, method {s.guidance.method.upper()}, "
              f"priority {' > '.join(s.guidance.stack)}{reading}")
    return status
