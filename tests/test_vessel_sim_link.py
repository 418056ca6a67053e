"""``musv vessel-sim`` end to end: the command as a subprocess, spoken to over UDP loopback.

Each test starts ``python -m musv vessel-sim`` on a free loopback port, talks
to it with pymavlink as a ground station would, and always stops it. Runs
are faster than real time (``--speedup``) where the test measures in
simulated time.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
mavutil = pytest.importorskip("pymavlink.mavutil")

from helpers import stop_process  # noqa: E402

from musv.bridges.mavlink import rover  # noqa: E402
from musv.bridges.mavlink.geo import GeoOrigin  # noqa: E402
from musv.dynamics import NomotoParams  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ORIGIN = "47.0,8.0,400"
PARAMS = NomotoParams()


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def vessel_sim(tmp_path: Path, *args: str) -> Iterator[tuple[int, Path]]:
    """Run ``musv vessel-sim ARGS`` on a free port; yield (port, stdout file); always stop it."""
    port = free_udp_port()
    out = tmp_path / f"sim-{port}.out"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    with out.open("w") as stdout:
        proc = subprocess.Popen(
            [sys.executable, "-m", "musv", "vessel-sim", "--connection", f"udpin:127.0.0.1:{port}",
             "--origin", ORIGIN, *args], cwd=tmp_path, env=env, stdout=stdout,
            stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 20.0
        while "musv vessel-sim: sysid" not in out.read_text():
            assert proc.poll() is None, f"vessel-sim exited: {out.read_text()}"
            assert time.monotonic() < deadline, "vessel-sim did not start"
            time.sleep(0.05)
        yield port, out
        assert proc.poll() is None, f"vessel-sim died: {out.read_text()}"
    finally:
        stop_process(proc)


@contextlib.contextmanager
def ground_station(port: int) -> Iterator[Any]:
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                      source_component=190)
    try:
        # The vessel answers the last sender: say hello first, as a GCS does.
        conn.mav.heartbeat_send(rover.MAV_TYPE_GCS, 8, 0, 0, 0)
        yield conn
    finally:
        conn.close()


def wait_for(conn: Any, kind: str, timeout: float,
             predicate: Callable[[Any], bool] = lambda m: True) -> Any:
    """The first message of ``kind`` from the vessel satisfying ``predicate``, within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        msg = conn.recv_match(type=kind, blocking=True, timeout=min(left, 0.2))
        if msg is not None and msg.get_srcSystem() == 1 and predicate(msg):
            return msg
    raise AssertionError(f"no {kind} within {timeout} s")


def drain(conn: Any) -> None:
    """Discard what the socket has buffered, so that the next message read is a fresh one."""
    while conn.recv_match(blocking=False) is not None:
        pass


def command_ack(conn: Any, command: int, *params: float, retries: int = 1,
                timeout: float = 2.0) -> Any:
    p = [*params, *[0.0] * (7 - len(params))]
    for _ in range(retries):
        conn.mav.command_long_send(1, 1, command, 0, *p)
        with contextlib.suppress(AssertionError):
            return wait_for(conn, "COMMAND_ACK", timeout, lambda m: m.command == command)
    raise AssertionError(f"no COMMAND_ACK for {command} after {retries} tries")


def arm_and_guide(conn: Any, retries: int = 1, timeout: float = 2.0) -> None:
    ack = command_ack(conn, rover.MAV_CMD_COMPONENT_ARM_DISARM, 1, retries=retries, timeout=timeout)
    assert ack.result == rover.MAV_RESULT_ACCEPTED
    ack = command_ack(conn, rover.MAV_CMD_DO_SET_MODE, rover.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                      rover.RoverMode.GUIDED, retries=retries, timeout=timeout)
    assert ack.result == rover.MAV_RESULT_ACCEPTED


