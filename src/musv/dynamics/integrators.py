"""Fixed-step integrators for ``dx/dt = f(t, x, u)``.

Pure functions: they return the next state and change nothing. The command
``u`` is held constant over the step (zero-order hold), which is what a
controller sampled every ``dt`` applies. States are ``(N, n_x)`` for N vessels;
``f`` returns an array of the same shape.
"""

from __future__ import annotations

from collections.abc import Callable

from musv.geometry import FloatArray

#: ``f(t, x, u) -> dx/dt``: time [s], state (N, n_x), command (N, n_u).
Derivative = Callable[[float, FloatArray, FloatArray], FloatArray]


def euler_step(f: Derivative, t: float, x: FloatArray, u: FloatArray, dt: float) -> FloatArray:
    """One explicit Euler step (first order).

    Exact for the kinematic model (constant velocity over the step); for the
    Nomoto model at dt = 0.1 s its error is over 1000 times that of :func:`rk4_step`
    (see ``python -m musv.dynamics.validation``).

    Args:
        f: derivative function.
        t: time at the start of the step [s].
        x: state (N, n_x).
        u: command (N, n_u), held over the step.
        dt: step [s].

    Returns:
        State (N, n_x) at ``t + dt``.
    """
    return x + dt * f(t, x, u)


def rk4_step(f: Derivative, t: float, x: FloatArray, u: FloatArray, dt: float) -> FloatArray:
    """One classical fourth-order Runge-Kutta step.

    The default for every model: at the paper's 0.1 s step, dt/T = 0.24 for
    Dolphin-I and RK4 follows the yaw dynamics to ~1e-5 of the step response.

    Args:
        f: derivative function.
        t: time at the start of the step [s].
        x: state (N, n_x).
        u: command (N, n_u), held over the step.
        dt: step [s].

    Returns:
        State (N, n_x) at ``t + dt``.
    """
    half = 0.5 * dt
    k1 = f(t, x, u)
    k2 = f(t + half, x + half * k1, u)
    k3 = f(t + half, x + half * k2, u)
    k4 = f(t + dt, x + dt * k3, u)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
