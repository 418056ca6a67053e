"""Behaviours as tasks (section III): one class per module, found by ``kind``.

Every module of this package is imported here so that each :class:`Task`
subclass registers itself; adding a behaviour means adding a module with one
class, its ``Data`` and its compiled ``level`` (:mod:`musv.tasks.base`); the
engine (:mod:`musv.engine`) needs no change. A behaviour defined elsewhere
registers itself the same way, when its module is imported.
"""

from __future__ import annotations

import importlib
import pkgutil

from musv.tasks.base import TASK_TYPES, Task
from musv.tasks.gains import ConstantGain, GainLaw, OnsetGain, SoftSaturationGain

for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")

from musv.tasks.avoidance import INTER_VESSEL_RULES, CollisionAvoidance, avoids  # noqa: E402
from musv.tasks.barycentre import BarycentreFormation  # noqa: E402
from musv.tasks.formation import CooperativeFormation, formation_centre  # noqa: E402
from musv.tasks.target import TargetReaching  # noqa: E402

__all__ = [
    "INTER_VESSEL_RULES",
    "TASK_TYPES",
    "BarycentreFormation",
    "CollisionAvoidance",
    "ConstantGain",
    "CooperativeFormation",
    "GainLaw",
    "OnsetGain",
    "SoftSaturationGain",
    "TargetReaching",
    "Task",
    "avoids",
    "formation_centre",
]
