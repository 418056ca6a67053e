"""Compile everything a ``musv live`` session runs before any boat is armed.

Why: the guidance engine is compiled by Numba on its first use
(``cache=True`` keeps the compiled code on disk, so later runs only load
it). On a fresh installation a session that compiled on the way would leave
the boats armed and in GUIDED, waiting seconds for their first command.
One :meth:`musv.guidance.Guidance.step` of the scenario as written is not
enough: :meth:`~musv.bridges.mavlink.live.Bridge.tick` asks for every
level's record (``levels=True``, another compiled entry of the engine) and
records the obstacle distances (:func:`musv.obstacles.boundary`, compiled on
its first call when the scenario has no obstacle), and those compiled on the
first tick: 6 to 12 s after "guidance started" on a fresh cache
(``docs/live.md``, "Compiling before arming").

:func:`warm_up` therefore runs the bridge's own path offline, on a
throw-away :class:`~musv.bridges.mavlink.live.Bridge` (:func:`rehearsal`):
synthetic telemetry at the scenario's start positions, the start, ticks, a
vessel lost and back, every vessel lost and back, each leg of the mission
(the fleet moved onto each waypoint in turn), the command messages of both
kinds, the session log and its save into a temporary folder. Afterwards a session on the same
scenario compiles nothing. It opens no link, sends nothing, keeps no state
and leaves nothing behind; its telemetry is a function of the scenario and
the settings only.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from musv.bridges.mavlink import rover
from musv.bridges.mavlink.live import Bridge, check_live, command_message, origin_of, thrust_function
from musv.log import SimLog
from musv.scenario.schema import LIVE_COMMANDS, LIVE_THRUST_MAPS, LiveSpec, Scenario

#: ``time_boot_ms`` of the synthetic telemetry at session time 0 [ms].
_BOOT0_MS = 10_000


class _Message:
    """A decoded MAVLink message as the bridge reads it (type, source, fields), made in code."""

    def __init__(self, kind: str, sysid: int, seq: int, **fields: Any) -> None:
        self._kind, self._sysid, self._seq = kind, sysid, seq
        self.__dict__.update(fields)

    def get_type(self) -> str:
        return self._kind

    def get_srcSystem(self) -> int:  # noqa: N802 - pymavlink's name
        return self._sysid

    def get_srcComponent(self) -> int:  # noqa: N802 - pymavlink's name
        return 1

    def get_seq(self) -> int:
        return self._seq


class _Fleet:
    """Synthetic telemetry for a :class:`Bridge`: every vessel armed, in GUIDED, where it is told."""

    def __init__(self, bridge: Bridge, scenario: Scenario) -> None:
        self.bridge = bridge
        self.config = bridge.config
        self.positions = np.array(scenario.initial_positions(), dtype=float)
        self.headings = np.array([v.heading for v in scenario.vessels], dtype=float)
        self.seq = [0] * scenario.n_vessels

    def send(self, now: float, skip: tuple[int, ...] = ()) -> None:
        """A heartbeat, a position and an attitude from every vessel but ``skip``'s, at ``now`` [s]."""
        boot = _BOOT0_MS + int(round(now * 1000.0))
        base = rover.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | rover.MAV_MODE_FLAG_SAFETY_ARMED
        for i, tel in enumerate(self.bridge.telemetry):
            if i in skip:
                continue
            north, east = (float(c) for c in self.positions[i])
            heading = float(self.headings[i])
            heartbeat = {"type": rover.MAV_TYPE_SURFACE_BOAT, "autopilot": rover.MAV_AUTOPILOT_ARDUPILOTMEGA,
                         "base_mode": base, "custom_mode": int(rover.RoverMode.GUIDED),
                         "system_status": rover.MAV_STATE_ACTIVE}
            messages: list[tuple[str, dict[str, Any]]] = [("HEARTBEAT", heartbeat)]
            if self.config.position == "global":
                origin = origin_of(self.config)
                assert origin is not None  # check_live: 'global' has an origin
                lat, lon = origin.to_geodetic(north, east)
                hdg = int(round(math.degrees(heading) * 100.0)) % 36000
                messages.append(("GLOBAL_POSITION_INT", {
                    "time_boot_ms": boot, "lat": int(round(lat * 1e7)), "lon": int(round(lon * 1e7)),
                    "alt": 0, "relative_alt": 0, "vx": 0, "vy": 0, "vz": 0, "hdg": hdg}))
            else:
                messages.append(("LOCAL_POSITION_NED", {"time_boot_ms": boot, "x": north, "y": east,
                                                        "z": 0.0, "vx": 0.0, "vy": 0.0, "vz": 0.0}))
            messages.append(("ATTITUDE", {"time_boot_ms": boot, "roll": 0.0, "pitch": 0.0, "yaw": heading,
                                          "rollspeed": 0.0, "pitchspeed": 0.0, "yawspeed": 0.0}))
            for kind, fields in messages:
                self.seq[i] = (self.seq[i] + 1) % 256
                self.bridge.handle(_Message(kind, tel.sysid, self.seq[i], **fields), now, (i,))


