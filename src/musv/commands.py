"""From a planned velocity to the heading and speed commands of the low-level control.

The guidance plans a velocity ``v = (v_x, v_y)``; the motion-control subsystem
takes an expected heading (eq. 7, the four-quadrant arctangent) and an expected
speed ``|v|`` (Fig. 5).

Eq. 7 can step: a plan that swings (an avoidance level taking over, a target
passing abeam) gives a new heading in one cycle, which no hull turns in one
cycle, and the heading loop answers a large step with full rudder and then
overshoot. :func:`limit_heading_rate` optionally turns the reference handed to
the autopilot toward eq. 7's heading at no more than a turn rate, the vessel's
own (its steady yaw rate at full rudder, eq. 6) or a stated one
(``[simulation] heading_rate_limit``).
"""

from __future__ import annotations

import numpy as np

from musv.compiled import kernel
from musv.geometry import FloatArray, heading_of, norm, wrap_angle, wrap_one


def heading_speed_command(
    velocity: FloatArray, previous_heading: FloatArray, hold_below: float = 1e-3
) -> tuple[FloatArray, FloatArray]:
    """Expected heading and speed from planned velocities.

    Args:
        velocity: (N, 2) [m/s] planned velocities.
        previous_heading: (N,) [rad] the heading to hold where the planned
            speed is too small to define a direction.
        hold_below: [m/s] speed under which the heading is held.

    Returns:
        ``(heading, speed)``: (N,) [rad] from eq. 7 (or held), (N,) [m/s].
    """
    speed = norm(velocity)
    heading = np.where(speed >= hold_below, heading_of(velocity), previous_heading)
    return heading, speed


def limit_heading_rate(previous: FloatArray, wanted: FloatArray, max_turn: FloatArray) -> FloatArray:
    """The heading reference turned from ``previous`` toward ``wanted`` by at most ``max_turn``.

    Args:
        previous: (N,) [rad] the reference handed to the autopilot last cycle.
        wanted: (N,) [rad] this cycle's expected heading (eq. 7).
        max_turn: (N,) [rad] the largest turn in one cycle (turn rate x cycle), >= 0.

    Returns:
        (N,) [rad]: ``wanted`` itself if within ``max_turn`` of ``previous``,
        else ``previous`` turned by ``max_turn`` the short way round (to
        starboard, +, for a reversal of exactly pi), in ``(-pi, pi]``.
    """
    wanted = np.asarray(wanted, dtype=float)
    turn = wrap_angle(wanted - previous)
    step = np.clip(turn, -np.asarray(max_turn, dtype=float), max_turn)
    return np.where(np.abs(turn) <= max_turn, wanted, wrap_angle(previous + step))


@kernel(inline="always")
def limit_heading_one(previous: float, wanted: float, max_turn: float) -> float:
    """:func:`limit_heading_rate` of one vessel, for the compiled loop."""
    turn = wrap_one(wanted - previous)
    if abs(turn) <= max_turn:
        return wanted
    return wrap_one(previous + (max_turn if turn > 0.0 else -max_turn))
