"""Kinematic point model: the position integrates the commanded velocity directly.

This is the vessel of the paper's kinematic runs (IV.A-C): no inertia, no
turning limit, heading and speed change the instant they are commanded. The
command is the velocity in polar form, ``("heading", "speed")`` [rad, m/s],
which is exactly what guidance hands to the Nomoto model's autopilot, so a
simulator can switch models without changing its guidance side. The state is
``("x", "y")`` [m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from musv.dynamics.base import VesselOutputs, as_parameter, check_step, fleet_arrays
from musv.exceptions import ModelParameterError
from musv.geometry import FloatArray, wrap_angle


@dataclass(frozen=True)
class KinematicModel:
    """Fleet of kinematic points (see :class:`musv.dynamics.base.VesselModel`).

    Attributes:
        max_speed: speed cap [m/s], a float or (N,) per vessel. No cap by
            default: the paper's kinematic runs sail at the planned speed even
            where it exceeds v_max (Table 3, NSB up to 2.85 m/s).
    """

    max_speed: float | FloatArray = math.inf

    state_names: ClassVar[tuple[str, ...]] = ("x", "y")
    command_names: ClassVar[tuple[str, ...]] = ("heading", "speed")

    def __post_init__(self) -> None:
        """Store the speed cap as a float or a read-only array, and check it."""
        object.__setattr__(self, "max_speed", as_parameter(self.max_speed))
        cap = np.asarray(self.max_speed)
        if cap.ndim > 1 or not np.all(cap > 0):
            raise ModelParameterError(
                f"max_speed: expected a value > 0 [m/s] (inf: no cap) or an (N,) array, got {cap}"
            )

    def initial_state(
        self, positions: ArrayLike, headings: ArrayLike, speeds: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """Positions as the state, ``(headings, speeds)`` as the held command.

        Args:
            positions: (N, 2) [m].
            headings: (N,) [rad].
            speeds: (N,) [m/s], clipped to ``[0, max_speed]``.

        Returns:
            ``(x0, u0)``: state (N, 2) and applied command (N, 2).
        """
        p, psi, u = fleet_arrays(positions, headings, speeds)
        return p.copy(), np.column_stack(self._clip(np.column_stack([psi, u])))

    def derivative(self, t: float, x: FloatArray, u: FloatArray) -> FloatArray:
        """Velocity ``(u cos psi, u sin psi)`` (N, 2) [m/s] of the command (N, 2) [rad, m/s]."""
        heading, speed = self._clip(u)
        return np.column_stack([speed * np.cos(heading), speed * np.sin(heading)])

    def saturate(self, command: ArrayLike, previous: FloatArray, dt: float) -> FloatArray:
        """Wrap the heading and clip the speed to ``[0, max_speed]``; no rate limits.

        Args:
            command: requested (N, 2) ``(heading [rad], speed [m/s])``.
            previous: applied command of the last step (N, 2); unused (no actuator dynamics).
            dt: control step [s].

        Returns:
            Applied command (N, 2).
        """
        check_step(dt)
        return np.column_stack(self._clip(command))

    def outputs(self, x: FloatArray, u: FloatArray) -> VesselOutputs:
        """Position from the state; heading and speed are the applied command; yaw rate 0.

        Args:
            x: state (N, 2) [m].
            u: applied command (N, 2) [rad, m/s].
        """
        heading, speed = self._clip(u)
        return VesselOutputs(
            position=np.asarray(x, dtype=float).copy(),
            heading=heading,
            speed=speed,
            yaw_rate=np.zeros_like(speed),
        )

    def _clip(self, u: ArrayLike) -> tuple[FloatArray, FloatArray]:
        c = np.asarray(u, dtype=float)
        return wrap_angle(c[:, 0]), np.clip(c[:, 1], 0.0, self.max_speed)
