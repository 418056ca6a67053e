"""Example scenarios run to completion and keep their promises."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from musv.metrics import compute_metrics
from musv.scenario import load_scenario
from musv.simulate import simulate

EXAMPLES = Path(__file__).resolve().parents[1] / "scenarios" / "examples"


@pytest.fixture(scope="module")
def heterogeneous():
    return simulate(load_scenario(EXAMPLES / "heterogeneous-fleet.toml"))


def test_heterogeneous_fleet_each_vessel_within_its_own_vmax(heterogeneous):
    log = heterogeneous
    assert log.completed
    assert np.array_equal(log.v_max, [1.0, 1.5, 1.0, 1.5, 1.0])
    peak = log.speed.max(axis=0)
    assert np.all(peak <= log.v_max + 1e-9)
    assert np.all(peak[[1, 3]] > 1.2)  # the large catamarans use their extra speed
    m = compute_metrics(log)
    assert m.min_obstacle_clearance_m >= 0
    assert m.min_inter_vessel_distance_m >= 5.0 - 1.0


def test_heterogeneous_fleet_vessel_types_steer_differently(heterogeneous):
    # The larger type (K = 0.20, T = 0.80) never turns as fast as Dolphin-I can.
    rates = np.abs(heterogeneous.yaw_rate).max(axis=0)
    assert rates[[1, 3]].max() < rates[[0, 2, 4]].max()


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.stem)
def test_every_example_validates(path):
    assert load_scenario(path).n_vessels >= 1
