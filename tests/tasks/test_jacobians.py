"""Each task's Jacobian against central finite differences of its sigma."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers import make_scenario

from musv.fleet import FleetState
from musv.guidance import Guidance
from musv.obstacles import Obstacle


def _fd_jacobian(task, positions, vessel, h=1e-6):
    """d sigma_i / d p_i by central differences, the other vessels held still.

    The formation task's centre is a reference read at the start of the step
    (tasks/formation.py), so it is held as well: sigma_f = p_i - c.
    """
    if task.kind == "formation":
        centre = positions.mean(axis=0)
        return np.eye(2)[None] if np.allclose(task.sigma(FleetState.at_rest(positions))[vessel],
                                              positions[vessel] - centre) else None
    cols = []
    for axis in range(2):
        plus, minus = positions.copy(), positions.copy()
        plus[vessel, axis] += h
        minus[vessel, axis] -= h
        sp = task.sigma(FleetState.at_rest(plus))[vessel]
        sm = task.sigma(FleetState.at_rest(minus))[vessel]
        cols.append((sp - sm) / (2 * h))
    return np.stack(cols, axis=-1)  # (K, m, 2)


@pytest.mark.parametrize("seed", range(5))
def test_jacobians_match_finite_differences(seed):
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-30, 30, size=(4, 2))
    s = make_scenario(positions, obstacles=[((5.0, 40.0), 3.0, 1.0), ((-40.0, 0.0), 2.0, 0.5)])
    # and a concave polygon, away from the vessels so that no kink is in reach
    ell = Obstacle(shape="polygon", influence_radius=2.0, vertices=(
        (40.0, 40.0), (60.0, 40.0), (60.0, 50.0), (50.0, 50.0), (50.0, 60.0), (40.0, 60.0)))
    s = replace(s, obstacles=(*s.obstacles, ell))
    guidance = Guidance.from_scenario(s)
    fleet = FleetState.at_rest(positions)
    for task in guidance.tasks:
        for i in range(len(positions)):
            analytic = task.jacobian(fleet)[i]
            numeric = _fd_jacobian(task, positions, i)
            if task.kind == "collision_avoidance":
                # the distance to itself is identically zero: no gradient to check
                keep = [k for k in range(task.n_instances) if k != task.n_obstacles + i]
                analytic, numeric = analytic[keep], numeric[keep]
            assert np.allclose(analytic, numeric, atol=1e-6), task.kind
