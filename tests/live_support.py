"""Shared by the ``musv live`` tests: a socket-free closed loop, and a fleet of ``musv vessel-sim``.

:func:`closed_loop` runs :class:`musv.bridges.mavlink.live.Bridge` against
:class:`musv.bridges.mavlink.vessel_sim.VesselSim` cores in one process, on one
simulated clock, passing the very pymavlink message objects the network loop
would send and receive; :func:`fleet` starts one ``musv vessel-sim``
subprocess per vessel on loopback and always stops them.
"""

from __future__ import annotations

import collections
import contextlib
import json
import math
import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

from helpers import stop_process  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from musv.bridges.mavlink import rover  # noqa: E402
from musv.bridges.mavlink.live import Bridge, command_message  # noqa: E402
from musv.bridges.mavlink.vessel_sim import TelemetryRates, VesselSim, VesselSimConfig  # noqa: E402
from musv.scenario import load_scenario  # noqa: E402
from musv.scenario.schema import LiveSpec, Scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "scenarios" / "paper" / "nominal" / "ansb-2m.toml"
#: The nominal ANSB case with the target at half the distance (about 470 s of sailing instead
#: of 720 s), so that a loopback run at --speedup 20 takes about 25 s; the obstacle at
#: (150, 50) m is still on the way.
SHORT_TARGET = (200.0, 150.0)
ORIGIN = "47.0,8.0,400"


def short_scenario_file(tmp_path: Path) -> Path:
    """A copy of the nominal ANSB scenario with the target moved to :data:`SHORT_TARGET`."""
    text = NOMINAL.read_text().replace("target_m = [400.0, 300.0]",
                                       f"target_m = [{SHORT_TARGET[0]}, {SHORT_TARGET[1]}]")
    assert f"[{SHORT_TARGET[0]}, {SHORT_TARGET[1]}]" in text
    path = tmp_path / "nominal-short.toml"
    path.write_text(text)
    return path


def short_scenario(tmp_path: Path) -> Scenario:
    return load_scenario(short_scenario_file(tmp_path))


# ---------------------------------------------------------------- in one process


@dataclass
class LoopResult:
    bridge: Bridge
    sims: list[VesselSim]
    commands: list[list]  # per tick, the commands sent


def old_velocity_yaw_message(cmd, target_system: int, t: float):  # noqa: ANN001, ANN201
    """What ``musv live`` sent before: velocity along the heading *and* the yaw (mask 0x09C7)."""
    vn, ve = cmd.velocity_ned
    return mavlink.MAVLink_set_position_target_local_ned_message(
        int(t * 1000), target_system, 1, rover.MAV_FRAME_LOCAL_NED, rover.TYPE_MASK_VELOCITY_YAW,
        0.0, 0.0, 0.0, vn, ve, 0.0, 0.0, 0.0, 0.0, cmd.heading, 0.0)


def rover_sims(scenario: Scenario, *, armed: bool) -> list[VesselSim]:
    """One VesselSim per vessel at its start, in GUIDED, telemetry at 4 Hz (no VFR_HUD); armed if asked."""
    rates = TelemetryRates(heartbeat_hz=1.0, global_position_hz=4.0, local_position_hz=4.0,
                           attitude_hz=4.0, vfr_hud_hz=0.0)
    sims = [VesselSim(VesselSimConfig(sysid=i + 1, start_north_m=v.position[0], start_east_m=v.position[1],
                                      initial_mode=rover.RoverMode.GUIDED, rates=rates))
            for i, v in enumerate(scenario.vessels)]
    if armed:
        for i, sim in enumerate(sims):
            sim.handle(mavlink.MAVLink_command_long_message(i + 1, 1, rover.MAV_CMD_COMPONENT_ARM_DISARM,
                                                            0, 1, 0, 0, 0, 0, 0, 0), 0.0)
    return sims


