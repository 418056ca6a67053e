"""What a boat can follow, measured (issue 16, part): avoidance switches, heading-command
jumps, rudder reversals, and the watchdog that reports a vessel held short of its goal.

Each count is checked on a log whose commands are set by hand, against the count
made by eye; the watchdog on runs that stall (an obstacle straight on the course
under NSB) and on runs that do not (a straight run; NSB's slow creep to its goal).
"""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers import make_scenario

from musv.cli import main
from musv.metrics import (
    compute_metrics,
    heading_jumps,
    hold_text,
    holds,
    rudder_reversals,
    switches_per_encounter,
)
from musv.scenario import load_scenario
from musv.simulate import simulate

STALL = """
[scenario]
name = "stall"
[simulation]
max_time_s = 600.0
[mission]
target_m = [300.0, 0.0]
[guidance]
method = "{method}"
[guidance.target_reaching]
gain_per_s = 0.005
[[vessel]]
position_m = [0.0, 0.0]
[[obstacles]]
centre_m = [150.0, 0.0]
radius_m = 10.0
influence_radius_m = 5.0
"""


@pytest.fixture(scope="module")
def straight():
    """Two vessels sailing apart in a straight line abreast, 40 m apart: nothing to avoid."""
    s = make_scenario([[0.0, 0.0], [0.0, 40.0]], target=(200, 20), method="ansb", safe=1.0)
    s = replace(s, formation=replace(s.formation, shape="custom", offsets=((0.0, -20.0), (0.0, 20.0)),
                                     orientation=0.0))
    return simulate(s)


def test_the_counts_of_a_straight_run_are_zero(straight):
    m = compute_metrics(straight)
    assert m.completed
    assert m.holds == [] and m.time_held_s == [0.0, 0.0]
    assert m.heading_jumps == [0, 0]
    assert m.avoidance_switches == [0, 0]
    assert m.rudder_reversals_per_100s == []  # the kinematic model has no rudder


def test_a_one_step_avoidance_is_two_switches_and_two_heading_jumps():
    """The chatter issue 16 measured: vessel 2 crosses behind vessel 1 to its slot astern,
    the avoidance level acts for one step, and the heading command jumps there and back."""
    s = make_scenario([[0.0, 0.0], [0.0, 10.0]], target=(200, 0), method="ansb", size=10.0, safe=1.0)
    log = simulate(s)
    m = compute_metrics(log)
    level = log.labels.index("avoid_usv_1")
    on = np.flatnonzero(log.active[:, 1, level])
    assert len(on) == 1  # one step
    assert m.avoidance_switches == [0, 2]
    assert m.heading_jumps == [0, 2]
    turn = np.degrees(np.abs(np.angle(np.exp(1j * (log.heading[on[0], 1] - log.heading[on[0] - 1, 1])))))
    assert turn > 30.0


def test_switches_are_counted_per_encounter(straight):
    """Vessel 1's avoidance level chatters for 10 steps, is off for 60 s, then acts once from
    t = 100 s to 110 s (two encounters: 10 switches, then 2); vessel 2's is on from the start
    to 5 s (one switch) and again 20 s later (within 30 s: the same encounter, 3 switches)."""
    level = straight.labels.index("avoid_usv_2")
    active = np.zeros_like(straight.active)
    t = straight.time
    dt = straight.dt
    k = lambda time: int(round(time / dt))  # noqa: E731
    active[k(20.0):k(20.0) + 10:2, 0, level] = True  # on, off, ... five times: 10 switches
    active[k(100.0):k(110.0), 0, level] = True
    level2 = straight.labels.index("avoid_usv_1")
    active[:k(5.0), 1, level2] = True
    active[k(25.0):k(26.0), 1, level2] = True
    assert t[-1] > 120.0
    log = replace(straight, active=active)
    assert switches_per_encounter(log) == [[10, 2], [3]]
    m = compute_metrics(log)
    assert m.avoidance_encounters == [2, 1] and m.max_switches_per_encounter == [10, 3]
    assert m.avoidance_switches == [12, 3]


def test_heading_jumps_are_counted_across_the_wrap(straight):
    heading = np.zeros_like(straight.heading)
    # Vessel 1: +40 deg, then -40 deg back (two jumps); a step from 179 to -179 deg is 2 deg (none).
    heading[10:20, 0] = math.radians(40.0)
    heading[30:, 0] = math.radians(179.0)
    heading[31:, 0] = math.radians(-179.0)
    # Vessel 2: 29 deg steps (none), then one of 31 deg.
    heading[:, 1] = np.minimum(np.arange(len(heading)), 5) * math.radians(29.0)
    heading[40:, 1] += math.radians(31.0)
    log = replace(straight, heading_reference=heading)
    assert heading_jumps(log) == [3, 1]  # vessel 1: 0->40, 40->0, 0->179
    # A log without the autopilot's reference (a live session's): eq. 7's heading is counted.
    assert heading_jumps(replace(straight, heading=heading, heading_reference=None)) == [3, 1]


