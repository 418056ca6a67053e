"""Every gallery scenario runs under ANSB, stays out of obstacles and keeps its vessels apart.

Tolerance: vessels may come within the scenario's safe distance less 1 m,
the margin the paper's own nominal-model start needs (docs/paper-reproduction.md):
avoidance acts only once a vessel is inside the safe distance, and a boat
cannot sidestep in the first instant.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from musv.metrics import compute_metrics
from musv.scenario import load_scenario
from musv.simulate import simulate

EXAMPLES = Path(__file__).resolve().parents[1] / "scenarios" / "examples"
GALLERY = ("harbour-entrance", "crossing-vessel", "survey-wedge", "reconfigure-gap",
           "current-transit", "heterogeneous-fleet")
TOLERANCE_M = 1.0


def test_gallery_is_complete_and_documented():
    names = {p.stem for p in EXAMPLES.glob("*.toml")}
    assert set(GALLERY) <= names
    doc = (EXAMPLES.parents[1] / "docs" / "gallery.md").read_text()
    for name in GALLERY:
        assert f"`scenarios/examples/{name}.toml`" in doc


@pytest.mark.parametrize("name", GALLERY)
def test_gallery_scenario_runs_safely(name):
    s = load_scenario(EXAMPLES / f"{name}.toml")
    assert s.guidance.method == "ansb"
    m = compute_metrics(simulate(s))
    assert m.completed
    assert m.speed_bound_violations == 0
    if s.obstacles:
        assert m.min_obstacle_clearance_m >= 0.0
    safe = s.guidance.params["collision_avoidance"].vessel_safe_distance_m
    assert m.min_inter_vessel_distance_m >= safe - TOLERANCE_M
