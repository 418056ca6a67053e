"""``musv live`` compiles everything before it arms anything (issue 18).

In a subprocess with its own empty Numba cache (so that what earlier tests
compiled cannot hide a miss): ``musv live SCENARIO --warm-up`` through the
command line's entry, then a bridge session offline (ticks, a vessel lost and
back, the session log and its save, the command messages), fed through
pymavlink's wire format by telemetry of its own, not the warm-up's. No
compiled function of the package may gain a signature during the session,
and its first tick must take less than one guidance period.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
pytest.importorskip("pymavlink")

from musv.cli import main  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "scenarios" / "paper" / "nominal" / "ansb-2m.toml"

SESSION = r'''
import contextlib, gc, io, json, math, sys, tempfile, time
from dataclasses import replace
from pathlib import Path

from numba.core.dispatcher import Dispatcher

def compiled():
    """Every compiled function of the package: its name -> its signatures."""
    out = {}
    for obj in gc.get_objects():
        if isinstance(obj, Dispatcher) and (obj.py_func.__module__ or "").startswith("musv"):
            out[f"{obj.py_func.__module__}.{obj.py_func.__qualname__}@{id(obj):x}"] = [
                str(s) for s in obj.signatures]
    return out

from musv.cli import main

path = sys.argv[1]
stdout = io.StringIO()
with contextlib.redirect_stdout(stdout):
    rc = main(["live", path, "--warm-up"])
result = {"cli_rc": rc, "cli_out": stdout.getvalue()}

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from musv.bridges.mavlink import rover
from musv.bridges.mavlink.live import Bridge, command_message
from musv.bridges.mavlink.warm_up import rehearsal
from musv.output.run_folder import save_log
from musv.scenario import load_scenario

before = compiled()
scenario = load_scenario(path)
bridge = Bridge(scenario, scenario.live)
senders = [mavlink.MAVLink(None, srcSystem=i + 1, srcComponent=1) for i in range(scenario.n_vessels)]
receivers = [mavlink.MAVLink(None) for _ in senders]
base = rover.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | rover.MAV_MODE_FLAG_SAFETY_ARMED

def feed(now, silent=()):
    for i, v in enumerate(scenario.vessels):
        if i in silent:
            continue
        boot = 5000 + int(now * 1000)
        h = v.heading + 0.01 * now
        north = v.position[0] + 0.3 * now * math.cos(v.heading)
        east = v.position[1] + 0.3 * now * math.sin(v.heading)
        for msg in (mavlink.MAVLink_heartbeat_message(rover.MAV_TYPE_SURFACE_BOAT,
                                                      rover.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
                                                      int(rover.RoverMode.GUIDED), rover.MAV_STATE_ACTIVE, 3),
                    mavlink.MAVLink_local_position_ned_message(boot, north, east, 0.0,
                                                               0.3 * math.cos(v.heading),
                                                               0.3 * math.sin(v.heading), 0.0),
                    mavlink.MAVLink_attitude_message(boot, 0.0, 0.0, h, 0.0, 0.0, 0.01)):
            bridge.handle(receivers[i].parse_char(bytearray(msg.pack(senders[i]))), now, (i,))

period = bridge.period
now = 1.0
feed(now)
bridge.start(now)
t = time.perf_counter()
commands = bridge.tick(now)
first_tick = time.perf_counter() - t
worst = 0.0
lost = min(2, scenario.n_vessels - 1)
states = []
for k in range(1, 40):
    now += period
    feed(now, silent=(lost,) if 3 <= k < 14 else ())
    t = time.perf_counter()
    commands = bridge.tick(now)
    worst = max(worst, time.perf_counter() - t)
    states.append(bridge.telemetry[lost].lost)
    for kind in ("velocity", "attitude"):
        for cmd in commands:
            command_message(mavlink, cmd, kind, cmd.vessel + 1, 1, int(now * 1000))
log = bridge.session_log(interrupted=True, meta={"links": [], "speedup": 1.0, "packets_sent": 0})
with tempfile.TemporaryDirectory() as folder:
    save_log(log, Path(folder))
after = compiled()

# The warm-up of other settings (positions from GLOBAL_POSITION_INT, attitude targets): it
# takes its telemetry, goes through loss and rejoin, and needs nothing more compiled either.
other = replace(scenario.live, position="global", origin=(47.0, 8.0, 400.0), command="attitude",
                thrust_map="nomoto")
log = rehearsal(scenario, other)
result["rehearsal"] = {"lost_events": log.meta["live"]["lost_events"], "steps": log.n_steps,
                       "command_names": list(log.command_names), "ignored": log.meta["live"]["ignored"]}
final = compiled()

def gained(a, b):
    """name -> (signatures before, after) of every compiled function that gained one."""
    return {k.split("@")[0]: [len(a.get(k, [])), len(v)] for k, v in b.items()
            if len(v) > len(a.get(k, []))}

result.update({
    "period": period, "first_tick": first_tick, "worst_tick": worst, "lost_states": states,
    "compiled_before": {k: v for k, v in before.items() if v},
    "gained": gained(before, after), "gained_by_other_settings": gained(after, final),
})
print(json.dumps(result))
'''


def test_after_the_warm_up_a_session_compiles_nothing_and_its_first_tick_is_within_a_period(
        tmp_path: Path) -> None:
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "MAVLINK20": "1"}
    run = subprocess.run([sys.executable, "-c", SESSION, str(NOMINAL)], capture_output=True, text=True,
                         env=env, cwd=tmp_path, timeout=1200)
    assert run.returncode == 0, run.stderr[-3000:]
    result = json.loads(run.stdout.strip().splitlines()[-1])
    # musv live SCENARIO --warm-up: exit 0, and says how long it took.
    assert result["cli_rc"] == 0
    assert "compiled everything the session runs in" in result["cli_out"]
    assert "no link opened" in result["cli_out"]
    # The other settings' warm-up took its telemetry and went through loss and rejoin.
    rehearsed = result["rehearsal"]
    assert rehearsed["command_names"] == ["heading", "thrust"]
    assert not rehearsed["ignored"], rehearsed["ignored"]
    events = [(e["vessel"], e["lost"]) for e in rehearsed["lost_events"]]
    assert ("USV5", True) in events and ("USV5", False) in events and ("USV1", True) in events
    # The snapshot sees the engine (else the check below would be empty).
    names = {k.split("@")[0].rsplit(".", 1)[-1] for k in result["compiled_before"]}
    assert {"plan_fleet", "plan_range", "_boundary_fleet"} <= names, sorted(names)
    # The session went through a lost vessel and its rejoin ...
    states = result["lost_states"]
    assert any(states) and not states[-1]
    # ... and compiled nothing.
    assert result["gained"] == {}, result["gained"]
    assert result["gained_by_other_settings"] == {}, result["gained_by_other_settings"]
    # A loose bound (typically a few ms): the guidance commands within its first period.
    assert result["first_tick"] < result["period"], result
    assert result["worst_tick"] < result["period"], result


@pytest.mark.parametrize(("options", "message"), [
    (["--rate", "0"], "rate: expected a rate in (0, 50] Hz"),
    (["--connect", "udpin:0.0.0.0:14550"], "--connect: 1 address(es) for 5 vessels"),
    (["--sysids", "1,2"], "--sysids: expected 5 different system ids"),
    (["--position", "global"], "position: 'global' needs the frame's origin"),
    (["--speedup", "nan"], "--speedup: expected a finite value > 0"),
])
def test_warm_up_checks_the_options_first(options: list[str], message: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["live", str(NOMINAL), "--warm-up", *options]) == 2
    err = capsys.readouterr().err
    assert message in err, err


def test_warm_up_is_in_the_help() -> None:
    from musv.cli import build_parser

    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    text = action.choices["live"].format_help()
    assert "--warm-up" in text and "without opening any link" in " ".join(text.split())