def send_velocity(conn: Any, vn: float, ve: float, yaw: float) -> None:
    conn.mav.set_position_target_local_ned_send(
        0, 1, 1, rover.MAV_FRAME_LOCAL_NED, rover.TYPE_MASK_VELOCITY_YAW,
        0, 0, 0, vn, ve, 0, 0, 0, 0, yaw, 0)


def read_log(path: Path) -> dict[str, list[dict]]:
    records: dict[str, list[dict]] = {}
    for line in path.read_text().splitlines():
        r = json.loads(line)
        records.setdefault(r.pop("kind"), []).append(r)
    return records


def test_guided_velocity_targets_move_the_boat_and_the_timeout_stops_it(tmp_path: Path) -> None:
    log = tmp_path / "sim.jsonl"
    before = time.monotonic()
    with vessel_sim(tmp_path, "--speedup", "4", "--heading", "90", "--log", str(log)) as (port, _), \
            ground_station(port) as gcs:
        hb = wait_for(gcs, "HEARTBEAT", 10)
        assert hb.type == mavutil.mavlink.MAV_TYPE_SURFACE_BOAT
        assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.custom_mode == rover.RoverMode.MANUAL
        assert not hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        arm_and_guide(gcs)
        wait_for(gcs, "HEARTBEAT", 5, lambda m: m.custom_mode == rover.RoverMode.GUIDED
                 and m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        drain(gcs)
        start = wait_for(gcs, "LOCAL_POSITION_NED", 5)
        t_end = time.monotonic() + 4.0  # 16 s simulated
        k = 0
        while time.monotonic() < t_end:
            if k == 10:
                send_velocity(gcs, 0.0, 3.0, math.pi / 2)  # three times the top speed
            elif k == 11:  # heading east, thrust beyond full
                gcs.mav.set_attitude_target_send(0, 1, 1, rover.TYPE_MASK_ATTITUDE_THRUST,
                                                 [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)],
                                                 0, 0, 0, 1.7)
            else:
                send_velocity(gcs, 0.0, 0.8, math.pi / 2)
            k += 1
            time.sleep(0.1)
        drain(gcs)
        moving = wait_for(gcs, "LOCAL_POSITION_NED", 2)
        assert moving.y - start.y > 8.0  # east, as commanded
        assert abs(moving.x - start.x) < 1.0
        assert math.hypot(moving.vx, moving.vy) == pytest.approx(0.8, abs=0.05)
        drain(gcs)
        hud = wait_for(gcs, "VFR_HUD", 2)
        assert hud.heading in (89, 90, 91) and 0 < hud.throttle <= 100
        # Silence: after the guided timeout (3 s simulated) the boat stops.
        stopped = wait_for(gcs, "LOCAL_POSITION_NED", 5, lambda m: math.hypot(m.vx, m.vy) < 0.01)
        assert stopped.time_boot_ms - moving.time_boot_ms > 2000
        held = wait_for(gcs, "LOCAL_POSITION_NED", 3,
                        lambda m: m.time_boot_ms > stopped.time_boot_ms + 4000)
        assert math.hypot(held.x - stopped.x, held.y - stopped.y) < 0.1
    # The first line puts the simulated clock on the machine's (to compare several simulators).
    first = json.loads(log.read_text().splitlines()[0])
    assert first["kind"] == "clock" and first["t"] == 0.0 and first["speedup"] == 4.0
    assert before < first["wall_clock"] < time.monotonic()
    records = read_log(log)
    accepted = [r for r in records["command"] if r["accepted"]]
    assert len(accepted) >= 20
    last = max(r["t"] for r in accepted)
    (timeout,) = [e["t"] for e in records["event"] if e["text"].startswith("guided timeout")]
    assert timeout - last == pytest.approx(3.0, abs=0.15)
    # No command ever leaves the vessel's limits, whatever was asked.
    assert max(r["speed_requested"] or 0.0 for r in accepted) == pytest.approx(3.0)
    assert max(r["thrust_requested"] or 0.0 for r in accepted) == pytest.approx(1.7)
    for r in accepted:
        assert 0.0 <= r["speed_applied"] <= PARAMS.max_speed
        assert -math.pi < r["heading_applied"] <= math.pi
    assert any(r["speed_applied"] == pytest.approx(PARAMS.max_speed) for r in accepted)
    for a in records["actuator"]:
        assert abs(a["rudder"]) <= PARAMS.rudder_limit + 1e-12
        assert PARAMS.voltage_min <= a["voltage"] <= PARAMS.voltage_max
        assert a["speed"] <= PARAMS.max_speed + 1e-12


