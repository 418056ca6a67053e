"""The interface every vessel model implements (:class:`VesselModel`).

Conventions shared by all models
--------------------------------
* Arrays are stacked per vessel along axis 0: a state ``x`` is ``(N, n_x)``, a
  command ``u`` is ``(N, n_u)``; column meanings are the model's
  ``state_names`` and ``command_names``. Frame and angle units follow
  :mod:`musv.geometry` (x forward, y starboard, heading from +x toward +y,
  radians).
* Every dynamic function takes ``(t, x, u)`` in that order: time [s], state,
  command. Parameters live on the model object, so ``model.derivative`` can be
  handed to :func:`musv.dynamics.integrators.rk4_step` as it is. Models never
  integrate; the command is held constant over a step (zero-order hold, as a
  sampled controller produces it).
* Saturation: amplitude limits (rudder stop, voltage range, speed cap) need no
  memory and are applied inside ``derivative`` and ``outputs`` as well, so no
  command can drive a model outside its envelope. Rate limits need the previous
  command and live in ``saturate``, which also applies the amplitude limits and
  returns the command actually applied. Feed that applied command to
  ``derivative``, ``outputs`` and the next ``saturate`` call.
* Outputs depend on the applied command as well as on the state: in eq. 6 the
  speed is an algebraic function of the propeller voltage, not a state, and the
  kinematic model's heading and speed are its command.

A simulator loop, identical for every model::

    x, u = model.initial_state(positions, headings, speeds)
    for k in range(steps):
        measured = model.outputs(x, u)
        command = ...  # from the guidance, through an autopilot for NomotoModel
        u = model.saturate(command, u, dt)
        x = rk4_step(model.derivative, k * dt, x, u, dt)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from musv.exceptions import ModelParameterError
from musv.geometry import FloatArray


@dataclass(frozen=True)
class VesselOutputs:
    """What the vessels' sensors report: the input of guidance and autopilot.

    Attributes:
        position: (N, 2) [m] ``(x, y)``.
        heading: (N,) [rad], wrapped to ``(-pi, pi]``.
        speed: (N,) [m/s] longitudinal speed.
        yaw_rate: (N,) [rad/s], positive turning from +x toward +y.
    """

    position: FloatArray
    heading: FloatArray
    speed: FloatArray
    yaw_rate: FloatArray


class VesselModel(Protocol):
    """A fleet of N vessels sharing one model (parameters may differ per vessel)."""

    # Read-only members, so that a model may keep them as class variables.
    @property
    def state_names(self) -> tuple[str, ...]:
        """Column names of the state ``x`` (N, n_x)."""
        ...

    @property
    def command_names(self) -> tuple[str, ...]:
        """Column names of the command ``u`` (N, n_u)."""
        ...

    def initial_state(
        self, positions: ArrayLike, headings: ArrayLike, speeds: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """State at rest on a straight course, and the command that holds it.

        Args:
            positions: (N, 2) [m].
            headings: (N,) [rad].
            speeds: (N,) [m/s]; limited to what the model can hold.

        Returns:
            ``(x0, u0)``: state (N, n_x) and applied command (N, n_u).
        """
        ...

    def derivative(self, t: float, x: FloatArray, u: FloatArray) -> FloatArray:
        """``dx/dt`` (N, n_x) at time ``t`` [s] for state ``x`` and command ``u``."""
        ...

    def saturate(self, command: ArrayLike, previous: FloatArray, dt: float) -> FloatArray:
        """Command actually applied (N, n_u), given the previous applied one and step ``dt`` [s]."""
        ...

    def outputs(self, x: FloatArray, u: FloatArray) -> VesselOutputs:
        """Measured position, heading, speed and yaw rate for state ``x`` under command ``u``."""
        ...


def fleet_arrays(
    positions: ArrayLike, headings: ArrayLike, speeds: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Check and convert the arguments of ``initial_state``.

    Raises:
        ModelParameterError: wrong shapes or non-finite values.
    """
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ModelParameterError(f"positions: expected shape (N, 2) [m], got {p.shape}")
    arrays = {"positions": p}
    for name, value in (("headings", headings), ("speeds", speeds)):
        a = np.asarray(value, dtype=float)
        if a.shape != (p.shape[0],):
            raise ModelParameterError(f"{name}: expected shape ({p.shape[0]},), got {a.shape}")
        arrays[name] = a
    for name, a in arrays.items():
        if not np.all(np.isfinite(a)):
            raise ModelParameterError(f"{name}: expected finite values, got {a}")
    return arrays["positions"], arrays["headings"], arrays["speeds"]


def as_parameter(value: ArrayLike) -> float | FloatArray:
    """A parameter as a float, or as a read-only float array if it has one value per vessel.

    Lists become arrays so that arithmetic broadcasts; read-only keeps frozen
    dataclasses frozen.
    """
    a = np.array(value, dtype=float)
    if a.ndim == 0:
        return float(a)
    a.setflags(write=False)
    return a


def check_step(dt: float) -> None:
    """Raise :class:`ModelParameterError` unless ``dt`` is a finite step > 0 [s]."""
    if not (np.isfinite(dt) and dt > 0):
        raise ModelParameterError(f"dt: expected a finite step > 0 [s], got {dt}")
