"""Validation of the Dolphin-I model (eq. 6) and its autopilot (eq. 18).

The model and the autopilot are checked against analytic results and the
paper's stated figures.

Run ``python -m musv.dynamics.validation`` to print the table quoted in
``docs/vessel-models.md``; the exit status is 1 if a check fails. The functions
below are also what the tests assert on.

Manoeuvres are integrated with RK4 at ``MANOEUVRE_DT`` = 0.01 s so that rudder
reversals and peaks are timed to 0.01 s; the step response and the closed-loop
runs use the paper's 0.1 s step and control cycle.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import cast

import numpy as np

from musv.control.autopilot import (
    PAPER_SPEED_GAINS,
    AutopilotConfig,
    AutopilotState,
    autopilot_step,
)
from musv.control.pid import PIDGains, PIDState, pid_step
from musv.dynamics.integrators import Derivative, euler_step, rk4_step
from musv.dynamics.nomoto import (
    DEG_PER_RAD,
    NomotoModel,
    NomotoParams,
    Param,
    speed_map,
    steady_yaw_rate,
    turning_radius,
    voltage_for_speed,
)
from musv.geometry import FloatArray

Integrator = Callable[[Derivative, float, FloatArray, FloatArray, float], FloatArray]


def _one(value: Param) -> float:
    """A parameter of the one vessel these checks sail (a float, as :class:`NomotoParams` keeps it)."""
    return cast(float, value)

#: The paper's integration step and control cycle (IV.D) [s].
PAPER_DT = 0.1
#: Step for the open-loop manoeuvres [s].
MANOEUVRE_DT = 0.01
#: "minimum rotation radius of the Dolphin series USV is 8 m" (IV.D) [m].
PAPER_MIN_TURNING_RADIUS = 8.0


@dataclass(frozen=True)
class ZigZag:
    """Result of a zig-zag manoeuvre: overshoots [deg] and period [s]."""

    first_overshoot: float
    second_overshoot: float
    period: float


@dataclass(frozen=True)
class StepResponse:
    """Closed-loop response to a reference step, in the reference's units (deg or m/s)."""

    overshoot: float
    settling_time: float  # [s] after the step, from which on it stays within the band
    final_error: float


def step_response_error(
    params: NomotoParams, rudder: float, integrator: Integrator, dt: float, duration: float
) -> float:
    """Largest |r - K delta (1 - exp(-t/T))| [rad/s] of a rudder step from rest.

    Exact only for alpha = 0 (pass such ``params``): then eq. 6 is linear in r.
    """
    model = NomotoModel(params)
    x, u = model.initial_state([[0.0, 0.0]], [0.0], [_one(params.max_speed)])
    u = model.saturate([[rudder, u[0, 1]]], u, dt)
    worst = 0.0
    for k in range(1, round(duration / dt) + 1):
        x = integrator(model.derivative, (k - 1) * dt, x, u, dt)
        exact = _one(params.K) * rudder * (1.0 - math.exp(-k * dt / _one(params.T)))
        worst = max(worst, abs(float(x[0, 3]) - exact))
    return worst


def rk4_error_bound(params: NomotoParams, dt: float) -> float:
    """Bound on RK4's error relative to K delta for the alpha = 0 step response.

    Per step RK4 multiplies r's deviation by R(h) = 1 - h + h^2/2 - h^3/6 + h^4/24
    (h = dt/T) instead of exp(-h); after k steps the error is
    |R^k - exp(-k h)| <= k max(R, exp(-h))^(k-1) |R - exp(-h)|.
    """
    h = dt / _one(params.T)
    rk4 = 1.0 - h + h**2 / 2.0 - h**3 / 6.0 + h**4 / 24.0
    rho = max(rk4, math.exp(-h))
    k = np.arange(1, 1000)
    return float(np.max(k * rho ** (k - 1.0)) * abs(rk4 - math.exp(-h)))