def test_heading_south_the_old_velocity_and_yaw_form_goes_astern_and_velocity_only_ahead(
        tmp_path: Path) -> None:
    """Headed south, a ground station sends 0.8 m/s south first as velocity and yaw (0x09C7,
    what musv live used to send), then as velocity only (0x0DC7, what it sends now). By
    Rover's rules the first goes astern, north; the second ahead, south. Judged from the
    simulator's log, in its own time."""
    log = tmp_path / "sim.jsonl"
    with vessel_sim(tmp_path, "--speedup", "4", "--heading", "180", "--log", str(log)) as (port, _), \
            ground_station(port) as gcs:
        wait_for(gcs, "HEARTBEAT", 10)
        arm_and_guide(gcs)
        wait_for(gcs, "HEARTBEAT", 5, lambda m: m.custom_mode == rover.RoverMode.GUIDED)
        for mask in (rover.TYPE_MASK_VELOCITY_YAW, rover.TYPE_MASK_VELOCITY):
            t_end = time.monotonic() + 3.0  # 12 s simulated
            while time.monotonic() < t_end:
                gcs.mav.set_position_target_local_ned_send(
                    0, 1, 1, rover.MAV_FRAME_LOCAL_NED, mask, 0, 0, 0, -0.8, 0.0, 0, 0, 0, 0, math.pi, 0)
                time.sleep(0.1)
    records = read_log(log)
    accepted = [r for r in records["command"] if r["accepted"]]
    switch = min(r["t"] for r in accepted if r["speed_applied"] > 0.0)  # the first velocity-only
    old = [r for r in accepted if r["t"] < switch]
    assert old and all(r["speed_applied"] == pytest.approx(-0.8) for r in old)
    phases = {"old": (old[0]["t"], switch), "new": (switch, max(r["t"] for r in accepted))}
    moved = {}
    for name, (t0, t1) in phases.items():
        # From a second in (the turn of the propeller) to a cycle before the next phase's
        # first target, which may act on the cycle under way when it arrives.
        cycles = [a for a in records["actuator"]
                  if t0 + 1.0 <= a["t"] <= t1 - 2 * 0.1 and a["speed_ref"] is not None]
        assert len(cycles) > 50, name  # several seconds of guided sailing in each phase
        speeds = [a["speed"] for a in cycles]
        assert (max(speeds) < 0.0) if name == "old" else (min(speeds) > 0.0), (name, min(speeds),
                                                                              max(speeds))
        assert all(abs(abs(a["heading"]) - math.pi) < math.radians(2.0) for a in cycles)  # bow south
        moved[name] = cycles[-1]["north"] - cycles[0]["north"]
        # Along the bow at the speeds logged: astern north, ahead south.
        expected = -sum(a["speed"] for a in cycles[1:]) * 0.1
        assert moved[name] == pytest.approx(expected, abs=0.2), name
    assert moved["old"] > 3.0 and moved["new"] < -3.0


def test_global_position_is_the_projection_of_the_local_one(tmp_path: Path) -> None:
    origin = GeoOrigin.parse(ORIGIN)
    with vessel_sim(tmp_path, "--start", "120,-45") as (port, _), ground_station(port) as gcs:
        g = wait_for(gcs, "GLOBAL_POSITION_INT", 5)
        local = wait_for(gcs, "LOCAL_POSITION_NED", 5)
    assert origin.to_local(g.lat * 1e-7, g.lon * 1e-7) == pytest.approx((120.0, -45.0), abs=0.05)
    assert (local.x, local.y) == pytest.approx((120.0, -45.0), abs=0.05)
    assert g.alt == 400_000


