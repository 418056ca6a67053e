"""Parameter sweeps: grids and random perturbations around a base scenario, run on Dask.

``musv sweep SWEEP.toml`` expands a sweep file (:mod:`musv.studies.sweep.spec`) into
runs (:mod:`musv.studies.sweep.design`, pure and reproducible), runs them on a Dask
``LocalCluster`` or an existing Dask cluster (:mod:`musv.studies.sweep.run`), streams
one row per finished run to ``runs.csv`` so that an interrupted sweep resumes
(:mod:`musv.studies.sweep.table`), and summarises and plots the outcome against every
swept parameter (:mod:`musv.studies.sweep.table`, :mod:`musv.studies.sweep.plots`). The file
format and the outputs are described in ``docs/sweeps.md``.

The command line (:mod:`musv.cli.sweep`) loads it only when a sweep runs, and it
imports nothing heavy itself: the names below are loaded on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

#: Public name -> module that defines it (loaded lazily; see the module docstring).
_EXPORTS = {
    "SweepSpec": "musv.studies.sweep.spec",
    "SweepError": "musv.studies.sweep.spec",
    "load_sweep": "musv.studies.sweep.spec",
    "parse_sweep": "musv.studies.sweep.spec",
    "RunSettings": "musv.studies.sweep.design",
    "plan_run": "musv.studies.sweep.design",
    "plan_runs": "musv.studies.sweep.design",
    "apply_settings": "musv.studies.sweep.design",
    "run_sweep": "musv.studies.sweep.run",
    "SweepOutcome": "musv.studies.sweep.run",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'musv.studies.sweep' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
