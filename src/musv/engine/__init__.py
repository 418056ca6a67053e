"""The guidance engine: the NSB / ANSB law for batches of fleets, compiled with Numba.

* :mod:`musv.engine.plan`: one step for every vessel of every fleet (the
  per-vessel stack, eq. 8; fusion, eq. 4; the speed bound; eq. 7).
* :mod:`musv.engine.neighbours`: the grid that finds nearby vessels in large fleets.
* :mod:`musv.engine.batch`: fleets packed into arrays (:class:`Batch`),
  :func:`plan`, the memory carried between steps, and a :class:`Workspace`
  to reuse arrays from step to step.
* :mod:`musv.engine.runs`: many kinematic runs to arrival, stepped in compiled
  code (Monte-Carlo studies).
"""

from musv.engine.batch import Batch, Memory, Plan, Workspace, plan

__all__ = ["Batch", "Memory", "Plan", "Workspace", "plan"]
