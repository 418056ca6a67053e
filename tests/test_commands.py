"""Eq. 7: heading from the planned velocity, in all four quadrants."""

from __future__ import annotations

import numpy as np
import pytest

from musv.commands import heading_speed_command
from musv.geometry import wrap_angle


@pytest.mark.parametrize(("v", "psi"), [
    ((1.0, 0.0), 0.0), ((1.0, 1.0), np.pi / 4), ((-1.0, 1.0), 3 * np.pi / 4),
    ((-1.0, -1.0), -3 * np.pi / 4), ((0.0, -2.0), -np.pi / 2),
])
def test_eq7_quadrants(v, psi):
    heading, speed = heading_speed_command(np.array([v]), np.array([0.3]))
    assert np.isclose(heading[0], psi)
    assert np.isclose(speed[0], np.hypot(*v))


def test_zero_velocity_holds_previous_heading():
    heading, speed = heading_speed_command(np.zeros((2, 2)), np.array([0.3, -2.0]))
    assert np.array_equal(heading, [0.3, -2.0]) and np.array_equal(speed, [0, 0])


def test_wrap_angle_interval():
    assert np.isclose(wrap_angle(np.pi), np.pi)
    assert np.isclose(wrap_angle(-np.pi), np.pi)
    assert np.isclose(wrap_angle(3 * np.pi / 2), -np.pi / 2)
