"""``musv live`` end to end on loopback: five ``musv vessel-sim`` processes and the bridge.

The nominal ANSB case of IV.D with the target at half the distance
(``live_support.SHORT_TARGET``), at ``--speedup 10``: about 50 s of wall
clock per full run (at 10x, Rover's 3 s guided timeout and the bridge's 3 s
staleness limit are 0.3 s of wall clock, a margin that holds on two busy
cores; 20x did not). Every run checks, from the simulators' own logs, that no
command the vessels received left their limits. Tolerances are those of
docs/live.md.
"""

from __future__ import annotations

import math
import os
import random
import signal
import socket
import threading
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
pytest.importorskip("pymavlink")

from live_support import (  # noqa: E402
    common_tracks,
    finish,
    fleet,
    live_process,
    read_jsonl,
    short_scenario,
    short_scenario_file,
    true_tracks,
    wait_until,
)
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from musv.log import SimLog  # noqa: E402
from musv.metrics import compute_metrics  # noqa: E402
from musv.simulate import simulate  # noqa: E402

SPEEDUP = 10.0
V_MAX = 1.0  # the scenario's v_max_mps
SAFE = 2.0  # vessel_safe_distance_m
#: How much closer than the safe distance two vessels may come (docs/live.md).
SAFE_TOL = 0.5
#: float32 on the wire: |(vx, vy)| of a 1.0 m/s target decodes to 1.0 +- 1e-7.
WIRE_TOL = 1e-6


@pytest.fixture(scope="module")
def offline(tmp_path_factory: pytest.TempPathFactory):
    return compute_metrics(simulate(short_scenario(tmp_path_factory.mktemp("offline"))))


def assert_within_limits(logs: list[Path], *, attitude: bool = False) -> int:
    """Every target each simulator received: speed in [0, v_max], yaw in [-pi, pi), thrust in [0, 1]."""
    n = 0
    for path in logs:
        for r in read_jsonl(path).get("command", []):
            if r["heading_requested"] is None and r["speed_requested"] is None and (
                    r["thrust_requested"] is None):
                continue  # refused before decoding (none expected)
            n += 1
            if attitude:
                assert 0.0 <= r["thrust_requested"] <= 1.0, r
            else:
                assert 0.0 <= r["speed_requested"] <= V_MAX + WIRE_TOL, r
            assert -math.pi - WIRE_TOL <= r["heading_requested"] < math.pi + WIRE_TOL, r
    return n


def run_to_the_end(tmp_path: Path, *sim_args: str, during=None, live_args: tuple = ()):
    s = short_scenario(tmp_path)
    with fleet(tmp_path, s, SPEEDUP, *sim_args) as fl, \
            live_process(tmp_path, short_scenario_file(tmp_path), fl, SPEEDUP, *live_args) as (
                proc, out, out_dir):
        if during is not None:
            during(fl, proc, out)
        assert finish(proc, out, timeout=120) == 0, out.read_text()
    log = SimLog.load(out_dir)
    return s, fl, log, out.read_text(), out_dir


def test_the_fleet_reaches_the_target_in_formation_as_offline(tmp_path: Path, offline) -> None:
    s, fl, log, text, out_dir = run_to_the_end(tmp_path, live_args=("--report",))
    assert "every vessel in the formation has arrived" in text
    live = compute_metrics(log)
    assert log.completed and live.completed
    assert live.sailing_time_s == pytest.approx(offline.sailing_time_s, rel=0.05)
    assert live.formation_rms_error_m == pytest.approx(offline.formation_rms_error_m, rel=0.10)
    assert live.final_formation_error_m <= 2 * s.simulation.arrival_tolerance
    assert live.min_inter_vessel_distance_m == pytest.approx(offline.min_inter_vessel_distance_m, abs=0.5)
    assert live.min_obstacle_clearance_m == pytest.approx(offline.min_obstacle_clearance_m, abs=0.5)
    assert (out_dir / "metrics.json").exists() and (out_dir / "report.html").exists()
    assert assert_within_limits(fl.logs) > 5 * 800  # 2 Hz over ~470 s, each vessel
    # Every simulator's last targets are stops, every target was taken (the exit's stops
    # all before HOLD), it was switched to HOLD, and it never went astern.
    for path in fl.logs:
        records = read_jsonl(path)
        assert records["command"][-1]["speed_requested"] == 0.0
        assert [r["reason"] for r in records["command"] if not r["accepted"]] == []
        assert any(e["text"] == "mode HOLD" for e in records["event"])
        assert min(a["speed"] for a in records["actuator"]) >= 0.0


