"""Scenario files: the paper's load, and each class of mistake gets one clear message."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from musv.cli import main
from musv.exceptions import ScenarioError
from musv.scenario import load_scenario

GOOD = """
[mission]
target_m = [100.0, 0.0]

[[vessel]]
position_m = [0.0, 0.0]

[[vessel]]
position_m = [0.0, 10.0]
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "case.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_paper_conditions_load_with_paper_values(paper_dir):
    s = load_scenario(paper_dir / "condition1.toml")
    assert s.target == (800.0, 100.0)
    assert s.initial_positions().tolist() == [[1, -10], [6, -20], [4, 20], [8, 10], [10, 1]]
    assert s.obstacles[0].centre == (300.0, 10.0)
    assert s.obstacles[0].safe_distance == pytest.approx(24.0)
    assert s.simulation.dt == 1.0
    assert all(v.v_max == 1.5 for v in s.vessels)
    gains = s.guidance.params
    assert gains["target_reaching"].gain_per_s == 0.001
    assert gains["formation"].gain_per_s == 0.020
    assert gains["collision_avoidance"].gain_per_s == 0.025
    assert load_scenario(paper_dir / "condition2.toml").target == (400.0, 300.0)
    assert load_scenario(paper_dir / "condition3.toml").target == (2000.0, 800.0)


def test_minimal_file_gets_documented_defaults(tmp_path):
    s = load_scenario(write(tmp_path, GOOD))
    assert s.guidance.method == "ansb"
    assert s.guidance.priority == ("collision_avoidance", "target_reaching", "formation")
    assert s.vessels[1].name == "USV2"


BAD = [
    ("(file)", "no such file", None),
    ("(syntax)", "not valid TOML", "[mission\ntarget_m = 1"),
    ("mission", "missing table", "[[vessel]]\nposition_m = [0, 0]\n"),
    ("mission.target_m", "pair of numbers", GOOD.replace("[100.0, 0.0]", "[100.0]")),
    ("mission.target_m", "pair of numbers", GOOD.replace("[100.0, 0.0]", '"north"')),
    ("vessel", "missing", "[mission]\ntarget_m = [1, 2]\n"),
    ("vessel[1].position_m", "missing", GOOD.replace("position_m = [0.0, 10.0]", 'name = "B"')),
    ("simulation.dt_s", "> 0", GOOD + "[simulation]\ndt_s = -1\n"),
    ("simulation.dt_s", "a number", GOOD + '[simulation]\ndt_s = "fast"\n'),
    ("fleet.v_max_mps", "> 0", GOOD + "[fleet]\nv_max_mps = 0\n"),
    ("guidance.method", "did you mean 'ansb'", GOOD + '[guidance]\nmethod = "ansbb"\n'),
    ("guidance.priority", "unknown task kind", GOOD + '[guidance]\npriority = ["target"]\n'),
    ("guidance.priority", "once", GOOD + '[guidance]\npriority = ["formation", "formation"]\n'),
    ("guidance.formation.treshold_m", "did you mean 'threshold_m'",
     GOOD + "[guidance.formation]\ntreshold_m = 3\n"),
    ("guidance.collision_avoidance.inter_vessel_rule", "one of 'logical', 'symmetric'",
     GOOD + '[guidance.collision_avoidance]\ninter_vessel_rule = "polite"\n'),
    ("guidance.target_reaching.regulation_radius_m", "> 0",
     GOOD + "[guidance.target_reaching]\nregulation_radius_m = 0\n"),
    ("formation.offsets_m", "one per vessel",
     GOOD + '[formation]\nshape = "custom"\noffsets_m = [[1, 0]]\n'),
    ("obstacles[0].radius_m", "missing", GOOD + "[[obstacles]]\ncentre_m = [50, 0]\n"),
    ("vessel[0].position_m", "starts inside obstacles[0]",
     GOOD + "[[obstacles]]\ncentre_m = [1, 0]\nradius_m = 5\n"),
    ("vesel", "did you mean 'vessel'", GOOD + "[[vesel]]\nposition_m = [1, 1]\n"),
    ("simulation.max_time_s", "at least one step", GOOD + "[simulation]\ndt_s = 2\nmax_time_s = 1\n"),
    ("vessel", "got none", "vessel = []\n[mission]\ntarget_m = [1, 2]\n"),
    ("formation.offsets_m", "one per vessel",
     GOOD + '[formation]\nshape = "custom"\noffsets_m = [[nan, 0], [0, 0]]\n'),
    ("formation.offsets_m", "only used with shape", GOOD + "[formation]\noffsets_m = [[1, 0], [0, 0]]\n"),
    ("simulation.model", "one of 'kinematic', 'nomoto'", GOOD + '[simulation]\nmodel = "dolphin"\n'),
    ("simulation.heading_pid", "[Kp, Ki, Kd]", GOOD + "[simulation]\nheading_pid = [1, 2]\n"),
    ("fleet.nomoto.T_s", "T_s", GOOD + "[fleet.nomoto]\nT_s = 0\n"),
    ("fleet.nomoto.rudder_limit_deg", "<= 90", GOOD + "[fleet.nomoto]\nrudder_limit_deg = 100\n"),
    ("vessel[1].nomoto.voltage_max_V", "forward speed",
     GOOD + "[vessel.nomoto]\nk3 = -5.0\nvoltage_max_V = 1.0\n"),
    ("guidance.task_set", "one of 'per-vessel', 'barycentre'", GOOD + '[guidance]\ntask_set = "centre"\n'),
    ("vessel[1].name", "vessel[0]'s name too",
     GOOD.replace("position_m = [0.0, 0.0]", 'position_m = [0.0, 0.0]\nname = "A"')
     .replace("position_m = [0.0, 10.0]", 'position_m = [0.0, 10.0]\nname = "A"')),
    ("guidance.task_set", "which has neither",
     GOOD + '[guidance]\ntask_set = "barycentre"\npriority = ["collision_avoidance"]\n'),
    ("simulation.heading_rate_limit", "one of 'off', 'model', 'stated'",
     GOOD + '[simulation]\nheading_rate_limit = "on"\n'),
    ("simulation.heading_rate_limit", "expected heading_rate_deg_s beside",
     GOOD + '[simulation]\nheading_rate_limit = "stated"\n'),
    ("simulation.heading_rate_deg_s", "read only with heading_rate_limit = \"stated\"",
     GOOD + '[simulation]\nheading_rate_limit = "model"\nheading_rate_deg_s = 5\n'),
    ("simulation.heading_rate_deg_s", "> 0",
     GOOD + '[simulation]\nheading_rate_limit = "stated"\nheading_rate_deg_s = 0\n'),
]


