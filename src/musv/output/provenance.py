"""Where a run's outputs came from: the musv that made them, when, and from which scenario.

``metrics.json`` carries it under ``"provenance"`` and the report's footer
states it, so that a result found later can be traced to the code and the
input that produced it.
"""

from __future__ import annotations

import datetime
import hashlib
import platform
import subprocess
from pathlib import Path
from typing import TYPE_CHECKING

import numba
import numpy as np

from musv import __version__

if TYPE_CHECKING:
    from musv.scenario.schema import Scenario

#: The package's source folder (a git checkout's ``src/musv``, or site-packages).
SOURCE = Path(__file__).resolve().parents[1]


def source_revision() -> str:
    """The git revision of the musv source, ``+`` marking uncommitted changes; ``unknown`` outside git."""
    try:
        done = subprocess.run(["git", "describe", "--always", "--dirty=+"], capture_output=True, text=True,
                              cwd=SOURCE, check=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return done.stdout.strip() or "unknown"


def scenario_digest(scenario: Scenario) -> str:
    """SHA-256 of the scenario file's bytes; of the scenario's ``repr`` if it was built in code."""
    if scenario.source is not None and Path(scenario.source).is_file():
        return hashlib.sha256(Path(scenario.source).read_bytes()).hexdigest()
    return hashlib.sha256(repr(scenario).encode()).hexdigest()


def provenance(scenario: Scenario) -> dict[str, str]:
    """The provenance of a run of ``scenario`` made now (see the module docstring)."""
    return {
        "musv_version": __version__,
        "musv_revision": source_revision(),
        "made_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "scenario": scenario.name,
        "scenario_file": scenario.source or "(built in code)",
        "scenario_sha256": scenario_digest(scenario),
        "method": scenario.guidance.method,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "platform": platform.platform(),
    }
