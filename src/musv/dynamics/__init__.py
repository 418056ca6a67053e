"""Vessel models behind one interface, and the integrators that advance them.

* :class:`NomotoModel`: the Dolphin-I model of eq. 6 (rudder and voltage in).
* :class:`KinematicModel`: a point that moves at its commanded velocity.
* :func:`rk4_step`, :func:`euler_step`: fixed-step integrators.

See :mod:`musv.dynamics.base` for the conventions (array shapes, ``(t, x, u)``,
saturation) and ``python -m musv.dynamics.validation`` for the model checks.
"""

from __future__ import annotations

from musv.dynamics.base import VesselModel, VesselOutputs
from musv.dynamics.integrators import euler_step, rk4_step
from musv.dynamics.kinematic import KinematicModel
from musv.dynamics.nomoto import (
    NomotoModel,
    NomotoParams,
    speed_map,
    stack_params,
    steady_yaw_rate,
    turning_radius,
    voltage_for_speed,
)

__all__ = [
    "KinematicModel",
    "NomotoModel",
    "NomotoParams",
    "VesselModel",
    "VesselOutputs",
    "euler_step",
    "rk4_step",
    "speed_map",
    "stack_params",
    "steady_yaw_rate",
    "turning_radius",
    "voltage_for_speed",
]
