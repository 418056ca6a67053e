"""The frame's heading function (eq. 7): musv's own atan2, which the guidance compiles to SIMD code."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from musv.geometry import heading_of

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)


def ulps(a: float, b: float) -> float:
    """|a - b| in units in the last place of b."""
    return abs(a - b) / np.spacing(max(abs(b), np.finfo(float).tiny))


def test_within_two_ulps_of_the_c_library_on_a_million_headings():
    rng = np.random.default_rng(0)
    # every quadrant, near the axes and the diagonals, across magnitudes
    v = rng.normal(size=(1_000_000, 2)) * 10.0 ** rng.uniform(-8, 8, (1_000_000, 1))
    v[:1000, 1] *= 1e-9
    v[1000:2000, 0] *= 1e-9
    v[2000:3000, 1] = v[2000:3000, 0] * (1 + rng.uniform(-1e-6, 1e-6, 1000))
    ours, libm = heading_of(v), np.arctan2(v[:, 1], v[:, 0])
    err = np.abs(ours - libm) / np.spacing(np.abs(libm))
    assert err.max() <= 2.0
    assert np.mean(err > 1.0) < 1e-4  # 2 ulps is the rare case


@settings(max_examples=500, deadline=None)
@given(x=finite, y=finite)
def test_any_finite_vector(x, y):
    h = float(heading_of([x, y]))
    assert -math.pi < h <= math.pi
    if x != 0.0 or y != 0.0:
        assert ulps(h, math.atan2(y, x)) <= 2.0 or (h == math.pi and math.atan2(y, x) == -math.pi)


@pytest.mark.parametrize(("vector", "heading"), [
    ((1.0, 0.0), 0.0), ((0.0, 1.0), math.pi / 2), ((-1.0, 0.0), math.pi), ((0.0, -1.0), -math.pi / 2),
    ((1.0, 1.0), math.pi / 4), ((-1.0, -1.0), -3 * math.pi / 4), ((-1.0, -0.0), math.pi),
    ((0.0, 0.0), 0.0), ((-0.0, 0.0), 0.0), ((3.0, 4.0), math.atan2(4.0, 3.0)),
])
def test_axes_diagonals_and_the_zero_vector(vector, heading):
    # +x is the initial course, +y starboard: (0, 1) is 90 degrees to starboard.
    # The negative x axis is pi, never -pi: headings live in (-pi, pi].
    assert float(heading_of(vector)) == pytest.approx(heading, abs=1e-16)


def test_shapes_follow_the_input():
    v = np.ones((3, 4, 2))
    assert heading_of(v).shape == (3, 4)
    assert heading_of([1.0, 1.0]).shape == ()
