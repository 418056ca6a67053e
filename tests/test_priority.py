"""`musv priority`: the paper's vector-graph method (II.B, Figs. 2-3) and every order scored.

The whole-run tests use the paper's condition 1 with a shortened time limit
(``SHORT``): the ANSB order target reaching > formation arrives at about
791 s, so the ranking is the one of the full 20000 s limit, at a fraction of
the run time (an order that never arrives would otherwise sail to 20000 s).
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers import make_scenario
from hypothesis import given, settings
from hypothesis import strategies as st

from musv.cli import main
from musv.exceptions import ScenarioError
from musv.fleet import FleetState
from musv.guidance import Guidance
from musv.nsb import fuse
from musv.scenario import load_scenario
from musv.studies.priority.analysis import (
    RunScore,
    Settings,
    analyse,
    formation_iae,
    rank_runs,
    recommend,
    time_to_form_up,
)
from musv.studies.priority.orders import (
    Candidate,
    PriorityError,
    candidate_orders,
    candidates,
    validate_behaviours,
)
from musv.studies.priority.report import ranking_csv
from musv.studies.priority.vector_graph import angle_deg, fuse_at, vector_graph_fusion

ROOT = Path(__file__).resolve().parents[1]
CONDITION1 = ROOT / "scenarios" / "paper" / "condition1.toml"
SHORT = "1000"  # s, time limit of the condition-1 runs in these tests
CA, TR, F = "collision_avoidance", "target_reaching", "formation"


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _tr_above_f(order: str | tuple[str, ...]) -> bool:
    kinds = order.split(">") if isinstance(order, str) else list(order)
    return kinds.index(TR) < kinds.index(F)


# --- orders and their checks ---------------------------------------------------------------


def test_orders_every_permutation_and_pinning():
    assert len(candidate_orders((CA, TR, F))) == 6
    pinned = candidate_orders((CA, TR, F), CA)
    assert pinned == ((CA, TR, F), (CA, F, TR))
    five = candidate_orders(tuple("abcde"))
    assert len(five) == 120 == len(set(five))
    assert len(candidate_orders(tuple("abcde"), "c")) == 24
    with pytest.raises(PriorityError, match="--pin formation: not one of"):
        candidate_orders((CA, TR), F)


def test_candidates_end_with_the_weighted_sum_baseline():
    cands = candidates((CA, TR, F), CA, "successive")
    assert [c.baseline for c in cands] == [False, False, True]
    assert cands[-1].label == "weighted sum (collision_avoidance + target_reaching + formation)"
    assert cands[0].slug == "collision_avoidance-target_reaching-formation"
    with pytest.raises(PriorityError, match="no priority order to rank"):
        candidates((CA, TR, F), CA, "weighted")


def test_single_behaviour_is_refused_with_a_clear_message():
    with pytest.raises(ScenarioError, match=r"guidance.priority: lists 1 behaviour \('formation'\)"):
        validate_behaviours(["formation"], source="one.toml")


def test_more_than_five_behaviours_is_refused_with_a_clear_message():
    six = ["a", "b", "c", "d", "e", "f"]
    with pytest.raises(ScenarioError, match=r"lists 6 behaviours .* at most 5 .*6! = 720"):
        validate_behaviours(six)
    assert validate_behaviours(six[:5]) == tuple(six[:5])
    with pytest.raises(ScenarioError, match="once"):
        validate_behaviours(["a", "a"])


def test_the_subcommand_module_is_light_to_import():
    code = ("import sys, musv.studies.priority, musv.cli.priority; "
            "heavy = [m for m in ('numpy', 'matplotlib', 'musv.guidance') if m in sys.modules]; "
            "assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_cli_single_behaviour_scenario_gets_one_line(tmp_path, capsys):
    text = CONDITION1.read_text(encoding="utf-8").replace(
        'priority = ["collision_avoidance", "target_reaching", "formation"]',
        'priority = ["formation"]')
    path = tmp_path / "one.toml"
    path.write_text(text, encoding="utf-8")
    assert main(["priority", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith(f"musv: error: {path}: guidance.priority: lists 1 behaviour")
    assert not (tmp_path / "out").exists()


def test_cli_malformed_scenario_and_bad_option_get_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(CONDITION1.read_text(encoding="utf-8").replace('method = "ansb"',
                                                                   'method = "ansbb"'))
    assert main(["priority", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "guidance.method" in err[0] and "did you mean 'ansb'" in err[0]
    assert main(["priority", str(CONDITION1), "--vessel", "9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["musv: error: --vessel: expected 1 to 5, got 9"]
    assert main(["priority", str(CONDITION1), "--pin", "formaton"]) == 2
    assert "--pin formaton: not one of" in capsys.readouterr().err


# --- the vector graph against hand computations -----------------------------------------------


def test_vector_graph_by_hand_one_vessel():
    # Target reaching (rank 1, J_c = u^T) with v_c = (1, 0); formation (J_f = I)
    # with v_f = (0.5, 0.5), i.e. the desired formation point lies along (1, 1).
    v_c, v_f = np.array([[1.0, 0.0]]), np.array([[0.5, 0.5]])
    u = np.array([[[1.0, 0.0]]])
    eye = np.eye(2)[None]
    active = np.ones((1, 2), dtype=bool)
    # Fig. 3, target above formation: v_c + (I - u u^T) v_f = (1, 0.5), for both fusions.
    vg = vector_graph_fusion(np.stack([v_c, v_f], axis=1), active)
    engine = fuse([u, eye], [v_c, v_f])
    np.testing.assert_allclose(vg.velocity, [[1.0, 0.5]])
    np.testing.assert_allclose(engine.velocity, [[1.0, 0.5]])
    np.testing.assert_allclose(vg.contributions[0, 1], [0.0, 0.5])
    # Fig. 2, formation above target: the vector graph adds v_c's part normal to
    # v_f, (0.5, -0.5), giving (1, 0); the engine's J_f = I leaves no null space.
    vg2 = vector_graph_fusion(np.stack([v_f, v_c], axis=1), active)
    engine2 = fuse([eye, u], [v_f, v_c])
    np.testing.assert_allclose(vg2.velocity, [[1.0, 0.0]], atol=1e-15)
    np.testing.assert_allclose(engine2.velocity, [[0.5, 0.5]])
    to_point = np.array([1.0, 1.0])
    assert angle_deg(vg.velocity[0], to_point) == pytest.approx(45.0 - math.degrees(math.atan(0.5)))
    assert angle_deg(vg2.velocity[0], to_point) == pytest.approx(45.0)
    assert angle_deg(engine2.velocity[0], to_point) == pytest.approx(0.0, abs=1e-12)
    assert np.isnan(angle_deg(np.zeros(2), to_point))


def test_fusion_at_a_state_matches_the_hand_computation():
    # Two vessels, NSB (constant gains, no speed bound): vessel 1 is checked.
    s = make_scenario([(0.0, -6.0), (3.0, 9.0)], target=(200.0, 40.0), method="nsb")
    s = replace(s, guidance=replace(s.guidance, priority=(TR, F)))
    fleet = FleetState.at_rest(s.initial_positions())
    memory = Guidance.from_scenario(s).initial_memory(fleet)
    p = fleet.positions[0]
    goal = s.goals()[0]
    x_f = fleet.positions.mean(axis=0) + s.slot_offsets()[0]
    v_c = 0.001 * (goal - p)  # eq. 9, lambda_c = 0.001 1/s
    v_f = 0.020 * (x_f - p)  # eq. 15 (with the sign that drives to the slot), lambda_f = 0.020 1/s
    u = (goal - p) / np.linalg.norm(goal - p)
    expected = v_c + (np.eye(2) - np.outer(u, u)) @ v_f
    graph, engine = fuse_at(s, Candidate((TR, F), "successive"), fleet, memory, 0)
    np.testing.assert_allclose(graph.fused[0], expected, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(engine.fused[0], expected, rtol=1e-12, atol=1e-15)
    heading = math.atan2(expected[1], expected[0])
    to_xf = math.atan2(*(x_f - p)[::-1])
    to_goal = math.atan2(*(goal - p)[::-1])
    assert graph.angle_to_formation_point_deg[0] == pytest.approx(abs(math.degrees(heading - to_xf)))
    assert graph.angle_to_goal_deg[0] == pytest.approx(abs(math.degrees(heading - to_goal)))
    # Reverse order: the vector graph keeps v_c's part normal to v_f; the engine keeps v_f alone.
    graph2, engine2 = fuse_at(s, Candidate((F, TR), "successive"), fleet, memory, 0)
    w = v_f / np.linalg.norm(v_f)
    np.testing.assert_allclose(graph2.fused[0], v_f + (np.eye(2) - np.outer(w, w)) @ v_c, atol=1e-15)
    np.testing.assert_allclose(engine2.fused[0], v_f, atol=1e-15)
    np.testing.assert_allclose(engine2.contribution[0, 1], 0.0, atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(a=st.floats(0.05, 2.0), b=st.floats(0.05, 2.0), theta=st.floats(1.0, 179.0),
       turn=st.floats(-180.0, 180.0))
def test_which_order_points_closer_to_the_formation_point(a, b, theta, turn):
    # II.B's argument, made exact: with v_f (toward the formation point) and
    # v_c at an angle theta, Fig. 3's order (target above formation) points
    # closer to the formation point when theta < 90 deg and |v_c| >= |v_f| cos theta,
    # Fig. 2's order when theta > 90 deg (docs/priority.md).
    r = np.radians(turn)
    rot = np.array([[np.cos(r), -np.sin(r)], [np.sin(r), np.cos(r)]])
    v_f = rot @ np.array([a, 0.0])
    v_c = rot @ (b * np.array([np.cos(np.radians(theta)), np.sin(np.radians(theta))]))
    active = np.ones((1, 2), dtype=bool)
    fig3 = vector_graph_fusion(np.array([[v_c, v_f]]), active).velocity[0]
    fig2 = vector_graph_fusion(np.array([[v_f, v_c]]), active).velocity[0]
    a3, a2 = angle_deg(fig3, v_f), angle_deg(fig2, v_f)
    if theta < 90.0 and b >= a * np.cos(np.radians(theta)):
        assert a3 <= a2 + 1e-9
    elif theta > 90.0:
        assert a2 < a3


# --- scores and the ranking rule ----------------------------------------------------------------


def test_time_to_form_up_and_iae():
    t = np.arange(6.0)
    e = np.array([[5, 1], [1, 1], [4, 1], [1, 2], [0.5, 1], [0.2, 0.1]], dtype=float)
    assert time_to_form_up(t, e, 3.0) == 3.0  # after the 4 m at t = 2 it stays below 3 m
    assert time_to_form_up(t, e, 6.0) == 0.0
    assert math.isnan(time_to_form_up(t, e[[0, 1, 2, 3, 4, 0]], 3.0))
    assert formation_iae(e, 2.0) == pytest.approx(2.0 * e.mean(axis=1).sum())


def _score(order, *, arrived=True, sail=100.0, iae=200.0, sep=4.0, clear=3.0, viol=0,
           baseline=False):
    return RunScore(
        candidate=Candidate(order, "weighted" if baseline else "successive"), arrived=arrived,
        end_time_s=sail if arrived else 500.0, sailing_time_s=sail if arrived else math.nan,
        time_to_form_up_s=50.0, formation_iae_m_s=iae, min_inter_vessel_distance_m=sep,
        closest_pair=(1, 2), min_obstacle_clearance_m=clear, closest_obstacle=1,
        speed_bound_violations=viol, max_expected_speed_mps=1.0)


def test_ranking_is_safety_then_arrival_then_bound_then_score():
    settings_ = Settings(min_separation_m=2.5, form_up_tolerance_m=3.0, formation_radius_m=20.0,
                         formation_weight=1.0, max_time_s=500.0)
    runs = [
        _score(("a", "b", "c"), clear=-1.0),                 # enters an obstacle
        _score(("a", "c", "b"), arrived=False),              # never arrives
        _score(("b", "a", "c"), sail=90.0, iae=400.0),       # score 90 + 20 = 110
        _score(("b", "c", "a"), sail=100.0, iae=100.0),      # score 100 + 5 = 105
        _score(("c", "a", "b"), viol=3, sail=10.0),          # plans above v_max
        _score(("c", "b", "a"), sep=1.0),                    # two vessels 1 m apart
        _score(("a", "b", "c"), sail=50.0, iae=0.0, clear=-0.5, baseline=True),
    ]
    ranked = rank_runs(runs, settings_)
    # the unsafe ones last, among themselves by the same rule (score, then enumeration order)
    assert [(r.run.candidate.order, r.run.candidate.baseline) for r in ranked] == [
        (("b", "c", "a"), False), (("b", "a", "c"), False), (("c", "a", "b"), False),
        (("a", "c", "b"), False), (("a", "b", "c"), True), (("a", "b", "c"), False),
        (("c", "b", "a"), False)]
    assert [r.rank for r in ranked] == list(range(1, 8))
    assert ranked[0].score_s == pytest.approx(105.0)
    assert "plans above v_max at 3 samples" in ranked[2].verdict
    assert math.isnan(ranked[3].score_s)
    assert "does not arrive" in ranked[3].verdict
    assert "enters obstacle 1 (0.50 m deep)" in ranked[4].verdict
    assert "enters obstacle 1 (1.00 m deep)" in ranked[5].verdict
    assert "USV1 and USV2 come 1.00 m apart" in ranked[6].verdict
    rec = recommend(ranked)
    assert rec.order == ("b", "c", "a") and rec.ok
    assert "best score, 105 s" in rec.sentence and "110 s for b > a > c" in rec.sentence
    assert rec.line.startswith("recommendation: b > c > a: ")


def test_recommendation_when_no_order_is_acceptable():
    settings_ = Settings(2.5, 3.0, 20.0, 1.0, 500.0)
    ranked = rank_runs([_score(("a", "b"), arrived=False), _score(("b", "a"), clear=-2.0),
                        _score(("a", "b"), baseline=True)], settings_)
    rec = recommend(ranked)
    assert not rec.ok and rec.order == ("a", "b")
    assert "no order is safe" in rec.sentence
    assert "the weighted-sum baseline ranks higher" in rec.sentence


# --- the paper's condition 1 ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def condition1_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("priority") / "c1"
    assert main(["priority", str(CONDITION1), "--out", str(out), "--workers", "2",
                 "--max-time", SHORT]) == 0
    return out


def test_condition1_ranks_target_reaching_above_formation(condition1_run, capsys):
    rows = _rows(condition1_run / "ranking.csv")
    orders = [r for r in rows if r["fusion"] != "weighted-sum"]
    assert len(orders) == 2 and all(r["order"].startswith(CA + ">") for r in orders)
    assert rows[0]["rank"] == "1" and _tr_above_f(rows[0]["order"])
    assert rows[0]["safe"] == rows[0]["arrived"] == "true"
    # formation above target reaching (J_f = I: nothing passes below it) never arrives
    reverse = next(r for r in orders if not _tr_above_f(r["order"]))
    assert reverse["arrived"] == "false" and reverse["sailing_time_s"] == ""
    recommendation = (condition1_run / "recommendation.txt").read_text(encoding="utf-8")
    assert recommendation.startswith(f"recommendation: {CA} > {TR} > {F}: ")
    assert recommendation.strip() in (condition1_run / "ranking.md").read_text(encoding="utf-8")


def test_condition1_has_the_weighted_sum_baseline_row(condition1_run):
    rows = _rows(condition1_run / "ranking.csv")
    baseline = [r for r in rows if r["fusion"] == "weighted-sum"]
    assert len(baseline) == 1
    assert baseline[0]["candidate"].startswith("weighted sum (")
    row = baseline[0]
    assert row["arrived"] in ("true", "false")
    if row["arrived"] == "true":
        # the score is T_sail + w IAE_f / R, w and IAE_f >= 0: never below the sailing time
        assert float(row["score_s"]) >= float(row["sailing_time_s"]) - 0.05 > 0.0
    else:
        assert row["score_s"] == "" and row["sailing_time_s"] == ""
        assert "does not arrive" in row["verdict"]


def test_condition1_vector_graph_at_start_points_closer_for_target_above_formation(condition1_run):
    rows = [r for r in _rows(condition1_run / "instantaneous.csv")
            if r["sample"] == "0" and r["vessel"] == "USV1" and r["fusion"] == "vector_graph"]
    angle = {_tr_above_f(r["candidate"].replace(" > ", ">")): float(r["angle_to_formation_point_deg"])
             for r in rows}
    assert set(angle) == {True, False}
    assert angle[True] < angle[False]
    for slug in (f"{CA}-{TR}-{F}", f"{CA}-{F}-{TR}"):
        assert (condition1_run / f"vector-graph-{slug}.png").stat().st_size > 10_000


def test_condition1_ranking_is_reproducible(condition1_run, tmp_path):
    again = tmp_path / "again"
    assert main(["priority", str(CONDITION1), "--out", str(again), "--workers", "2",
                 "--max-time", SHORT]) == 0
    for name in ("ranking.csv", "ranking.md", "instantaneous.csv", "recommendation.txt"):
        assert (again / name).read_bytes() == (condition1_run / name).read_bytes(), name


def test_condition1_unpinned_top_pinned_order_has_target_above_formation():
    s = load_scenario(CONDITION1)
    analysis = analyse(s, pin=None, workers=2, n_samples=2,
                       settings=Settings.for_scenario(s, max_time_s=float(SHORT)))
    orders = [r for r in analysis.ranked if not r.run.candidate.baseline]
    assert len(orders) == 6 and len(analysis.ranked) == 7
    pinned = [r for r in orders if r.run.candidate.order[0] == CA]
    assert _tr_above_f(pinned[0].run.candidate.order)
    assert _tr_above_f(analysis.recommendation.order)
    # an acceptable order is never ranked below one that is not
    ok = [r.ok for r in analysis.ranked]
    assert ok == sorted(ok, reverse=True)


def test_worker_count_does_not_change_the_table():
    s = make_scenario([(0.0, -6.0), (3.0, 9.0), (-2.0, 2.0)], target=(120.0, 10.0),
                      obstacles=[((60.0, 5.0), 8.0, 2.0)])
    s = replace(s, simulation=replace(s.simulation, max_time=400.0))
    one = analyse(s, workers=1, n_samples=3)
    two = analyse(s, workers=2, n_samples=3)
    assert ranking_csv(one) == ranking_csv(two)
    assert len(one.instants) == 3 * (2 * 2 + 1)  # samples x (orders x 2 fusions + baseline)