def turning_circle_radius(
    params: NomotoParams, rudder: float, voltage: float, dt: float = MANOEUVRE_DT
) -> float:
    """Radius [m] of a least-squares circle fitted to the simulated track.

    The vessel starts straight at ``voltage``, the rudder goes to ``rudder`` at
    t = 0, and the track of the second circle (after the transient) is fitted.
    """
    model = NomotoModel(params)
    x, u = model.initial_state([[0.0, 0.0]], [0.0], [float(speed_map(params, voltage))])
    u = model.saturate([[rudder, voltage]], u, dt)
    lap = 2.0 * math.pi / abs(float(steady_yaw_rate(params, rudder)))
    steps = round(2.0 * lap / dt)
    track = np.empty((steps, 2))
    for k in range(steps):
        x = rk4_step(model.derivative, k * dt, x, u, dt)
        track[k] = x[0, :2]
    px, py = track[steps // 2 :].T
    # Kasa fit: x^2 + y^2 = 2 a x + 2 b y + c is linear in (a, b, c).
    design = np.column_stack([2.0 * px, 2.0 * py, np.ones_like(px)])
    (a, b, c), *_ = np.linalg.lstsq(design, px**2 + py**2, rcond=None)
    return math.sqrt(c + a * a + b * b)


def zigzag(params: NomotoParams, angle: float, voltage: float, dt: float = MANOEUVRE_DT) -> ZigZag:
    """The ``angle``/``angle`` zig-zag test (angle [rad]) at constant ``voltage`` [V].

    Rudder to +angle; each time the heading passes +-angle the rudder is put
    over to the opposite side. Overshoots are how far the heading goes past
    +angle after the first reversal and past -angle after the second; the
    period is the time from the first to the third reversal.
    """
    model = NomotoModel(params)
    x, u = model.initial_state([[0.0, 0.0]], [0.0], [float(speed_map(params, voltage))])
    side = 1.0
    reversals: list[float] = []
    extremes: list[float] = []
    k = 0
    while len(reversals) < 3:
        u = model.saturate([[side * angle, voltage]], u, dt)
        x = rk4_step(model.derivative, k * dt, x, u, dt)
        k += 1
        psi = float(x[0, 2])
        if side * psi >= angle:
            reversals.append(k * dt)
            extremes.append(psi)
            side = -side
        elif reversals:
            # Track the extreme heading on the side just left behind.
            extremes[-1] = max(extremes[-1], psi) if side < 0 else min(extremes[-1], psi)
    return ZigZag(
        first_overshoot=math.degrees(abs(extremes[0]) - angle),
        second_overshoot=math.degrees(abs(extremes[1]) - angle),
        period=reversals[2] - reversals[0],
    )


def closed_loop_step(
    params: NomotoParams,
    heading_step: float,
    speed_from: float,
    speed_to: float,
    duration: float,
    dt: float = PAPER_DT,
) -> tuple[FloatArray, FloatArray]:
    """Autopilot (eq. 18) on eq. 6 after a step of both references at t = 0.

    The vessel starts on heading 0 at ``speed_from``; references are
    ``heading_step`` [rad] and ``speed_to`` [m/s].

    Returns:
        ``(heading, speed)`` measured at the start of each cycle, (steps,) [rad, m/s].
    """
    model = NomotoModel(params)
    config = AutopilotConfig.for_vessel(params)
    x, u = model.initial_state([[0.0, 0.0]], [0.0], [speed_from])
    state = AutopilotState()
    steps = round(duration / dt)
    heading, speed = np.empty(steps), np.empty(steps)
    for k in range(steps):
        measured = model.outputs(x, u)
        heading[k], speed[k] = measured.heading[0], measured.speed[0]
        rudder, voltage, state = autopilot_step(
            config, [heading_step], [speed_to], measured, state, dt
        )
        u = model.saturate(np.column_stack([rudder, voltage]), u, dt)
        x = rk4_step(model.derivative, k * dt, x, u, dt)
    return heading, speed


def plain_speed_pid(params: NomotoParams, speed_ref: float, duration: float) -> float:
    """Speed [m/s] after ``duration`` [s] under eq. 18 alone, ``n = PID(e)``, no feedforward.

    The design the autopilot rejects (see :mod:`musv.control.autopilot`): with
    the paper's gains the speed settles far below the reference.
    """
    gains = PIDGains(
        *PAPER_SPEED_GAINS, output_min=params.voltage_min, output_max=params.voltage_max
    )
    state, speed = PIDState(), speed_map(params, params.voltage_min)
    for _ in range(round(duration / PAPER_DT)):
        voltage, state = pid_step(gains, state, speed_ref - speed, PAPER_DT, measurement=speed)
        speed = speed_map(params, voltage)
    return float(speed)


def step_metrics(
    signal: FloatArray, start: float, target: float, band: float, dt: float
) -> StepResponse:
    """Overshoot past ``target``, settling into ``target +- band`` and final error of a step."""
    direction = math.copysign(1.0, target - start)
    outside = np.flatnonzero(np.abs(signal - target) > band)
    return StepResponse(
        overshoot=max(0.0, float(np.max(direction * (signal - target)))),
        settling_time=0.0 if outside.size == 0 else float(outside[-1] + 1) * dt,
        final_error=float(abs(signal[-1] - target)),
    )


@dataclass(frozen=True)
class Row:
    """One line of the validation table; ``passed`` is None for information rows."""

    check: str
    value: str
    reference: str
    passed: bool | None = None


def run(params: NomotoParams | None = None) -> list[Row]:
    """All checks for scalar ``params`` (Dolphin-I by default)."""
    p = NomotoParams() if params is None else params
    rudder, volts = float(p.rudder_limit), float(p.voltage_max)
    full = f"{math.degrees(rudder):.0f} deg, {volts:.2f} V"
    rows = [Row("alpha in radian units", f"{float(p.alpha_rad):.3f} s^2/rad^2", "alpha (180/pi)^2")]

    # Speed map of eq. 6: a dense sample of the voltage range against the closed form.
    grid = np.linspace(float(p.voltage_min), volts, 100_001)
    sampled = speed_map(p, grid)
    best = int(np.argmax(sampled))
    top = float(p.max_speed)
    rows += [
        Row(
            "speed map maximum, sampled",
            f"{sampled[best]:.4f} m/s at {grid[best]:.2f} V",
            f"{top:.4f} m/s at {volts:.2f} V, closed form",
            bool(abs(sampled[best] - top) < 1e-6),
        ),
        Row("voltage for 1.0 m/s", f"{float(voltage_for_speed(p, 1.0)):.3f} V", "inverse map"),
    ]

    # Rudder step with alpha = 0 against r(t) = K delta (1 - exp(-t/T)).
    linear = replace(p, alpha=0.0)
    bound = rk4_error_bound(linear, PAPER_DT)
    for name, step, reference in (
        ("RK4", rk4_step, f"<= {bound:.2e}, RK4 bound"),
        ("Euler", euler_step, "for comparison"),
    ):
        error = step_response_error(linear, rudder, step, PAPER_DT, 5.0) / (float(p.K) * rudder)
        passed = bool(error <= 1.001 * bound) if name == "RK4" else None
        label = f"alpha=0 rudder step, {name} at {PAPER_DT:g} s: max r error / K delta"
        rows.append(Row(label, f"{error:.2e}", reference, passed))

    # Turning circle at full rudder and full voltage; in the radian reading the
    # paper's alpha would multiply r_rad^3 directly.
    radian_reading = replace(p, alpha=p.alpha / DEG_PER_RAD**2)
    analytic = float(turning_radius(p, rudder, volts))
    radius = turning_circle_radius(p, rudder, volts)
    off = radius / PAPER_MIN_TURNING_RADIUS - 1.0
    rows += [
        Row(
            f"steady yaw rate at {math.degrees(rudder):.0f} deg rudder",
            f"{float(steady_yaw_rate(p, rudder)) * DEG_PER_RAD:.3f} deg/s",
            "root of alpha r^3 + r = K delta",
        ),
        Row(
            f"turning radius at {full}, simulated",
            f"{radius:.3f} m ({off:+.1%})",
            f"{PAPER_MIN_TURNING_RADIUS:.0f} m +- 10 % (paper); {analytic:.3f} m analytic",
            bool(abs(off) <= 0.10 and abs(radius - analytic) < 0.01),
        ),
        Row(
            f"turning radius at {full}, r and delta read in rad",
            f"{float(turning_radius(radian_reading, rudder, volts)):.3f} m",
            "the reading that does not fit",
        ),
    ]

    # 10/10 zig-zag at full voltage.
    z = zigzag(p, math.radians(10.0), volts)
    rows += [
        Row(
            "10/10 zig-zag: first overshoot",
            f"{z.first_overshoot:.3f} deg",
            "> 0",
            z.first_overshoot > 0,
        ),
        Row(
            "10/10 zig-zag: second overshoot",
            f"{z.second_overshoot:.3f} deg",
            "> 0",
            z.second_overshoot > 0,
        ),
        Row("10/10 zig-zag: period", f"{z.period:.2f} s", "1st to 3rd rudder reversal"),
    ]

    # Autopilot (eq. 18) at the paper's control cycle.
    _, speed = closed_loop_step(p, 0.0, 0.5, 1.0, 10.0)
    s = step_metrics(speed, 0.5, 1.0, 0.01, PAPER_DT)
    heading, _ = closed_loop_step(p, math.radians(30.0), 1.0, 1.0, 60.0)
    h = step_metrics(np.degrees(heading), 0.0, 30.0, 1.0, PAPER_DT)
    sp, hd = "speed step 0.5 -> 1.0 m/s", "heading step 0 -> 30 deg"
    rows += [
        Row(f"{sp}: overshoot", f"{s.overshoot:.4f} m/s", "first cycle, then decays"),
        Row(
            f"{sp}: time to within 1 %",
            f"{s.settling_time:.1f} s",
            "<= 1 s",
            s.settling_time <= 1.0,
        ),
        Row(
            f"{sp}: error after 10 s",
            f"{s.final_error:.1e} m/s",
            "< 1e-4 m/s",
            s.final_error < 1e-4,
        ),
        Row(
            "eq. 18 alone, no feedforward: speed after 600 s",
            f"{plain_speed_pid(p, 1.0, 600.0):.3f} m/s",
            "reference 1.0 m/s",
        ),
        Row(f"{hd}: overshoot", f"{h.overshoot:.3f} deg", "paper gains"),
        Row(f"{hd}: time to within 1 deg", f"{h.settling_time:.1f} s", "paper gains"),
        Row(
            f"{hd}: error after 60 s", f"{h.final_error:.3f} deg", "< 0.5 deg", h.final_error < 0.5
        ),
    ]
    return rows


def format_table(rows: list[Row]) -> str:
    """Markdown table of ``rows``."""
    lines = ["| check | value | reference | result |", "|---|---|---|---|"]
    for row in rows:
        verdict = "" if row.passed is None else ("ok" if row.passed else "FAIL")
        lines.append(f"| {row.check} | {row.value} | {row.reference} | {verdict} |")
    return "\n".join(lines)


def main() -> int:
    """Print the validation table for Dolphin-I; 1 if a check fails."""
    rows = run()
    print(format_table(rows))
    return 0 if all(row.passed is not False for row in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
