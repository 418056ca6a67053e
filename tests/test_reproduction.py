"""The paper's experiments (IV.A-D) reproduced within stated bands, under both readings.

Every experiment runs under the paper's per-vessel tasks and under the
barycentre reading (``task_set = "barycentre"``, issue 15). Bands (issue 2,
docs/paper-reproduction.md): ANSB max expected speed <= 1.50 m/s; every Table 3
cell within +-20 % of the paper's (sailing times and max expected speeds,
NSB's included); NSB at least 3x slower than ANSB; NSB condition 3 saturates
(> 1.5 m/s) while NSB condition 1 stays at most 1.6 m/s; no vessel inside an
obstacle; no two vessels closer than 1 m. Nominal model (IV.D): ANSB at least
5x quicker than NSB, its expected speed never above Dolphin-I's 1 m/s, actual
speed tracking within 0.2 m/s RMS, no USVs closer than the safe distance minus
1 m (the paper's own start puts USVs 4 and 5 9.2 m apart, inside the 10 m safe
distance), nobody inside the obstacle. Barycentre reading (issue 15): the
formation's RMS error in transit at most 5 m under ANSB, kinematic and nominal.

Where a reading misses a band, the test says so as a strict expected failure
with the deviation, and docs/paper-reproduction.md explains it: the bands are
not widened.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from musv.log import SimLog
from musv.studies.paper import READINGS, reproduce

PAPER_TIMES = {("ANSB", 1): 742, ("ANSB", 2): 502, ("ANSB", 3): 1762,
               ("NSB", 1): 5602, ("NSB", 2): 5002, ("NSB", 3): 6602}
PAPER_SPEEDS = {("ANSB", 1): 1.50, ("ANSB", 2): 1.50, ("ANSB", 3): 1.50,
                ("NSB", 1): 1.51, ("NSB", 2): 1.19, ("NSB", 3): 2.85}
#: Cells the paper's per-vessel reading misses (docs/paper-reproduction.md, NSB peak speeds).
PER_VESSEL_MISSES = {("NSB", 1): "-26 %", ("NSB", 2): "-28 %"}
PER_VESSEL, BARYCENTRE = READINGS


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    rows = reproduce(out=out, report=lambda _msg: None)
    return out, {(r["reading"], r["method"], r["condition"]): r for r in rows["kinematic"]}


@pytest.fixture(scope="module")
def nominal(results):
    out, _ = results
    return out, results_nominal(out)


def results_nominal(out):
    summary = json.loads((out / "summary.json").read_text())
    return {(r["reading"], r["method"], int(r["safe_distance_m"])): r for r in summary["nominal"]}


def cells(table):
    """Every (reading, method, condition) of Table 3, each reading's misses marked as expected."""
    out = []
    for reading in READINGS:
        for key in sorted(table):
            miss = PER_VESSEL_MISSES.get(key) if reading == PER_VESSEL and table is PAPER_SPEEDS else None
            marks = [pytest.mark.xfail(strict=True, reason=f"the per-vessel reading's {key[0]} peak speed "
                                       f"in condition {key[1]} is {miss} from the paper's")] if miss else []
            out.append(pytest.param((reading, *key), marks=marks, id=f"{reading}-{key[0]}-{key[1]}"))
    return out


def test_every_condition_and_method_ran_to_arrival(results):
    _, rows = results
    assert set(rows) == {(reading, *key) for reading in READINGS for key in PAPER_TIMES}
    assert all(r["completed"] for r in rows.values())


def test_ansb_never_plans_above_vmax(results):
    _, rows = results
    for reading in READINGS:
        for c in (1, 2, 3):
            r = rows[(reading, "ANSB", c)]
            assert r["max_expected_speed_mps"] <= 1.50 + 1e-9
            assert r["speed_bound_violations"] == 0


@pytest.mark.parametrize("key", cells(PAPER_TIMES))
def test_sailing_time_within_20_percent_of_table3(results, key):
    _, rows = results
    r = rows[key]
    assert r["paper_sailing_time_s"] == PAPER_TIMES[key[1:]]
    assert abs(r["sailing_time_s"] / PAPER_TIMES[key[1:]] - 1.0) <= 0.20


