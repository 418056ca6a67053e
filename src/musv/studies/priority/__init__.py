"""Behaviour priority analysis: the paper's vector-graph method as a tool (II.B, Figs. 2-3).

``musv priority SCENARIO`` enumerates every priority order of the scenario's
behaviours, compares their fusions at states of a reference run (the vector
graphs of Figs. 2-3 beside the engine's own plan), simulates every order and
the weighted-sum baseline over the whole mission, and ranks them; see
``docs/priority.md``.

Modules:

* :mod:`musv.studies.priority.orders`: the orders, the checks, :class:`Candidate` (pure Python).
* :mod:`musv.studies.priority.vector_graph`: the instantaneous analysis.
* :mod:`musv.studies.priority.analysis`: whole runs, scores, ranking, recommendation.
* :mod:`musv.studies.priority.figures`, :mod:`musv.studies.priority.report`: the graphs and files.
* :mod:`musv.cli.priority`: the subcommand.

This package is imported by the ``musv`` parser, so it stays light: the
numerical modules load on first use of the names below.
"""

from __future__ import annotations

import importlib
from typing import Any

from musv.studies.priority.orders import (
    MAX_BEHAVIOURS,
    MIN_BEHAVIOURS,
    Candidate,
    PriorityError,
    candidate_orders,
    candidates,
    validate_behaviours,
)

_LAZY = {
    "analyse": "musv.studies.priority.analysis",
    "PriorityAnalysis": "musv.studies.priority.analysis",
    "RankedRun": "musv.studies.priority.analysis",
    "Recommendation": "musv.studies.priority.analysis",
    "RunScore": "musv.studies.priority.analysis",
    "Settings": "musv.studies.priority.analysis",
    "rank_runs": "musv.studies.priority.analysis",
    "recommend": "musv.studies.priority.analysis",
    "score_run": "musv.studies.priority.analysis",
    "InstantFusion": "musv.studies.priority.vector_graph",
    "angle_deg": "musv.studies.priority.vector_graph",
    "instantaneous": "musv.studies.priority.vector_graph",
    "vector_graph_fusion": "musv.studies.priority.vector_graph",
    "plot_vector_graph": "musv.studies.priority.figures",
    "write_outputs": "musv.studies.priority.report",
}

__all__ = [
    "MAX_BEHAVIOURS",
    "MIN_BEHAVIOURS",
    "Candidate",
    "PriorityError",
    "candidate_orders",
    "candidates",
    "validate_behaviours",
    *sorted(_LAZY),
]


def __getattr__(name: str) -> Any:
    """Load the numerical parts of the API on first use (PEP 562)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
