"""Low-level heading and speed control of each vessel (section IV.D, eq. 18).

Heading: PID of eq. 18 (Kp 1.0, Ki 0.001, Kd 1.0) on the shortest-angle heading
error ``wrap_angle(psi_ref - psi)``, output the rudder angle, saturated at the
rudder stop. The gains are the same in degrees or radians (rudder and error
share the angle unit), so the paper's values are used unchanged in radians; the
derivative uses the measured yaw rate (see :mod:`musv.control.pid`). A positive
error (reference to starboard) gives a positive rudder, which turns the vessel
to starboard in eq. 6.

Speed: the speed map of eq. 6 is algebraic, u = f(n) with no lag, so the
voltage must carry the whole operating point. A plain PID ``n = Kp e + Ki int(e dt)``
with the paper's Kp = 2 V/(m/s) settles, for a 1 m/s reference, where
n = 2 (1 - u) V gives u: at 0.23 m/s; Ki = 0.001 closes the gap over hours.
Design used here: the voltage is the inverse speed map of the reference
(feedforward, :func:`~musv.dynamics.nomoto.voltage_for_speed`) plus the eq. 18
PID on the speed error (Kp 2.0, Ki 0.001, Kd 0.001), saturated to the voltage
range, with the anti-windup acting on the total. When the controller's model is
the vessel's, the speed reaches a new reference within a few control cycles and
holds it with no steady-state error; the PID only corrects model error. The
alternative, a velocity-form PID whose output is integrated into the voltage,
would with these gains respond with a time constant of 1 / (Kp du/dn) = 3 s at
0 V to 13 s at 1 m/s.

The measured speed is that of the voltage applied over the last cycle, so at a
reference step the P term adds a one-cycle overshoot (about 6 % of a 0.5 to
1.0 m/s step), which then decays by a factor Kp du/dn (< 0.1 near 1 m/s) per
cycle; the validation table reports it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from musv.compiled import kernel
from musv.control.pid import PIDGains, PIDState, pid_one, pid_step
from musv.dynamics.base import VesselOutputs
from musv.dynamics.nomoto import RUDDER_LIMIT, V_MAX, V_MIN, NomotoParams, voltage_for_speed, voltage_of_speed
from musv.geometry import FloatArray, wrap_angle, wrap_one

#: Heading PID (Kp, Ki, Kd) of IV.D: rudder [rad] per heading error [rad].
PAPER_HEADING_GAINS = (1.0, 0.001, 1.0)
#: Speed PID (Kp, Ki, Kd) of IV.D: voltage [V] per speed error [m/s].
PAPER_SPEED_GAINS = (2.0, 0.001, 0.001)


@dataclass(frozen=True)
class AutopilotConfig:
    """Gains, limits and the vessel model the autopilot assumes.

    Build it with :meth:`for_vessel` so that the output limits match ``params``.

    Attributes:
        params: scalar or stacked (N,) vessel parameters: rudder and voltage
            limits and the speed map used for the feedforward.
        heading: heading PID; output rudder [rad] within +-rudder_limit.
        speed: speed PID; output voltage [V] within the voltage range.
    """

    params: NomotoParams
    heading: PIDGains
    speed: PIDGains

    @classmethod
    def for_vessel(
        cls,
        params: NomotoParams | None = None,
        *,
        heading_gains: tuple[float, float, float] = PAPER_HEADING_GAINS,
        speed_gains: tuple[float, float, float] = PAPER_SPEED_GAINS,
    ) -> AutopilotConfig:
        """Autopilot for vessels with ``params`` (Dolphin-I by default), paper gains by default."""
        p = NomotoParams() if params is None else params
        return cls(
            params=p,
            heading=PIDGains(*heading_gains, output_min=-p.rudder_limit, output_max=p.rudder_limit),
            speed=PIDGains(*speed_gains, output_min=p.voltage_min, output_max=p.voltage_max),
        )


@dataclass(frozen=True)
class AutopilotState:
    """Memory of both loops; the default is the state before the first cycle."""

    heading: PIDState = field(default_factory=PIDState)
    speed: PIDState = field(default_factory=PIDState)


def autopilot_step(
    config: AutopilotConfig,
    heading_ref: ArrayLike,
    speed_ref: ArrayLike,
    vessel: VesselOutputs,
    state: AutopilotState,
    dt: float,
) -> tuple[FloatArray, FloatArray, AutopilotState]:
    """One control cycle (the paper's is dt = 0.1 s) for N vessels.

    Args:
        config: gains, limits and speed map.
        heading_ref: desired heading (N,) [rad], e.g. eq. 7 of the guidance velocity.
        speed_ref: desired speed (N,) [m/s].
        vessel: measured outputs (heading (N,) [rad], speed (N,) [m/s],
            yaw_rate (N,) [rad/s]).
        state: state returned by the previous call (``AutopilotState()`` at first).
        dt: control step [s].

    Returns:
        ``(rudder, voltage, new_state)``: rudder angle (N,) [rad] and
        propeller voltage (N,) [V], both saturated, and the next state.
    """
    heading_error = wrap_angle(np.asarray(heading_ref, dtype=float) - vessel.heading)
    rudder, heading_state = pid_step(
        config.heading,
        state.heading,
        heading_error,
        dt,
        measurement=vessel.heading,
        measurement_rate=vessel.yaw_rate,
    )
    speed_ref = np.asarray(speed_ref, dtype=float)
    voltage, speed_state = pid_step(
        config.speed,
        state.speed,
        speed_ref - vessel.speed,
        dt,
        measurement=vessel.speed,
        feedforward=voltage_for_speed(config.params, speed_ref),
    )
    return rudder, voltage, AutopilotState(heading=heading_state, speed=speed_state)


# Columns of the compiled autopilot's memory (:func:`autopilot_one`), one row per vessel.
HEADING_INTEGRAL, SPEED_INTEGRAL, LAST_SPEED = range(3)


@kernel(inline="always")
def autopilot_one(p: np.ndarray, heading_gains: np.ndarray, speed_gains: np.ndarray, memory: np.ndarray,
                  heading_ref: float, speed_ref: float, heading: float, speed: float, yaw_rate: float,
                  dt: float) -> tuple[float, float]:
    """:func:`autopilot_step` of one vessel, for compiled loops; returns ``(rudder, voltage)``.

    Args:
        p: the vessel's row of :func:`musv.dynamics.nomoto.params_table` (limits, speed map).
        heading_gains: (3,) (Kp, Ki, Kd) of the heading loop.
        speed_gains: (3,) (Kp, Ki, Kd) of the speed loop.
        memory: (3,) the integrals and the last measured speed (NaN before the first
            cycle), updated in place.
        heading_ref: the heading reference [rad].
        speed_ref: the speed reference [m/s].
        heading: the measured heading [rad].
        speed: the measured speed [m/s].
        yaw_rate: the measured yaw rate [rad/s].
        dt: control step [s].
    """
    error = wrap_one(heading_ref - heading)
    rudder, memory[HEADING_INTEGRAL] = pid_one(
        heading_gains[0], heading_gains[1], heading_gains[2], -p[RUDDER_LIMIT], p[RUDDER_LIMIT],
        memory[HEADING_INTEGRAL], error, yaw_rate, 0.0, dt)
    last = memory[LAST_SPEED]
    rate = 0.0 if math.isnan(last) else (speed - last) / dt
    voltage, memory[SPEED_INTEGRAL] = pid_one(
        speed_gains[0], speed_gains[1], speed_gains[2], p[V_MIN], p[V_MAX], memory[SPEED_INTEGRAL],
        speed_ref - speed, rate, voltage_of_speed(p, speed_ref), dt)
    memory[LAST_SPEED] = speed
    return rudder, voltage
