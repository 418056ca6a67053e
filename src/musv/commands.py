"""From a planned velocity to the heading and speed commands of the low-level control.

The guidance plans a velocity ``v = (v_x, v_y)``; the motion-control subsystem
takes an expected heading (eq. 7, the four-quadrant arctangent) and an expected
speed ``|v|`` (Fig. 5).
"""

from __future__ import annotations

import numpy as np

from musv.geometry import FloatArray, heading_of, norm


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
