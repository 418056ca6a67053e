"""The paper's kinematic experiments (IV.A-C, Table 3) reproduced within stated bands.

Bands (issue 2, docs/paper-reproduction.md): ANSB max expected speed <= 1.50
m/s; ANSB and NSB sailing times within +-20 % of Table 3; NSB at least 3x
slower than ANSB; NSB condition 3 saturates (> 1.5 m/s) while NSB condition 1
stays at most 1.6 m/s; no vessel inside an obstacle; no two vessels closer
than 1 m.
"""

from __future__ import annotations

import csv
import json

import pytest

from musv.paper import reproduce

PAPER_TIMES = {("ANSB", 1): 742, ("ANSB", 2): 502, ("ANSB", 3): 1762,
               ("NSB", 1): 5602, ("NSB", 2): 5002, ("NSB", 3): 6602}


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    rows = reproduce(out=out, report=lambda _msg: None)
    return out, {(r["method"], r["condition"]): r for r in rows}


def test_every_condition_and_method_ran_to_arrival(results):
    _, rows = results
    assert set(rows) == set(PAPER_TIMES)
    assert all(r["completed"] for r in rows.values())


def test_ansb_never_plans_above_vmax(results):
    _, rows = results
    for c in (1, 2, 3):
        r = rows[("ANSB", c)]
        assert r["max_expected_speed_mps"] <= 1.50 + 1e-9
        assert r["speed_bound_violations"] == 0


@pytest.mark.parametrize("key", sorted(PAPER_TIMES))
def test_sailing_time_within_20_percent_of_table3(results, key):
    _, rows = results
    r = rows[key]
    assert r["paper_sailing_time_s"] == PAPER_TIMES[key]
    assert abs(r["sailing_time_s"] / PAPER_TIMES[key] - 1.0) <= 0.20


def test_nsb_at_least_three_times_slower(results):
    _, rows = results
    for c in (1, 2, 3):
        assert rows[("NSB", c)]["sailing_time_s"] >= 3.0 * rows[("ANSB", c)]["sailing_time_s"]


def test_nsb_saturated_planning_only_in_condition3(results):
    _, rows = results
    assert rows[("NSB", 3)]["max_expected_speed_mps"] > 1.5
    assert rows[("NSB", 1)]["max_expected_speed_mps"] <= 1.6


def test_safety(results):
    _, rows = results
    for r in rows.values():
        assert r["min_obstacle_clearance_m"] >= 0.0
        assert r["min_inter_vessel_distance_m"] >= 1.0


def test_outputs_written(results):
    out, _ = results
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and len(summary["kinematic"]) == 6
    first = summary["kinematic"][0]
    for key in ("condition", "method", "max_expected_speed_mps", "sailing_time_s",
                "paper_max_expected_speed_mps", "paper_sailing_time_s",
                "min_obstacle_clearance_m", "min_inter_vessel_distance_m",
                "formation_rms_error_m"):
        assert key in first
    with open(out / "table3.csv", newline="") as fh:
        table = list(csv.reader(fh))
    assert [row[0] for row in table[1:]] == ["1", "2", "3"]
    assert "| 1 | (800, 100) |" in (out / "table3.md").read_text()
    for fig in (7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18):
        assert len(list(out.glob(f"fig{fig:02d}-*.png"))) == 1
    assert (out / "condition1-ansb" / "log.csv").stat().st_size > 0
