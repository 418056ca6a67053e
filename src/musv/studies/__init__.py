"""Studies built on many runs: the paper's reproduction, its sensitivity, sweeps, priority orders.

* :mod:`musv.studies.paper`: ``musv reproduce`` (Table 3, the nominal-model runs, the figures);
* :mod:`musv.studies.sensitivity`: ``musv sensitivity``;
* :mod:`musv.studies.sweep`: ``musv sweep``, parameter grids and Monte-Carlo runs on Dask;
* :mod:`musv.studies.priority`: ``musv priority``, every priority order of a scenario's behaviours.

Nothing is imported here.
"""