def test_default_runs_in_real_time(tmp_path: Path) -> None:
    with vessel_sim(tmp_path) as (port, _), ground_station(port) as gcs:
        first = wait_for(gcs, "ATTITUDE", 5)
        t0 = time.monotonic()
        time.sleep(1.5)
        drain(gcs)
        later = wait_for(gcs, "ATTITUDE", 2)
        wall = time.monotonic() - t0
    assert (later.time_boot_ms - first.time_boot_ms) / 1000.0 == pytest.approx(wall, abs=0.25)


def test_with_packet_loss_the_link_works_but_packets_are_missing(tmp_path: Path) -> None:
    with vessel_sim(tmp_path, "--loss", "0.3", "--seed", "2", "--speedup", "2") as (port, out), \
            ground_station(port) as gcs:
        # Some commands and some acknowledgements are lost: retry, as a ground station does.
        arm_and_guide(gcs, retries=30, timeout=0.4)
        seqs = []
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:
            gcs.mav.heartbeat_send(rover.MAV_TYPE_GCS, 8, 0, 0, 0)
            msg = gcs.recv_match(blocking=True, timeout=0.05)
            while msg is not None:
                if msg.get_srcSystem() == 1 and msg.get_type() != "BAD_DATA":
                    seqs.append(msg.get_seq())
                msg = gcs.recv_match(blocking=False)
        wait_for(gcs, "HEARTBEAT", 5, lambda m: m.custom_mode == rover.RoverMode.GUIDED)
    missing = sum((b - a - 1) % 256 for a, b in zip(seqs, seqs[1:], strict=False))
    assert len(seqs) > 100
    assert missing / (missing + len(seqs)) == pytest.approx(0.3, abs=0.08)
    summary = out.read_text().splitlines()[-1]
    lost_in = int(summary.split("lost in ")[1].split(",")[0])
    assert lost_in > 0