@pytest.mark.parametrize("key", cells(PAPER_SPEEDS))
def test_max_expected_speed_within_20_percent_of_table3(results, key):
    _, rows = results
    r = rows[key]
    assert r["paper_max_expected_speed_mps"] == PAPER_SPEEDS[key[1:]]
    assert abs(r["max_expected_speed_mps"] / PAPER_SPEEDS[key[1:]] - 1.0) <= 0.20


@pytest.mark.parametrize("reading", READINGS)
def test_nsb_at_least_three_times_slower(results, reading):
    _, rows = results
    for c in (1, 2, 3):
        nsb, ansb = rows[(reading, "NSB", c)], rows[(reading, "ANSB", c)]
        assert nsb["sailing_time_s"] >= 3.0 * ansb["sailing_time_s"]


@pytest.mark.parametrize("reading", READINGS)
def test_nsb_saturated_planning_only_in_condition3(results, reading):
    _, rows = results
    assert rows[(reading, "NSB", 3)]["max_expected_speed_mps"] > 1.5
    assert rows[(reading, "NSB", 1)]["max_expected_speed_mps"] <= 1.6


def test_safety(results):
    _, rows = results
    for r in rows.values():
        assert r["min_obstacle_clearance_m"] >= 0.0
        assert r["min_inter_vessel_distance_m"] >= 1.0


def test_the_barycentre_reading_holds_the_formation_in_transit(results, nominal):
    _, rows = results
    _, nominal_rows = nominal
    for c in (1, 2, 3):
        row = rows[(BARYCENTRE, "ANSB", c)]
        assert row["formation_transit_rms_m"] <= 5.0
        # The rest of the criterion: v_max held, no two vessels within 2 m, none in an obstacle.
        assert row["max_expected_speed_mps"] <= 1.5 + 1e-9 and row["speed_bound_violations"] == 0
        assert row["min_inter_vessel_distance_m"] >= 2.0
        assert row["min_obstacle_clearance_m"] >= 0.0
    for safe in (2, 10):
        assert nominal_rows[(BARYCENTRE, "ANSB", safe)]["formation_transit_rms_m"] <= 5.0
        # The voyage still at least 3x faster than NSB's (issue 15).
        assert (3.0 * nominal_rows[(BARYCENTRE, "ANSB", safe)]["voyage_time_s"]
                <= nominal_rows[(BARYCENTRE, "NSB", safe)]["voyage_time_s"])


def test_outputs_written(results):
    out, _ = results
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and len(summary["kinematic"]) == 12
    first = summary["kinematic"][0]
    for key in ("condition", "reading", "method", "max_expected_speed_mps", "sailing_time_s",
                "paper_max_expected_speed_mps", "paper_sailing_time_s",
                "min_obstacle_clearance_m", "min_inter_vessel_distance_m",
                "formation_rms_error_m", "formation_transit_rms_m", "time_to_form_s"):
        assert key in first
    with open(out / "table3.csv", newline="") as fh:
        table = list(csv.reader(fh))
    assert [(row[0], row[1]) for row in table[1:]] == [(c, r) for c in "123" for r in READINGS]
    text = (out / "table3.md").read_text()
    assert "| 1 | per-vessel | (800, 100) |" in text and "| 1 | barycentre | (800, 100) |" in text
    for fig in range(7, 28):
        if fig == 19:
            continue  # Fig. 19 is a photograph of Dolphin-I
        figures = sorted(p.name for p in out.glob(f"fig{fig:02d}-*.png"))
        assert len(figures) == 2 and sum(f.endswith("-barycentre.png") for f in figures) == 1, figures
    assert (out / "condition1-ansb" / "log.csv").stat().st_size > 0
    # The paper's speed figures show USV 1; every vessel's speed, and rudder under the
    # vessel model, is drawn beside them (issue 16).
    runs = [p for p in out.iterdir() if (p / "metrics.json").is_file()]
    assert len(runs) == 12 + 8
    for run in runs:
        assert (out / f"speeds-{run.name}.png").stat().st_size > 0
        assert (out / f"rudder-{run.name}.png").is_file() == run.name.startswith("nominal-"), run.name