def test_heading_jumps_count_what_the_autopilot_was_handed(straight):
    """Under a turn-rate limit eq. 7's heading may jump while the reference does not."""
    jumping = np.zeros_like(straight.heading)
    jumping[10:, :] = math.radians(90.0)
    limited = np.minimum(np.arange(len(jumping))[:, None] * math.radians(5.0), math.radians(90.0))
    log = replace(straight, heading=jumping, heading_reference=np.broadcast_to(limited, jumping.shape))
    assert heading_jumps(log) == [0, 0]
    assert heading_jumps(replace(log, heading_reference=None)) == [1, 1]


def test_rudder_reversals_count_swings_beyond_5_deg_from_side_to_side(straight):
    t = len(straight.time)
    rudder = np.zeros((t, 2))
    # Vessel 1: +10, 0 (within the thresholds: no side), -10, +3 (none), -7 (the same side), +20:
    # two reversals, + to - and - to +.
    for k, value in enumerate([10, 0, -10, 3, -7, 20]):
        rudder[10 * k:10 * (k + 1), 0] = math.radians(value)
    rudder[:, 1] = math.radians(4.9) * np.sign(np.sin(np.arange(t)))  # within +-5 deg: none
    log = replace(straight, command=np.stack([rudder, np.zeros((t, 2))], axis=-1),
                  command_names=("rudder", "voltage"))
    assert rudder_reversals(log) == [2, 0]
    m = compute_metrics(log)
    duration = straight.time[-1] - straight.time[0]
    assert m.rudder_reversals_per_100s == pytest.approx([200.0 / duration, 0.0])


@pytest.mark.parametrize("method", ["nsb", "ansb"])
def test_the_watchdog_reports_a_vessel_held_by_an_obstacle_on_its_course(tmp_path, method):
    path = tmp_path / "stall.toml"
    path.write_text(STALL.format(method=method), encoding="utf-8")
    log = simulate(load_scenario(path))
    found = holds(log)
    assert not log.completed
    assert found, "the vessel stopped at the obstacle's safe distance and nobody said so"
    last = found[-1]
    assert last["vessel"] == 1 and last["until_s"] == log.time[-1]
    # Held where it stopped: on the course, at the edge of the 15 m safe distance.
    assert abs(last["y_m"]) < 2.0 and 130.0 < last["x_m"] < 140.0
    # It had sailed there at most 1.5 m/s, so it cannot have been held before 135 / 1.5 s less a minute.
    assert found[0]["since_s"] >= 135.0 / 1.5 - 60.0
    m = compute_metrics(log)
    assert m.time_held_s[0] == pytest.approx(sum(h["until_s"] - h["since_s"] for h in found))
    assert hold_text(last).startswith("USV1 held near (")


def test_musv_run_says_which_vessel_was_held_and_exits_3(tmp_path, capsys):
    path = tmp_path / "stall.toml"
    path.write_text(STALL.format(method="nsb"), encoding="utf-8")
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--no-animation"]) == 3
    err = capsys.readouterr().err
    assert "USV1 held near (" in err
    # The time-limit warning names it, where, since when and how far short.
    said = r"time limit .* arrived \(exit status 3\):\n  USV1 held near \(1[34]\d\.\d, -?\d\.\d\) m "
    assert re.search(said + r"since t = \d+ s, 1[56]\d\.\d m short of its goal", err), err
    report = (tmp_path / "out" / "report.html").read_text(encoding="utf-8")
    assert "Vessels held" in report and "Short of their goals: USV1 held near" in report


def test_nsb_creeping_to_its_goal_is_not_held():
    """NSB's constant gain brings a vessel in at rate lambda_c: slow, but never held."""
    s = make_scenario([[0.0, 0.0]], target=(60, 0), method="nsb", size=1e-9)
    s = replace(s, simulation=replace(s.simulation, max_time=3000.0))
    log = simulate(s)
    speed = np.linalg.norm(log.velocity[-100:, 0], axis=-1)
    assert speed.max() < 0.02  # it creeps
    assert holds(log) == []


def test_every_gallery_run_is_never_held():
    examples = Path(__file__).resolve().parents[1] / "scenarios" / "examples"
    for name in ("harbour-entrance", "reconfigure-gap"):
        s = load_scenario(examples / f"{name}.toml")
        s = replace(s, simulation=replace(s.simulation, model="kinematic", dt=1.0))
        assert holds(simulate(s)) == [], name
