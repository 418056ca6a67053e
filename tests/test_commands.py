"""Eq. 7: heading from the planned velocity, in all four quadrants; the turn-rate limit on it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from musv.commands import heading_speed_command, limit_heading_one, limit_heading_rate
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


# ---------------------------------------------------------------- the turn-rate limit

@pytest.mark.parametrize(("previous_deg", "wanted_deg", "max_deg", "expected_deg"), [
    (0.0, 10.0, 5.0, 5.0),        # to starboard, limited
    (0.0, -10.0, 5.0, -5.0),      # to port, limited
    (0.0, 3.0, 5.0, 3.0),         # within the limit: eq. 7's heading itself
    (170.0, -170.0, 5.0, 175.0),  # across +-180 the short way: to starboard
    (-170.0, 170.0, 5.0, -175.0),  # and to port
    (178.0, -178.0, 5.0, -178.0),  # within the limit across the seam
    (0.0, 180.0, 5.0, 5.0),       # a reversal: to starboard
    (10.0, 0.0, 0.0, 10.0),       # no turn allowed: held
])
def test_the_limit_turns_by_at_most_its_step_the_short_way(previous_deg, wanted_deg, max_deg, expected_deg):
    out = limit_heading_rate(np.radians([previous_deg]), np.radians([wanted_deg]), np.radians([max_deg]))
    assert math.isclose(float(wrap_angle(out[0] - math.radians(expected_deg))), 0.0, abs_tol=1e-12)
    one = limit_heading_one(math.radians(previous_deg), math.radians(wanted_deg), math.radians(max_deg))
    assert one == float(out[0])


@settings(max_examples=300, deadline=None, derandomize=True)
@given(previous=st.floats(-math.pi, math.pi), wanted=st.floats(-math.pi, math.pi),
       max_turn=st.floats(0.0, 1.0))
def test_the_limit_moves_toward_the_wanted_heading(previous, wanted, max_turn):
    out = float(limit_heading_rate(np.array([previous]), np.array([wanted]), np.array([max_turn]))[0])
    gap_before = abs(float(wrap_angle(wanted - previous)))
    turned = abs(float(wrap_angle(out - previous)))
    gap_after = abs(float(wrap_angle(wanted - out)))
    assert turned <= max_turn + 1e-12
    # Either at the wanted heading, or a full step closer to it.
    assert gap_after <= 1e-12 or math.isclose(gap_after, gap_before - max_turn, abs_tol=1e-9)
    assert limit_heading_one(previous, wanted, max_turn) == out