@pytest.mark.parametrize("reading", READINGS)
def test_nominal_ansb_many_times_quicker_within_vmax_and_tracked(nominal, reading):
    _, rows = nominal
    assert set(rows) == {(r, m, safe) for r in READINGS for m in ("NSB", "ANSB") for safe in (2, 10)}
    for safe in (2, 10):
        nsb, ansb = rows[(reading, "NSB", safe)], rows[(reading, "ANSB", safe)]
        assert nsb["completed"] and ansb["completed"]
        assert nsb["voyage_time_s"] > 5000  # the paper: "more than 5000 s"
        assert ansb["voyage_time_s"] * 5 <= nsb["voyage_time_s"]
        assert ansb["max_expected_speed_mps"] <= ansb["v_max_mps"] + 1e-9
        assert ansb["speed_bound_violations"] == 0
        assert ansb["speed_tracking_rms_mps"] <= 0.2


@pytest.mark.parametrize("reading", [
    PER_VESSEL,
    pytest.param(BARYCENTRE, marks=pytest.mark.xfail(strict=True, reason=(
        "the nominal files' fixed slot assignment makes USV 2 cross USV 4 while the shape forms; under "
        "the logical rule only USV 4 gives way, and with Dolphin-I's dynamics they come within 4.8 m "
        "(10 m safe distance) and 0.7 m (2 m) (docs/paper-reproduction.md)"))),
])
def test_nominal_safety_under_ansb_logical_rule(nominal, reading):
    _, rows = nominal
    for r in rows.values():
        assert r["min_obstacle_clearance_m"] >= 0.0
    for safe in (2, 10):
        r = rows[(reading, "ANSB", safe)]
        assert r["inter_vessel_rule"] == "logical"
        assert r["min_inter_vessel_distance_m"] >= safe - 1.0


def _avoiding(log, vessel, other):
    """Seconds during which USV ``vessel`` avoided USV ``other`` (1-based)."""
    k = log.labels.index(f"avoid_usv_{other}")
    return float(log.active[:, vessel - 1, k].sum() * log.dt)


def test_nominal_give_way_and_mutual_avoidance_show_in_the_logs(nominal):
    out, _ = nominal
    ansb = SimLog.load(out / "nominal-ansb-10m")
    assert _avoiding(ansb, 3, 2) > 5.0  # USV 3 gives way to USV 2 (logical rule)
    assert all(_avoiding(ansb, 1, j) == 0 for j in range(2, 6))  # USV 1 never gives way
    nsb = SimLog.load(out / "nominal-nsb-10m")
    pairs = [(1, 4), (4, 1), (4, 5), (5, 4)]  # USVs 1, 4 and 5 avoid each other (symmetric)
    assert all(_avoiding(nsb, i, j) > 0 for i, j in pairs)


def test_no_nan_in_any_log(results):
    out, _ = results
    for folder in sorted(p for p in out.iterdir() if p.is_dir()):
        log = SimLog.load(folder)
        for name, value in log.__dict__.items():
            if isinstance(value, np.ndarray) and value.dtype.kind == "f":
                assert np.all(np.isfinite(value)), (folder.name, name)


def test_musv_run_reports_the_same_metrics_as_reproduce(results, tmp_path, paper_dir):
    from musv.cli import main

    out, _ = results
    run_dir = tmp_path / "run"
    assert main(["run", str(paper_dir / "condition2.toml"), "--method", "ansb",
                 "--out", str(run_dir), "--no-animation"]) == 0
    ours = json.loads((run_dir / "metrics.json").read_text())
    theirs = json.loads((out / "condition2-ansb" / "metrics.json").read_text())
    # The same run from the same file; made at two moments.
    mine, its = ours.pop("provenance"), theirs.pop("provenance")
    assert mine["scenario_sha256"] == its["scenario_sha256"] and mine["method"] == its["method"] == "ansb"
    assert ours == theirs