def closed_loop(scenario: Scenario, config: LiveSpec, *, t_end: float,
                link_up: Callable[[int, float], bool] = lambda i, t: True,
                on_tick: Callable[[Bridge, float], None] | None = None,
                message: Callable | None = None,
                ships: Callable[[float], dict] | None = None) -> LoopResult:
    """The bridge and one VesselSim per vessel, exchanging messages on one simulated clock.

    Args:
        scenario: the mission; each vessel starts at its scenario position, armed, in GUIDED.
        config: the bridge's settings.
        t_end: stop after this much simulated time [s] unless every vessel arrived first.
        link_up: ``link_up(i, t)`` whether vessel ``i``'s link carries anything at ``t``.
        on_tick: called after each guidance step.
        message: ``message(command, target_system, t)`` builds what is sent (default:
            the bridge's own :func:`~musv.bridges.mavlink.live.command_message`).
        ships: ``ships(t)`` the traffic picture handed to each tick (an AIS picture's).
    """
    rates = TelemetryRates(heartbeat_hz=1.0, global_position_hz=4.0, local_position_hz=4.0,
                           attitude_hz=4.0, vfr_hud_hz=0.0)
    sims = []
    for i, v in enumerate(scenario.vessels):
        sim = VesselSim(VesselSimConfig(sysid=i + 1, start_north_m=v.position[0],
                                        start_east_m=v.position[1], start_heading=v.heading,
                                        initial_mode=rover.RoverMode.GUIDED, rates=rates))
        sim.handle(mavlink.MAVLink_command_long_message(i + 1, 1, rover.MAV_CMD_COMPONENT_ARM_DISARM,
                                                        0, 1, 0, 0, 0, 0, 0, 0), 0.0)
        sims.append(sim)
    bridge = Bridge(scenario, config)
    # Every message goes over the wire format and back (float32 fields, headers with the
    # sender's system id), as on a link.
    vessel_side = [mavlink.MAVLink(None, srcSystem=i + 1, srcComponent=1) for i in range(len(sims))]
    gcs_side = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    for mav in (*vessel_side, gcs_side):
        mav.robust_parsing = True

    def wire(msg, sender, receiver):
        return receiver.parse_char(bytearray(msg.pack(sender)))

    receivers = [mavlink.MAVLink(None) for _ in sims]
    sim_receivers = [mavlink.MAVLink(None) for _ in sims]
    dt, period = 0.1, bridge.period
    next_tick = None
    sent = []
    k = 0
    while True:
        t = round(k * dt, 9)
        for i, sim in enumerate(sims):
            sim.advance_to(t)
            for msg in sim.outgoing(t):
                if link_up(i, t):
                    bridge.handle(wire(msg, vessel_side[i], receivers[i]), t, (i,))
        if next_tick is None and not bridge.missing():
            bridge.start(t)
            next_tick = t
        assert next_tick is not None or t < 10.0, f"the bridge never started: {bridge.missing()}"
        if next_tick is not None and t >= next_tick - 1e-9:
            commands = bridge.tick(t, ships(t) if ships is not None else None)
            sent.append(commands)
            for cmd in commands:
                if link_up(cmd.vessel, t):
                    if message is None:
                        msg = command_message(mavlink, cmd, config.command, cmd.vessel + 1, 1,
                                              int(t * 1000))
                    else:
                        msg = message(cmd, cmd.vessel + 1, t)
                    sims[cmd.vessel].handle(wire(msg, gcs_side, sim_receivers[cmd.vessel]), t)
            if on_tick is not None:
                on_tick(bridge, t)
            next_tick += period
            if bridge.done or bridge.session_time >= t_end:
                break
        k += 1
    return LoopResult(bridge=bridge, sims=sims, commands=sent)