def test_the_barycentre_reading_keeps_the_gains_of_the_tasks_it_replaces(tmp_path):
    s = load_scenario(write(tmp_path, GOOD + '[guidance]\ntask_set = "barycentre"\n'
                            "[guidance.formation]\ngain_per_s = 0.05\n"))
    assert s.guidance.stack == ("collision_avoidance", "barycentre_formation")
    assert s.guidance.params["formation"].gain_per_s == 0.05
    assert s.guidance.params["target_reaching"].gain_per_s == 0.001  # its default, read all the same


@pytest.mark.parametrize(("field", "fragment", "text"), BAD, ids=[b[0] + ":" + b[1] for b in BAD])
def test_each_mistake_names_file_field_and_expectation(tmp_path, field, fragment, text):
    path = tmp_path / "missing.toml" if text is None else write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    err = info.value
    assert err.field == field
    assert fragment in str(err)
    assert str(path) in str(err)


def test_cli_reports_a_mistake_without_traceback(tmp_path, capsys):
    path = write(tmp_path, GOOD + '[guidance]\nmethod = "fast"\n')
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "guidance.method" in err and str(path) in err
    assert "Traceback" not in err


def test_degrees_only_at_the_edge(tmp_path):
    s = load_scenario(write(tmp_path, GOOD.replace("position_m = [0.0, 0.0]",
                                                   "position_m = [0.0, 0.0]\nheading_deg = 90")))
    assert math.isclose(s.vessels[0].heading, math.pi / 2)


def test_custom_offsets_not_centred_are_recentred_with_warning(tmp_path):
    text = GOOD + '[formation]\nshape = "custom"\noffsets_m = [[10, 0], [0, 0]]\n'
    with pytest.warns(UserWarning, match="re-centred"):
        s = load_scenario(write(tmp_path, text))
    with pytest.warns(UserWarning):
        assert np.allclose(s.slot_offsets().mean(axis=0), 0.0)


def test_a_scenario_changed_in_code_can_be_checked(paper_dir):
    from dataclasses import replace

    from musv.scenario import check_scenario

    s = load_scenario(paper_dir / "condition1.toml")
    check_scenario(s)
    moved = replace(s, obstacles=(replace(s.obstacles[0], centre=(1.0, -10.0)),))
    with pytest.raises(ScenarioError, match="starts inside obstacles"):
        check_scenario(moved)


@pytest.mark.parametrize(("content", "fragment"), [
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "is not UTF-8 text (byte 0 on line 1 is 0x89)"),
    ("[mission]\ntarget_m = [1, 2]\n".encode("utf-16"), "UTF-16"),
    (b"\xef\xbb\xbf" + GOOD.encode(), "byte-order mark"),
    (GOOD.encode() + b"# caf\xe9\n", "is not UTF-8 text"),
])
def test_a_file_that_is_not_utf8_is_refused_with_a_reason(tmp_path, content, fragment):
    path = tmp_path / "odd.toml"
    path.write_bytes(content)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.field == "(file)"
    assert fragment in str(info.value) and str(path) in str(info.value)


def test_the_heading_rate_limit_reads_in_degrees_and_from_the_model(tmp_path):
    assert load_scenario(write(tmp_path, GOOD)).heading_rates().tolist() == [math.inf, math.inf]
    stated = load_scenario(write(tmp_path, GOOD + '[simulation]\nheading_rate_limit = "stated"\n'
                                                 "heading_rate_deg_s = 9\n"))
    assert np.allclose(stated.heading_rates(), math.radians(9.0))
    model = load_scenario(write(tmp_path, GOOD + '[simulation]\nheading_rate_limit = "model"\n'
                                                "[vessel.nomoto]\nK_per_s = 0.5\nalpha_s2_per_deg2 = 0.0\n"))
    # Without the cubic term the steady yaw rate at full rudder is K delta_max (eq. 6):
    # Dolphin-I's for the first vessel, the second's own K = 0.5 1/s at 35 deg.
    rates = model.heading_rates()
    assert math.isclose(rates[1], 0.5 * math.radians(35.0), rel_tol=1e-12)
    p = model.vessels[0].nomoto
    r = rates[0]
    assert math.isclose(r + p.alpha_rad * r**3, p.K * p.rudder_limit, rel_tol=1e-9)
    assert math.isclose(math.degrees(r), 6.98, abs_tol=0.01)  # Dolphin-I: 7.0 deg/s
