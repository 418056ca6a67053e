"""A pure, vectorised PID step (the control law of eq. 18).

``w = Kp e + Ki int(e dt) + Kd de/dt`` with three implementation choices:

* Derivative on the measurement, not on the error: de/dt = d(ref)/dt - dm/dt,
  and the reference part is dropped. Guidance re-plans every control cycle, and
  a heading reference from eq. 7 can jump by tens of degrees between cycles; on
  the error, Kd = 1 s at dt = 0.1 s would turn a 10 deg jump into a 100 deg
  rudder kick. The measurement is continuous, so it gives no kick. The rate
  is the measured one when given (a gyro's yaw rate: exact, no lag, no
  wrap-around at +-180 deg), else a backward difference of the measurement;
  on the first call there is no previous measurement and the term is zero.
* Anti-windup by conditional integration (clamping): the integral is not
  updated while the output is saturated and the error would push it further
  into saturation. Back-calculation needs a tracking time constant the paper
  does not give; clamping needs no tuning and keeps the integral bounded
  through arbitrarily long saturation (a rudder held hard over in a large turn,
  a voltage held at its top while guidance asks for more than the top speed).
* A feedforward term is added before saturation, so the limits and the
  anti-windup act on the total output (used by the speed controller).

The integral is stored as the integral *term* (Ki int(e dt), output units), so
a change of Ki does not make the output jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike

from musv.compiled import kernel
from musv.dynamics.base import as_parameter, check_step
from musv.exceptions import ModelParameterError
from musv.geometry import FloatArray

Gain = float | FloatArray


@dataclass(frozen=True)
class PIDGains:
    """Gains and output limits; each a float or an (N,) array per vessel.

    Attributes:
        kp: proportional gain [output/error].
        ki: integral gain [output/(error s)].
        kd: derivative gain [output s/error].
        output_min: lower output limit [output units].
        output_max: upper output limit [output units].

    Raises:
        ModelParameterError: a gain is negative or not finite, or the limits
            are NaN or not ordered.
    """

    kp: Gain
    ki: Gain
    kd: Gain
    output_min: Gain = -math.inf
    output_max: Gain = math.inf

    def __post_init__(self) -> None:
        """Store each gain as a float or a read-only array, and check them all."""
        for f in fields(self):
            object.__setattr__(self, f.name, as_parameter(getattr(self, f.name)))
        v = {f.name: np.asarray(getattr(self, f.name)) for f in fields(self)}
        for name in ("kp", "ki", "kd"):
            if not np.all(np.isfinite(v[name]) & (v[name] >= 0)):
                raise ModelParameterError(f"{name}: expected a finite gain >= 0, got {v[name]}")
        if not np.all(v["output_min"] < v["output_max"]):
            raise ModelParameterError(
                f"output_min, output_max: expected output_min < output_max, "
                f"got {v['output_min']} and {v['output_max']}"
            )


@dataclass(frozen=True)
class PIDState:
    """Memory of a PID between calls; the default is the state before the first call.

    Attributes:
        integral: integral term Ki int(e dt) [output units], float or (N,).
        previous_measurement: measurement of the last call, (N,); None before the first.
    """

    integral: Gain = 0.0
    previous_measurement: FloatArray | None = None


def pid_step(
    gains: PIDGains,
    state: PIDState,
    error: ArrayLike,
    dt: float,
    *,
    measurement: ArrayLike,
    measurement_rate: ArrayLike | None = None,
    feedforward: ArrayLike = 0.0,
) -> tuple[FloatArray, PIDState]:
    """One control cycle of eq. 18 for N loops at once.

    Args:
        gains: gains and output limits.
        state: state returned by the previous call (``PIDState()`` at first).
        error: reference minus measurement, (N,) [error units].
        dt: control step [s].
        measurement: measured value, (N,) [error units].
        measurement_rate: measured time derivative of ``measurement``, (N,)
            [error units/s]; if None it is a backward difference.
        feedforward: added to the output before saturation, (N,) or scalar
            [output units].

    Returns:
        ``(output, new_state)``: saturated output (N,) [output units] and the
        state for the next call.
    """
    check_step(dt)
    e = np.asarray(error, dtype=float)
    m = np.asarray(measurement, dtype=float)
    if measurement_rate is not None:
        rate = np.asarray(measurement_rate, dtype=float)
    elif state.previous_measurement is None:
        rate = np.zeros_like(m)
    else:
        rate = (m - state.previous_measurement) / dt
    base = np.asarray(feedforward, dtype=float) + gains.kp * e - gains.kd * rate
    candidate = state.integral + gains.ki * e * dt
    unsaturated = base + candidate
    winding_up = ((unsaturated > gains.output_max) & (e > 0)) | (
        (unsaturated < gains.output_min) & (e < 0)
    )
    integral = np.where(winding_up, state.integral, candidate)
    output = np.clip(base + integral, gains.output_min, gains.output_max)
    return output, PIDState(integral=integral, previous_measurement=m)


@kernel(inline="always")
def pid_one(kp: float, ki: float, kd: float, output_min: float, output_max: float, integral: float,
            error: float, rate: float, feedforward: float, dt: float) -> tuple[float, float]:
    """:func:`pid_step` of one loop, for compiled loops: the same arithmetic in the same order.

    Args:
        kp: proportional gain.
        ki: integral gain.
        kd: derivative gain.
        output_min: lower output limit.
        output_max: upper output limit.
        integral: the integral term so far [output units].
        error: reference minus measurement.
        rate: the measurement's time derivative (zero where there is none yet).
        feedforward: added before saturation [output units].
        dt: control step [s].

    Returns:
        ``(output, integral)``: the saturated output and the integral term for the next call.
    """
    base = feedforward + kp * error - kd * rate
    candidate = integral + ki * error * dt
    unsaturated = base + candidate
    winding_up = (unsaturated > output_max and error > 0.0) or (unsaturated < output_min and error < 0.0)
    kept = integral if winding_up else candidate
    return min(max(base + kept, output_min), output_max), kept