def _dialect() -> Any:
    """The ArduPilot dialect (MAVLink 2) a session sends with; ``None`` without pymavlink."""
    try:
        from pymavlink.dialects.v20 import ardupilotmega
    except ImportError:
        return None
    return ardupilotmega


def warm_up(scenario: Scenario, config: LiveSpec | None = None) -> float:
    """Run a ``musv live`` session's whole path offline, so that a real session compiles nothing.

    Call it before any link opens (``musv live`` does), or once at
    installation (``musv live SCENARIO --warm-up``): the first run on a
    fresh installation compiles the guidance engine for the scenario's
    stack (about a minute on a small machine); later ones load it from
    Numba's cache. The session it runs is :func:`rehearsal`'s.

    Args:
        scenario: the mission, as the session will run it.
        config: the bridge's settings (default: ``scenario.live``); its
            connections are not used.

    Returns:
        The time it took [s, wall clock].

    Raises:
        LiveError: the settings are wrong (:func:`~musv.bridges.mavlink.live.check_live`).
    """
    t0 = time.perf_counter()
    rehearsal(scenario, config)
    return time.perf_counter() - t0


def rehearsal(scenario: Scenario, config: LiveSpec | None = None) -> SimLog:
    """A throw-away session of ``scenario`` on synthetic telemetry; its session log.

    Every vessel reports itself armed, in GUIDED, at its start position and
    heading, at rest. The bridge starts and ticks; the last vessel falls
    silent until it is lost and then reports again until it rejoins; every
    vessel does the same at once; the formation is then moved onto each
    waypoint in turn (each leg's guidance steps), and on a mission of
    several legs the last vessel is lost and rejoins once more, on the last
    leg. The last commands and the stops go through
    :func:`~musv.bridges.mavlink.live.command_message` as velocity and as
    attitude targets (with pymavlink's dialect, when pymavlink is
    installed), each thrust map is evaluated, and the session log is saved
    into a temporary folder, removed afterwards.

    Args:
        scenario: the mission.
        config: the bridge's settings (default: ``scenario.live``).
    """
    config = check_live(scenario.live if config is None else config)
    bridge = Bridge(scenario, config)
    fleet = _Fleet(bridge, scenario)
    period = bridge.period
    gap = config.stale_after + period  # silence after which a vessel is lost
    now = 0.0
    fleet.send(now)
    bridge.start(now)
    commands = bridge.tick(now)
    for _ in range(2):
        now += period
        fleet.send(now)
        commands = bridge.tick(now)

    def lose(vessels: tuple[int, ...]) -> None:
        """``vessels`` fall silent until lost, then send again until they rejoin."""
        nonlocal now, commands
        now += gap
        fleet.send(now, skip=vessels)
        commands = bridge.tick(now)  # lost: another guidance, or none
        now += period
        fleet.send(now, skip=vessels)
        commands = bridge.tick(now)
        for _ in range(config.fresh_samples + 2):  # back, rejoins, then a step on the same view
            now += period
            fleet.send(now)
            commands = bridge.tick(now)

    n = scenario.n_vessels
    lose((n - 1,))
    lose(tuple(range(n)))
    # Each leg: the start formation moved onto each waypoint in turn (its centre
    # on the waypoint), so the guidance steps every leg's planner.
    start = fleet.positions.copy()
    centre = start.mean(axis=0)
    for waypoint in scenario.waypoints()[:-1]:
        fleet.positions = start + (np.asarray(waypoint, dtype=float) - centre)
        for _ in range(2):
            now += period
            fleet.send(now)
            commands = bridge.tick(now)
    if scenario.n_legs > 1:
        lose((n - 1,))
    dialect = _dialect()
    if dialect is not None:
        for kind in LIVE_COMMANDS:
            for cmd in [*commands, *bridge.stop_commands()]:
                command_message(dialect, cmd, kind, bridge.telemetry[cmd.vessel].sysid, 1,
                                int(now * 1000.0))
    for thrust_map in LIVE_THRUST_MAPS:
        other = dataclasses.replace(config, thrust_map=thrust_map)
        for i, v in enumerate(scenario.vessels):
            thrust_function(other, scenario, i)(0.5 * float(v.v_max))
    log = bridge.session_log(interrupted=True, meta={"links": [], "speedup": 1.0, "packets_sent": 0})
    from musv.output.run_folder import save_log

    with tempfile.TemporaryDirectory(prefix="musv-warm-up-") as folder:
        save_log(log, Path(folder))
    return log