def _sim_time(path: Path) -> float:
    try:
        with path.open("rb") as fh:
            fh.seek(max(0, path.stat().st_size - 4000))
            lines = fh.read().decode(errors="replace").splitlines()
    except FileNotFoundError:
        return 0.0
    for line in reversed(lines):
        if line.startswith('{"kind": "actuator"'):
            try:
                return float(line.split('"t": ', 1)[1].split(",", 1)[0])
            except (IndexError, ValueError):
                continue
    return 0.0


def _garbage(ports: list[int], stop: threading.Event, sent: list[int]) -> None:
    """Random bytes and malformed MAVLink at the bridge's ports until ``stop``."""
    rng = random.Random(7)
    mav_other = mavlink.MAVLink(None, srcSystem=42, srcComponent=1)
    mav_vessel = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    good = mavlink.MAVLink_local_position_ned_message(1, 10.0, 20.0, 0.0, 0.5, 0.5, 0.0)
    nan = mavlink.MAVLink_local_position_ned_message(2**31, math.nan, 0.0, 0.0, math.nan, 0.0, 0.0)
    frames = []
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    while not stop.is_set():
        frames.clear()
        frames.append(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))))  # noise
        bad_crc = bytearray(good.pack(mav_vessel))
        bad_crc[-1] ^= 0xFF
        frames.append(bytes(bad_crc))
        # An unknown message id (0xABCDEF) in a well-formed MAVLink 2 frame, random CRC.
        frames.append(bytes([0xFD, 4, 0, 0, 0, 1, 1, 0xEF, 0xCD, 0xAB, 1, 2, 3, 4, 0x55, 0xAA]))
        frames.append(bytes(good.pack(mav_other)))  # a valid position from the wrong system
        frames.append(bytes(nan.pack(mav_vessel)))  # the vessel's system id (another sender), NaN
        frames.append(bytes(bad_crc[:7]))  # truncated
        frames.append(b"\xfe\xff" + bytes(20))  # a MAVLink 1 start with an absurd length
        for port in ports:
            for frame in frames:
                sock.sendto(frame, ("127.0.0.1", port))
                sent[0] += 1
        stop.wait(0.02)
    sock.close()


def test_loss_latency_and_garbage_leave_the_vessels_apart_and_the_run_completes(
        tmp_path: Path, offline) -> None:
    """20 % of packets lost each way, telemetry 200 ms late, and random bytes and malformed
    MAVLink at the bridge's ports throughout."""
    stop = threading.Event()
    sent = [0]
    threads: list[threading.Thread] = []

    def flood(fl, proc, out):
        wait_until(lambda: "guidance started" in out.read_text(), 60, "start", proc=proc, output=out)
        t = threading.Thread(target=_garbage, args=(fl.ports, stop, sent), daemon=True)
        t.start()
        threads.append(t)

    try:
        s, fl, log, text, _ = run_to_the_end(tmp_path, "--loss", "0.2", "--latency", "0.2", during=flood)
    finally:
        stop.set()
        for t in threads:
            t.join(timeout=5)
    assert log.completed and "every vessel in the formation has arrived" in text
    # From the simulators' true tracks at every control cycle, not only the session's samples,
    # compared at the same instants: each simulator's clock starts when its process is ready,
    # and on a busy machine those starts are up to seconds of simulated time apart (rows of the
    # same index, 4 s apart, put USV1 and USV2, 4 m apart one behind the other, 0.2 m "apart").
    times, p = common_tracks(fl.logs)
    assert times[-1] - times[0] > 400.0
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1) + np.eye(5) * 1e9
    assert d.min() >= SAFE - SAFE_TOL, (d.min(), times[d.min(axis=(1, 2)).argmin()])
    live = compute_metrics(log)
    assert live.sailing_time_s == pytest.approx(offline.sailing_time_s, rel=0.10)
    assert sent[0] > 1000
    ignored = log.meta["live"]["ignored"]
    assert sum(ignored.values()) > 1000
    assert any("system 42" in k for k in ignored)
    # The flood's packets of USV1's system id (NaN positions) come from another UDP peer
    # than USV1's simulator: refused as a second sender, whatever they hold (the NaN case
    # from the vessel's own sender is tests/test_live_core.py's).
    assert any(k.startswith("USV1: system 1 from a second sender") for k in ignored)
    assert assert_within_limits(fl.logs) > 0