def test_latency_delays_the_replies(tmp_path: Path) -> None:
    with vessel_sim(tmp_path, "--latency", "0.6") as (port, _), ground_station(port) as gcs:
        wait_for(gcs, "HEARTBEAT", 5)
        t0 = time.monotonic()
        command_ack(gcs, rover.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert time.monotonic() - t0 >= 0.55


def test_dead_link_carries_nothing(tmp_path: Path) -> None:
    with vessel_sim(tmp_path, "--dead-after", "3", "--speedup", "2") as (port, _), \
            ground_station(port) as gcs:
        wait_for(gcs, "HEARTBEAT", 5)
        t_end = time.monotonic() + 3.0
        last_ms = 0
        while time.monotonic() < t_end:
            msg = gcs.recv_match(type="ATTITUDE", blocking=True, timeout=0.1)
            if msg is not None:
                last_ms = max(last_ms, msg.time_boot_ms)
        assert 2500 <= last_ms < 3000
        with pytest.raises(AssertionError):
            command_ack(gcs, rover.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout=0.5)


def test_malformed_packets_do_not_stop_it(tmp_path: Path) -> None:
    with vessel_sim(tmp_path) as (port, _), ground_station(port) as gcs:
        wait_for(gcs, "HEARTBEAT", 5)
        junk = [
            b"",
            b"\x00" * 300,
            bytes(range(256)) * 4,
            b"\xfd\xff\x00\x00\x00\xff\xbe\x4c\x00\x00" + b"\x01" * 20,  # v2 header, length lies
            b"\xfe\x21\x00\xff\xbe\x4c" + b"\x02" * 10,  # v1 frame cut short
        ]
        # A real COMMAND_LONG with every float a NaN, correctly framed and checksummed.
        nan = float("nan")
        msg = mavutil.mavlink.MAVLink_command_long_message(1, 1, 400, 0, nan, nan, nan, nan, nan,
                                                           nan, nan)
        junk.append(bytes(msg.pack(gcs.mav)))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for packet in junk * 5:
                s.sendto(packet, ("127.0.0.1", port))
        gcs.mav.heartbeat_send(rover.MAV_TYPE_GCS, 8, 0, 0, 0)
        arm_and_guide(gcs, retries=3)
        wait_for(gcs, "HEARTBEAT", 5, lambda m: m.custom_mode == rover.RoverMode.GUIDED)


def _mavproxy() -> str | None:
    found = shutil.which("mavproxy.py")
    beside = Path(sys.executable).with_name("mavproxy.py")
    return found or (str(beside) if beside.exists() else None)


@pytest.mark.skipif(_mavproxy() is None, reason="MAVProxy is not installed (pip install MAVProxy)")
def test_mavproxy_sees_a_surface_boat_in_guided_with_a_position(tmp_path: Path) -> None:
    origin = GeoOrigin.parse(ORIGIN)
    with vessel_sim(tmp_path, "--initial-mode", "GUIDED", "--start", "30,40") as (port, _):
        log = tmp_path / "mavproxy.out"
        with log.open("w") as stdout:
            proc = subprocess.Popen(
                [sys.executable, _mavproxy(), "--master", f"udpout:127.0.0.1:{port}",
                 "--non-interactive", "--no-state", "--default-modules=",
                 "--cmd", "watch HEARTBEAT GLOBAL_POSITION_INT"],
                cwd=tmp_path, stdout=stdout, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline:
                text = log.read_text()
                if "Mode GUIDED" in text and "GLOBAL_POSITION_INT {" in text.split("Mode GUIDED")[1]:
                    break
                assert proc.poll() is None, f"MAVProxy exited: {text}"
                time.sleep(0.2)
        finally:
            stop_process(proc)
    text = log.read_text()
    assert "Detected vehicle 1:1" in text
    assert "Mode GUIDED" in text, text
    heartbeats = [line for line in text.splitlines() if "< HEARTBEAT {" in line]
    assert heartbeats and all("type : 11," in h and "autopilot : 3," in h for h in heartbeats)
    positions = [line for line in text.splitlines() if "< GLOBAL_POSITION_INT {" in line]
    assert positions
    fields = dict(item.split(" : ") for item in positions[-1].split("{")[1].rstrip("}").split(", "))
    north, east = origin.to_local(int(fields["lat"]) * 1e-7, int(fields["lon"]) * 1e-7)
    assert (north, east) == pytest.approx((30.0, 40.0), abs=0.1)


@pytest.mark.parametrize(("option", "message"), [
    (["--loss", "2"], "loss: expected a probability in [0, 1]"),
    (["--origin", "100,0"], "origin latitude"),
    (["--start", "1"], "start: expected two numbers"),
    (["--sysid", "0"], "sysid: expected 1..255"),
    (["--speedup", "0"], "speedup"),
    (["--connection", "udpin:no-such-host.invalid:1"], "cannot open"),
])
def test_bad_options_are_one_line_errors(option: list[str], message: str,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    from musv.cli import main

    assert main(["vessel-sim", *option]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("musv: error: vessel-sim: ") and message in err
    assert len(err.splitlines()) == 1


def test_duration_stops_the_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from musv.cli import main

    log = tmp_path / "log.jsonl"
    t0 = time.monotonic()
    assert main(["vessel-sim", "--connection", f"udpin:127.0.0.1:{free_udp_port()}", "--duration", "5",
                 "--speedup", "10", "--log", str(log)]) == 0
    assert time.monotonic() - t0 < 5.0
    assert "stopped at t = 5.0 s" in capsys.readouterr().out
    assert len(read_log(log)["actuator"]) == 50