class SimConnection:
    """A pymavlink-like connection to :class:`VesselSim` cores, for ``musv live``'s network loop.

    What the loop (:class:`musv.bridges.mavlink.session._Session`) uses of a
    pymavlink ``mavfile``: ``mav`` (sending writes here), ``recv_msg``,
    ``fd`` and ``close``. Packets go over the wire format both ways, in
    order; each vessel runs on ``clock()`` (session seconds), advanced as
    packets pass. ``drop(i, outgoing)`` says whether a packet to
    (``outgoing``) or from vessel ``i`` is lost.
    """

    fd = None

    def __init__(self, sims: list[VesselSim], clock: Callable[[], float],
                 drop: Callable[[int, bool], bool] = lambda i, outgoing: False) -> None:
        self.sims = sims
        self.clock = clock
        self.drop = drop
        self.mav = mavlink.MAVLink(self, srcSystem=255, srcComponent=190)
        self._to_sims = mavlink.MAVLink(None)
        self._from_sims = mavlink.MAVLink(None)
        self._sides = [mavlink.MAVLink(None, srcSystem=sim.config.sysid, srcComponent=1) for sim in sims]
        self.inbox: collections.deque = collections.deque()

    def _advance(self) -> float:
        now = self.clock()
        for sim in self.sims:
            sim.advance_to(now)
        return now

    def write(self, buf: bytes) -> None:
        """A packet from the bridge: every vessel it reaches acts on it at once."""
        now = self._advance()
        for msg in self._to_sims.parse_buffer(bytearray(buf)) or []:
            target = getattr(msg, "target_system", 0)
            for i, sim in enumerate(self.sims):
                if target in (0, sim.config.sysid) and not self.drop(i, True):
                    for reply in sim.handle(msg, now):
                        self._deliver(i, reply)

    def _deliver(self, i: int, msg) -> None:  # noqa: ANN001
        if not self.drop(i, False):
            self.inbox.extend(self._from_sims.parse_buffer(bytearray(msg.pack(self._sides[i]))) or [])

    def recv_msg(self):  # noqa: ANN201
        if not self.inbox:
            now = self._advance()
            for i, sim in enumerate(self.sims):
                for msg in sim.outgoing(now):
                    self._deliver(i, msg)
        return self.inbox.popleft() if self.inbox else None

    def close(self) -> None:
        pass


# ---------------------------------------------------------------- subprocesses on loopback


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Fleet:
    """Running ``musv vessel-sim`` processes, one per vessel."""

    ports: list[int]  # where ``musv live`` listens for each vessel (udpin)
    procs: list[subprocess.Popen]
    logs: list[Path]  # each simulator's --log JSONL
    outs: list[Path]

    @property
    def connect_args(self) -> list[str]:
        return [a for p in self.ports for a in ("--connect", f"udpin:127.0.0.1:{p}")]


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT / "src")}


@contextlib.contextmanager
def fleet(tmp_path: Path, scenario: Scenario, speedup: float, *extra: str) -> Iterator[Fleet]:
    """One ``musv vessel-sim`` per vessel at its scenario start, pushing telemetry to a free port.

    The simulators use ``udpout:`` towards ``musv live``'s ``udpin:`` ports,
    the way a boat's companion computer pushes MAVLink to a shore station.
    Position and attitude at 4 Hz (ArduPilot's SR streams can be set so), no
    VFR_HUD. They are always stopped, even when the test fails.
    """
    ports = [free_udp_port() for _ in scenario.vessels]
    procs, logs, outs = [], [], []
    try:
        for i, (v, port) in enumerate(zip(scenario.vessels, ports, strict=True)):
            log = tmp_path / f"sim{i + 1}.jsonl"
            out = tmp_path / f"sim{i + 1}.out"
            with out.open("w") as stdout:
                procs.append(subprocess.Popen(
                    [sys.executable, "-m", "musv", "vessel-sim", "--sysid", str(i + 1),
                     "--connection", f"udpout:127.0.0.1:{port}", "--origin", ORIGIN,
                     "--start", f"{v.position[0]},{v.position[1]}",
                     "--heading", str(math.degrees(v.heading)), "--speedup", str(speedup),
                     "--rate-position", "4", "--rate-attitude", "4", "--rate-hud", "0",
                     "--log", str(log), "--seed", str(i + 1), *extra],
                    cwd=tmp_path, env=env(), stdout=stdout, stderr=subprocess.STDOUT))
            logs.append(log)
            outs.append(out)
        yield Fleet(ports=ports, procs=procs, logs=logs, outs=outs)
    finally:
        for proc in procs:
            stop_process(proc)


