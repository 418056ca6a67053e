"""Every gallery scenario runs with `musv run` under ANSB, stays out of obstacles, keeps its
vessels apart, and its report.html opens in a real browser with every figure and the animation.

Tolerance: vessels may come within the scenario's safe distance less 1 m,
the margin the paper's own nominal-model start needs (docs/paper-reproduction.md):
avoidance acts only once a vessel is inside the safe distance, and a boat
cannot sidestep in the first instant.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_report_browser import broken, check_in_browser, find_browser

from musv.cli import main
from musv.scenario import load_scenario

EXAMPLES = Path(__file__).resolve().parents[1] / "scenarios" / "examples"
GALLERY = ("harbour-entrance", "crossing-vessel", "survey-wedge", "reconfigure-gap",
           "current-transit", "heterogeneous-fleet", "survey-path")
TOLERANCE_M = 1.0


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("gallery")
    for name in GALLERY:
        assert main(["run", str(EXAMPLES / f"{name}.toml"), "--out", str(out / name)]) == 0
    return out


def test_gallery_is_complete_and_documented():
    names = {p.stem for p in EXAMPLES.glob("*.toml")}
    assert set(GALLERY) <= names
    doc = (EXAMPLES.parents[1] / "docs" / "gallery.md").read_text()
    for name in GALLERY:
        assert f"`scenarios/examples/{name}.toml`" in doc


@pytest.mark.parametrize("name", GALLERY)
def test_gallery_scenario_runs_safely(runs, name):
    s = load_scenario(EXAMPLES / f"{name}.toml")
    assert s.guidance.method == "ansb"
    m = json.loads((runs / name / "metrics.json").read_text())
    assert m["completed"]
    assert m["speed_bound_violations"] == 0
    if s.obstacles:
        assert m["min_obstacle_clearance_m"] >= 0.0
    safe = s.guidance.params["collision_avoidance"].vessel_safe_distance_m
    assert m["min_inter_vessel_distance_m"] >= safe - TOLERANCE_M


def test_every_gallery_report_opens_in_a_browser(runs, tmp_path):
    browser = find_browser()
    if browser is None:
        pytest.skip("no Chromium binary on PATH; install the Debian package 'chromium'")
    pages = {name.replace("-", "_"): runs / name / "report.html" for name in GALLERY}
    results = check_in_browser(browser, pages, tmp_path)
    for key, result in results.items():
        images = result["images"]
        assert len(images) >= 6, key  # the figures and the animation
        assert any(i["alt"] == "Animation of the run" for i in images), key
        assert broken(images) == [], key
        assert result["fetched"] == [], key


def test_the_crossing_vessel_is_a_ship_met_crossing_from_starboard(runs):
    """docs/traffic.md: each USV at risk meets it crossing, gives way to starboard, keeps off its hull."""
    m = json.loads((runs / "crossing-vessel" / "metrics.json").read_text())
    met = [e for e in m["traffic_encounters"] if e["onset_s"] is not None]
    assert met and {e["class"] for e in met} == {"crossing-give-way"}
    assert {e["action"] for e in met} == {"starboard"}  # rule 15
    assert not any(e["contact"] for e in m["traffic_encounters"])
