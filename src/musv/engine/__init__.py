"""The guidance engine: the NSB / ANSB law for batches of fleets, compiled with Numba.

* :mod:`musv.engine.groups`: the engine's data in named groups (the world,
  the stack, the memory, the outputs).
* :mod:`musv.engine.plan`: one step for every vessel of every fleet, generic
  over the registered behaviours (:mod:`musv.tasks`): eq. 8 by each
  behaviour, fusion (eq. 4) and the speed bound (:mod:`musv.nsb.stack`), eq. 7.
* :mod:`musv.engine.batch`: fleets packed into arrays (:class:`Batch`),
  :func:`plan`, and a :class:`Workspace` to reuse arrays from step to step.

The closed loop that steps fleets with it (vessel models, autopilot, drift) is
:mod:`musv.sim`.
"""

from musv.engine.batch import Batch, Plan, Workspace, plan
from musv.engine.groups import Memory

__all__ = ["Batch", "Memory", "Plan", "Workspace", "plan"]