def test_a_killed_vessel_is_avoided_and_ctrl_c_stops_every_vessel(tmp_path: Path) -> None:
    """Attitude commands (heading and thrust) this time. USV 3 is killed 100 s (simulated) into
    the guidance; USV 2 sails behind it. Ctrl-C 100 s later: every vessel is stopped and
    switched to HOLD, and the session log is kept."""
    victim = 2
    s = short_scenario(tmp_path)
    with fleet(tmp_path, s, SPEEDUP) as fl, live_process(
            tmp_path, short_scenario_file(tmp_path), fl, SPEEDUP, "--command", "attitude",
            "--thrust-map", "nomoto") as (proc, out, out_dir):
        # Times on the simulators' clocks, from the start of the guidance: they run from their
        # own start, and the bridge warms up (compiles) before it opens its links, a few
        # seconds of wall clock (tens of simulated seconds at 10x, more on a loaded machine).
        wait_until(lambda: "guidance started" in out.read_text(), 90, "the start", proc=proc, output=out)
        started = _sim_time(fl.logs[victim])
        wait_until(lambda: _sim_time(fl.logs[victim]) >= started + 100.0, 90, "USV3 at 100 s",
                   proc=proc, output=out)
        killed = _sim_time(fl.logs[victim])
        fl.procs[victim].send_signal(signal.SIGKILL)
        fl.procs[victim].wait(timeout=10)
        wait_until(lambda: "USV3: lost" in out.read_text() and _sim_time(fl.logs[0]) >= killed + 100.0, 60,
                   "USV3 lost, then 100 s more", proc=proc, output=out)
        proc.send_signal(signal.SIGINT)
        assert finish(proc, out, timeout=30) == 130
        alive = [p for i, p in enumerate(fl.logs) if i != victim]
        wait_until(lambda: all(_stopped(p) for p in alive), 10, "the vessels stop")
    log = SimLog.load(out_dir)
    assert log.interrupted and not log.completed and log.command_names == ("heading", "thrust")
    tracks = true_tracks(fl.logs)
    last = tracks[victim][-1, 1:]
    lost = log.meta["live"]["lost_events"]
    assert [(e["vessel"], e["lost"]) for e in lost] == [("USV3", True)]
    k = log.time >= lost[0]["t"]
    # Its radius never falls below the safe distance (2 m + its last speed x age, docs/live.md).
    clearance = [np.linalg.norm(tracks[i][:, 1:] - last, axis=-1)[tracks[i][:, 0] >= killed].min()
                 for i in (0, 1, 3, 4)]
    assert min(clearance) >= SAFE - SAFE_TOL, clearance
    # Whether USV 2 comes near enough to USV 3's last position to have to avoid it
    # depends on when, in simulated time, the kill lands: later on a loaded machine,
    # when USV 2 may be past. The encounter itself is asserted on one simulated clock
    # (tests/test_live_core.py, test_a_silent_vessel_is_avoided_stopped_when_back_and_rejoins);
    # here the claim is the clearance above, with the lost vessel a level of every stack.
    assert "avoid_usv_3" in log.labels and k.any()
    assert assert_within_limits(alive, attitude=True) > 4 * 150
    for path in alive:
        records = read_jsonl(path)
        last_cmd = records["command"][-1]
        assert last_cmd["message"] == "SET_ATTITUDE_TARGET" and last_cmd["thrust_requested"] == 0.0
        assert [r["reason"] for r in records["command"] if not r["accepted"]] == []
        assert any(e["text"] == "mode HOLD" for e in records["event"])


def _stopped(path: Path) -> bool:
    records = read_jsonl(path)
    return bool(records.get("actuator")) and records["actuator"][-1]["speed"] < 0.05
