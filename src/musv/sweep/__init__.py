"""Parameter sweeps: grids and random perturbations around a base scenario, run on Dask.

``musv sweep SWEEP.toml`` expands a sweep file (:mod:`musv.sweep.spec`) into
runs (:mod:`musv.sweep.design`, pure and reproducible), runs them on a Dask
``LocalCluster`` or an existing Dask cluster (:mod:`musv.sweep.run`), streams
one row per finished run to ``runs.csv`` so that an interrupted sweep resumes
(:mod:`musv.sweep.table`), and summarises and plots the outcome against every
swept parameter (:mod:`musv.sweep.table`, :mod:`musv.sweep.plots`). The file
format and the outputs are described in ``docs/sweeps.md``.

This package is imported by the command line to build its parser, so it
imports nothing heavy itself: the names below are loaded on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

#: Public name -> module that defines it (loaded lazily; see the module docstring).
_EXPORTS = {
    "SweepSpec": "musv.sweep.spec",
    "SweepError": "musv.sweep.spec",
    "load_sweep": "musv.sweep.spec",
    "parse_sweep": "musv.sweep.spec",
    "RunSettings": "musv.sweep.design",
    "plan_run": "musv.sweep.design",
    "plan_runs": "musv.sweep.design",
    "apply_settings": "musv.sweep.design",
    "run_sweep": "musv.sweep.run",
    "SweepOutcome": "musv.sweep.run",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'musv.sweep' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