@contextlib.contextmanager
def live_process(tmp_path: Path, scenario_file: Path, fl: Fleet, speedup: float,
                 *extra: str) -> Iterator[tuple[subprocess.Popen, Path, Path]]:
    """``musv live`` on the fleet; yields (process, stdout file, output folder); always stopped."""
    out_dir = tmp_path / "live"
    stdout_path = tmp_path / "live.out"
    with stdout_path.open("w") as stdout:
        proc = subprocess.Popen(
            [sys.executable, "-m", "musv", "live", str(scenario_file), *fl.connect_args,
             "--speedup", str(speedup), "--arm", "--guided", "--out", str(out_dir), "--wait", "60",
             *extra], cwd=tmp_path, env=env(), stdout=stdout, stderr=subprocess.STDOUT)
    try:
        yield proc, stdout_path, out_dir
    finally:
        stop_process(proc)


def wait_until(predicate: Callable[[], bool], timeout: float, what: str, *,
               proc: subprocess.Popen | None = None, output: Path | None = None) -> None:
    """Poll ``predicate`` until true; fail after ``timeout`` s, or at once if ``proc`` exits."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if proc is not None and proc.poll() is not None and not predicate():
            raise AssertionError(f"{what}: the process exited ({proc.returncode}): "
                                 f"{output.read_text() if output else ''}")
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout} s: {output.read_text() if output else ''}")
        time.sleep(0.05)


def finish(proc: subprocess.Popen, output: Path, timeout: float) -> int:
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"musv live did not end within {timeout} s: {output.read_text()}") from None


def read_jsonl(path: Path) -> dict[str, list[dict]]:
    """A vessel-sim log by kind; a line cut short by a killed process is skipped."""
    records: dict[str, list[dict]] = {}
    for line in path.read_text().splitlines():
        try:
            r = json.loads(line)
        except json.JSONDecodeError:
            continue
        records.setdefault(r.pop("kind"), []).append(r)
    return records


def true_tracks(logs: list[Path]) -> list[np.ndarray]:
    """Each simulator's true track, rows (t, north, east) from its control cycles."""
    tracks = []
    for path in logs:
        a = read_jsonl(path).get("actuator", [])
        tracks.append(np.array([(r["t"], r["north"], r["east"]) for r in a]).reshape(-1, 3))
    return tracks


def common_tracks(logs: list[Path], dt: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """The simulators' true tracks on one time line: (times (T,), positions (T, N, 2)).

    Each simulator's clock starts when its own process is ready
    (:func:`musv.bridges.mavlink.vessel_sim.serve` logs that instant as a
    ``clock`` record), and five processes starting on a busy machine are
    ready tenths of a second of wall clock apart: seconds of simulated time
    at a speed-up. Rows of the same index are then not the same instant
    (a vessel 3 m behind another, compared 3 s of its time later, would be
    "on top of it"). Here every track is put on the machine's monotonic
    clock and sampled every ``dt`` seconds of simulated time over the span
    all of them cover; times are simulated seconds from the first
    simulator's start.
    """
    walls, tracks = [], []
    for path in logs:
        records = read_jsonl(path)
        clock = records["clock"][0]
        speedup = clock["speedup"]
        track = np.array([(r["t"], r["north"], r["east"]) for r in records["actuator"]]).reshape(-1, 3)
        walls.append(clock["wall_clock"] + track[:, 0] / speedup)
        tracks.append(track)
    first = min(w[0] for w in walls)
    grid = np.arange(max(w[0] for w in walls), min(w[-1] for w in walls), dt / speedup)
    positions = np.stack([np.column_stack([np.interp(grid, w, t[:, 1]), np.interp(grid, w, t[:, 2])])
                          for w, t in zip(walls, tracks, strict=True)], axis=1)
    return (grid - first) * speedup, positions


def with_target(scenario: Scenario, target: tuple[float, float]) -> Scenario:
    return replace(scenario, target=target)
