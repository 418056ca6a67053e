"""The core of ``musv live``: telemetry in, guidance, clamped commands out; no sockets, no clock.

:class:`Bridge` is what the network loop (:mod:`musv.bridges.mavlink.session`) drives:

* :meth:`Bridge.handle` takes each decoded MAVLink message from a vessel's
  link, at session time ``now``; anything malformed, unexpected or from a
  system id that is not the link's vessel is counted and ignored, never raised;
* :meth:`Bridge.start` lays the formation out from the positions the vessels
  report, as the offline simulation does from the scenario's start positions;
* :meth:`Bridge.tick` runs one guidance step (:meth:`musv.guidance.Guidance.step`)
  on the fleet as last reported, returns one :class:`Command` per vessel,
  clamped to its limits, and records the step for the session log (a
  :class:`~musv.log.SimLog`, the format ``musv run`` writes);
* :meth:`Bridge.stop_commands` is the stop sent on exit.

Frame: the scenario frame is the local tangent plane of :mod:`musv.bridges.mavlink.geo`,
x north and y east, so a position is ``LOCAL_POSITION_NED``'s ``(x, y)`` and a
heading is MAVLink's yaw. Angles are radians everywhere here.

Time: ``now`` is the bridge's clock [s], the wall clock times ``--speedup``:
it paces the guidance and measures freshness (the time since a position was
received). The vessels' own ``time_boot_ms`` orders their samples (a late or
repeated one is dropped), reveals a reboot, and gives the fleet's time, the
time of the log and of the guidance (:meth:`Bridge._advance_fleet_time`).

Lost vessels: a vessel whose last position is older than :func:`lost_after`
(``lost_after_missed`` of its own position periods, at most ``stale_after``) is
*lost*. It leaves the formation (the others keep their slots of the original
formation, re-centred on the target) and the others avoid it as a circular
obstacle at its last position of radius ``d + v_last min(age, stale_horizon)``
(``d`` the inter-vessel safe distance: it may have sailed on at its last speed
until Rover's guided timeout stopped it). It is sent stop commands, and
rejoins after ``fresh_samples`` new positions.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from musv.bridges.mavlink import rover
from musv.bridges.mavlink.geo import GeoOrigin
from musv.bridges.ship_slots import ShipSlots, heard_traffic
from musv.dynamics import voltage_for_speed
from musv.exceptions import MusvError
from musv.fleet import FleetState
from musv.guidance import Guidance, GuidanceMemory, GuidanceOutput
from musv.log import SimLog
from musv.obstacles import Obstacle, boundary
from musv.scenario.load import check_scenario
from musv.scenario.schema import (
    LIVE_COMMANDS,
    LIVE_POSITIONS,
    LIVE_THRUST_MAPS,
    FormationSpec,
    LiveSpec,
    Scenario,
)
from musv.traffic import Ship, traffic_records

#: A lost vessel's obstacle: influence radius as a share of its radius (IV.A's r_in = 0.2 r).
LOST_INFLUENCE_SHARE = 0.2
#: A ``time_boot_ms`` this far behind the last one may be a reboot, not a late packet [ms].
REBOOT_JUMP_MS = 10_000
#: A reboot is taken after this many positions on the new clock in a row (:func:`accept_position`):
#: one sample far back cannot tell a reboot from a packet replayed from long ago; a reboot goes on.
REBOOT_CONFIRM = 3
#: The first position of a reboot is at most this long after the autopilot's start [ms]:
#: ArduPilot streams telemetry within seconds of booting, so a "reboot" far into its new
#: clock is an old packet of the old one.
REBOOT_BOOT_MS_MAX = 300_000
#: ``GLOBAL_POSITION_INT.hdg`` when the heading is unknown [cdeg].
HDG_UNKNOWN = 65535

_RECORDED = ("time", "positions", "velocity", "unbounded_velocity", "heading", "task_velocity",
             "contribution", "active", "arrived", "actual_heading", "actual_speed", "yaw_rate",
             "command", "obstacle_distance", "obstacle_centres", "leg")


class LiveError(MusvError, ValueError):
    """``musv live`` cannot run as asked (an option, an address, a vessel that never answered)."""


#: The settings of the bridge recorded in the session log's ``meta["live"]["settings"]``.
LOGGED_SETTINGS = ("rate_hz", "stale_after", "lost_after_missed", "stale_horizon", "fresh_samples",
                   "command", "position", "thrust_map", "cruise_speed")
#: Intervals between a vessel's positions kept to estimate its rate (:func:`lost_after`).
RATE_WINDOW = 50
#: Intervals needed before the rate is trusted; until then ``stale_after`` alone applies.
RATE_SAMPLES = 5


def check_live(spec: LiveSpec) -> LiveSpec:
    """``spec`` when the bridge can run with it; else :class:`LiveError` naming the setting.

    The scenario loader checks a ``[live]`` table as it reads it; this checks
    the settings again once the command line has changed some of them
    (``musv live --rate ...``), and for a :class:`~musv.scenario.schema.LiveSpec`
    made in code.
    """
    checks = [
        ("rate", math.isfinite(spec.rate_hz) and 0.0 < spec.rate_hz <= 50.0, "a rate in (0, 50] Hz"),
        ("stale-after", math.isfinite(spec.stale_after) and spec.stale_after > 0.0, "a time > 0 s"),
        ("stale-horizon", math.isfinite(spec.stale_horizon) and spec.stale_horizon >= 0.0,
         "a time >= 0 s"),
        ("fresh-samples", spec.fresh_samples >= 1, "an integer >= 1"),
        ("lost-after-missed", spec.lost_after_missed >= 0, "an integer >= 0"),
        ("command", spec.command in LIVE_COMMANDS, "'velocity' or 'attitude'"),
        ("position", spec.position in LIVE_POSITIONS, "'local' or 'global'"),
        ("thrust-map", spec.thrust_map in LIVE_THRUST_MAPS, "'rover' or 'nomoto'"),
        ("cruise-speed", spec.cruise_speed is None or (
            math.isfinite(spec.cruise_speed) and spec.cruise_speed > 0.0), "a speed > 0 m/s"),
        ("wait", math.isfinite(spec.wait) and spec.wait > 0.0, "a time > 0 s"),
        ("ais-port", spec.ais_port is None or 0 <= spec.ais_port <= 65535, "a UDP port 0-65535"),
        ("ais-slots", 1 <= spec.ais_slots <= 64, "an integer 1-64"),
        ("ais-max-age", math.isfinite(spec.ais_max_age) and spec.ais_max_age > 0.0, "a time > 0 s"),
    ]
    for name, ok, expected in checks:
        if not ok:
            raise LiveError(f"live: {name}: expected {expected}, got {getattr(spec, _attr(name))!r}")
    if spec.origin is not None:
        try:
            origin_of(spec)
        except (TypeError, ValueError) as exc:
            raise LiveError(f"live: origin: {exc}") from None
    if spec.position == "global" and spec.origin is None:
        raise LiveError("live: position: 'global' needs the frame's origin (--origin LAT,LON[,ALT] "
                        "or [live] origin_lat_deg, origin_lon_deg)")
    if spec.ais_port is not None and spec.origin is None:
        raise LiveError("live: ais-port: AIS positions are geodetic and need the frame's origin "
                        "(--origin LAT,LON[,ALT] or [live] origin_lat_deg, origin_lon_deg)")
    return spec


def origin_of(spec: LiveSpec) -> GeoOrigin | None:
    """The frame's geodetic origin of ``spec`` (``(lat, lon, alt)`` in the scenario), or ``None``."""
    return None if spec.origin is None else GeoOrigin(*spec.origin)


def period_of(spec: LiveSpec) -> float:
    """Guidance period [s of session time]: one over ``rate_hz``."""
    return 1.0 / spec.rate_hz


def _attr(option: str) -> str:
    return {"rate": "rate_hz"}.get(option, option.replace("-", "_"))


@dataclass(frozen=True)
class Command:
    """What one vessel is told at one tick, already within its limits.

    Attributes:
        vessel: 0-based vessel index.
        stop: a stop (zero speed, heading held) rather than a guidance command.
        heading: yaw [rad], in [-pi, pi).
        speed: [m/s], in [0, v_max].
        thrust: [0, 1] (attitude commands; the speed's share of the cruise speed).
    """

    vessel: int
    stop: bool
    heading: float
    speed: float
    thrust: float

    @property
    def velocity_ned(self) -> tuple[float, float]:
        """(north, east) [m/s]: ``speed`` along ``heading``."""
        return self.speed * math.cos(self.heading), self.speed * math.sin(self.heading)


def wrap_yaw(angle: float) -> float:
    """``angle`` [rad] wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a level attitude (roll and pitch 0) headed ``yaw`` [rad], NED."""
    return math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)


def clamp_command(vessel: int, heading: float, speed: float, v_max: float, *,
                  fallback_heading: float, thrust_of: Any = None) -> Command:
    """A command within limits: speed in [0, v_max], yaw in [-pi, pi), thrust in [0, 1].

    A non-finite heading or speed (a guidance or telemetry fault) becomes a
    stop on ``fallback_heading``: the one command that is always safe.

    Args:
        vessel: 0-based index.
        heading: desired heading [rad].
        speed: desired speed [m/s].
        v_max: the vessel's limit [m/s].
        fallback_heading: the heading held by a stop [rad].
        thrust_of: ``speed -> thrust`` (attitude commands); ``None``: thrust 0.
    """
    stop = not (math.isfinite(heading) and math.isfinite(speed))
    if stop:
        heading = fallback_heading if math.isfinite(fallback_heading) else 0.0
        speed = 0.0
    speed = min(max(float(speed), 0.0), float(v_max))
    thrust = float(thrust_of(speed)) if thrust_of is not None else 0.0
    thrust = min(max(thrust, 0.0), 1.0) if math.isfinite(thrust) else 0.0
    return Command(vessel=vessel, stop=stop, heading=wrap_yaw(float(heading)), speed=speed,
                   thrust=thrust)


def stop_command(vessel: int, heading: float) -> Command:
    """Zero speed (and thrust), heading held at ``heading`` [rad]."""
    h = heading if math.isfinite(heading) else 0.0
    return Command(vessel=vessel, stop=True, heading=wrap_yaw(h), speed=0.0, thrust=0.0)


def command_message(dialect: Any, cmd: Command, kind: str, target_system: int, target_component: int,
                    time_boot_ms: int) -> Any:
    """``cmd`` as the MAVLink message ArduPilot Rover takes in GUIDED mode, sailed ahead.

    ``"velocity"``: SET_POSITION_TARGET_LOCAL_NED in ``MAV_FRAME_LOCAL_NED``,
    velocity ``speed`` along ``heading`` with everything else ignored (type
    mask ``0x0DC7``): Rover's ``handle_set_position_target_local_ned`` steers
    to ``atan2(vy, vx)`` at ``|(vx, vy)|`` and, with no yaw, never astern. A
    zero speed (a stop) has no direction, so it goes as velocity (0, 0) and
    yaw ``heading`` (``0x09C7``): heading held at zero speed, and not astern
    because vx = 0 is not negative. Velocity *with* a yaw is never sent to
    move: Rover sails it astern whenever vx < 0, i.e. on every heading more
    than 90 degrees from north (``docs/live.md``). ``"attitude"``:
    SET_ATTITUDE_TARGET, a level attitude headed ``heading`` and ``thrust``
    (>= 0: ahead), body rates ignored (type mask ``0x07``). No turn rate is
    sent: Rover's own ``ATC_STR_RAT_MAX`` limits it.

    Args:
        dialect: pymavlink's dialect module (``mavutil.mavlink``); passed in so
            that this module does not import pymavlink.
        cmd: a clamped command.
        kind: ``"velocity"`` or ``"attitude"``.
        target_system: the vessel's MAVLink system id.
        target_component: the component id of the vessel's autopilot.
        time_boot_ms: the sender's time [ms].
    """
    boot = int(time_boot_ms) & 0xFFFFFFFF
    if kind == "attitude":
        return dialect.MAVLink_set_attitude_target_message(
            boot, target_system, target_component, rover.TYPE_MASK_ATTITUDE_THRUST,
            list(quaternion_from_yaw(cmd.heading)), 0.0, 0.0, 0.0, cmd.thrust)
    vn, ve = cmd.velocity_ned
    if _float32(vn) == 0.0 and _float32(ve) == 0.0:
        # No direction survives the wire (float32): Rover would steer to atan2(0, 0),
        # north. Hold the heading by its yaw instead, at zero speed.
        return dialect.MAVLink_set_position_target_local_ned_message(
            boot, target_system, target_component, rover.MAV_FRAME_LOCAL_NED,
            rover.TYPE_MASK_VELOCITY_YAW, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, cmd.heading, 0.0)
    return dialect.MAVLink_set_position_target_local_ned_message(
        boot, target_system, target_component, rover.MAV_FRAME_LOCAL_NED, rover.TYPE_MASK_VELOCITY,
        0.0, 0.0, 0.0, vn, ve, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _float32(value: float) -> float:
    """``value`` as a float32 field of a MAVLink message carries it."""
    return float(np.float32(value))


def thrust_function(config: LiveSpec, scenario: Scenario, i: int):
    """``speed [m/s] -> thrust [0, 1]`` of vessel ``i`` for attitude commands.

    ``"rover"``: ArduPilot Rover turns SET_ATTITUDE_TARGET's thrust (-1..1)
    into a speed, ``thrust x WP_SPEED``; the bridge sends ``speed / cruise
    speed`` and never a negative thrust (no astern). ``"nomoto"``: thrust
    spans the voltage range linearly, as ``musv vessel-sim`` reads it, so the
    thrust is the voltage of that speed on the vessel's speed map.
    """
    if config.thrust_map == "nomoto":
        p = scenario.vessels[i].nomoto
        span = float(p.voltage_max - p.voltage_min)

        def nomoto(speed: float) -> float:
            if speed <= 0.0:
                return 0.0
            return (float(voltage_for_speed(p, speed)) - float(p.voltage_min)) / span
        return nomoto
    cruise = config.cruise_speed or float(scenario.vessels[i].v_max)
    return lambda speed: speed / cruise


# ---------------------------------------------------------------- telemetry


@dataclass
class Telemetry:
    """What is known of one vessel: its last heartbeat and its last accepted position.

    Attributes:
        name: the scenario's name for it; ``sysid``: its MAVLink system id.
        compid: component id of its autopilot (from its heartbeat).
        heartbeat_at: session time of its last heartbeat [s].
        mode: Rover mode number; ``armed``: arming state.
        position: (2,) [m] last position (x north, y east); ``position_at``:
            session time it was received [s]; ``boot_ms``: its ``time_boot_ms``.
        velocity: (2,) [m/s] over ground with that position.
        heading: [rad]; ``yaw_rate``: [rad/s].
        lost: excluded from the formation (stale, or back but not yet trusted).
        fresh_count: positions received since it was lost.
        seq: MAVLink packet sequence number of the last accepted position (``None``: unknown).
        reboot_run: ``(time_boot_ms, seq, session time)`` of the positions on a new,
            earlier clock received in a row, not yet taken as a reboot.
        reboots: reboots taken.
        ignored: reason -> count of its messages dropped.
        acks: command id -> ``(result, session time [s])`` of its last COMMAND_ACK
            addressed to a ground station (target system 0 or ``acks_for``).
        source: the sender its messages are taken from, on a link that tells
            senders apart (a UDP peer's address); ``None``: not yet heard, or a
            link of one peer (serial, TCP). ``source_at``: session time of its
            last message from there [s].
        duplicates: other senders that sent a vehicle's HEARTBEAT as its system id.
        intervals: ``time_boot_ms`` between its last accepted positions [s] (at
            most :data:`RATE_WINDOW`): its position rate (:func:`lost_after`).
    """

    name: str
    sysid: int
    compid: int = 1
    heartbeat_at: float | None = None
    mode: int | None = None
    armed: bool = False
    position: np.ndarray | None = None
    position_at: float | None = None
    boot_ms: int | None = None
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    heading: float | None = None
    yaw_rate: float = 0.0
    lost: bool = False
    fresh_count: int = 0
    seq: int | None = None
    reboot_run: list[tuple[int, int | None, float]] = field(default_factory=list)
    reboots: int = 0
    ignored: collections.Counter = field(default_factory=collections.Counter)
    acks: dict[int, tuple[int, float]] = field(default_factory=dict)
    source: Hashable | None = None
    source_at: float = -math.inf
    duplicates: list[Hashable] = field(default_factory=list)
    intervals: collections.deque = field(default_factory=lambda: collections.deque(maxlen=RATE_WINDOW))

    @property
    def speed(self) -> float:
        """Speed over ground [m/s] with the last position."""
        return float(np.hypot(*self.velocity))

    def age(self, now: float) -> float:
        """Session time since the last accepted position [s] (infinite before the first)."""
        return math.inf if self.position_at is None else max(0.0, now - self.position_at)

    @property
    def mode_name(self) -> str:
        """Rover mode's name (``"GUIDED"``, ``"HOLD"`` ...), or ``"mode N"`` for one not in RoverMode."""
        try:
            return rover.RoverMode(self.mode).name
        except ValueError:
            return f"mode {self.mode}"


def accept_position(tel: Telemetry, north: float, east: float, v_north: float, v_east: float,
                    boot_ms: int, now: float, seq: int | None = None) -> str | None:
    """Take one position sample; the reason it was refused, or ``None``.

    Refused: a non-finite value, or a ``time_boot_ms`` not after the last
    one (a packet delayed past its successor, or repeated). A sample more
    than :data:`REBOOT_JUMP_MS` behind the last is either a reboot of the
    autopilot or a packet replayed from long ago (a radio or a router
    re-sending old frames), and one sample cannot tell them apart; it was
    taken as a reboot, and a replayed packet then put the vessel back where it
    was. It is now held, and a reboot is taken only once
    :data:`REBOOT_CONFIRM` such samples have come in a row that go on like a
    freshly booted autopilot: the first within :data:`REBOOT_BOOT_MS_MAX` of
    its start, each after the one before by ``time_boot_ms`` and by packet
    sequence ``seq`` (MAVLink's 8-bit counter, mod 256; skipped when ``None``),
    and their ``time_boot_ms`` advancing with the session clock (between half
    and twice its pace, 0.2 s of slack: a burst of old packets arrives at
    once). A sample on the old clock in between shows the run was replayed.
    """
    values = (north, east, v_north, v_east)
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
        return "non-finite position or velocity"
    boot_ms = int(boot_ms)
    if tel.boot_ms is not None and boot_ms <= tel.boot_ms:
        if tel.boot_ms - boot_ms < REBOOT_JUMP_MS:
            return "position older than the last one (time_boot_ms)"
        if not _continues_reboot(tel.reboot_run, boot_ms, seq, now):
            tel.reboot_run = []
        if not tel.reboot_run and boot_ms > REBOOT_BOOT_MS_MAX:
            return "position replayed (time_boot_ms far behind the last one, not a reboot)"
        tel.reboot_run.append((boot_ms, seq, now))
        if len(tel.reboot_run) < REBOOT_CONFIRM:
            return "position far behind the last one (time_boot_ms): replayed, or a reboot not yet confirmed"
        tel.reboot_run = []
        tel.reboots += 1
    elif tel.reboot_run:
        # The old clock goes on: what came on the earlier one was replayed, not a reboot.
        tel.reboot_run = []
    if tel.boot_ms is not None and boot_ms > tel.boot_ms:
        # The vessel's own clock (not a reboot's jump back): the interval at which it
        # sent them, whatever bunched them on the way (a link's latency, a busy bridge).
        tel.intervals.append((boot_ms - tel.boot_ms) / 1000.0)
    tel.position = np.array([float(north), float(east)])
    tel.velocity = np.array([float(v_north), float(v_east)])
    tel.position_at = now
    tel.boot_ms = boot_ms
    tel.seq = seq
    if tel.lost:
        tel.fresh_count += 1
    return None


def _continues_reboot(run: list[tuple[int, int | None, float]], boot_ms: int, seq: int | None,
                      now: float) -> bool:
    """Whether a sample at ``boot_ms``, ``seq``, ``now`` goes on from ``run`` as a booted autopilot would."""
    if not run:
        return False
    first_ms, _, first_now = run[0]
    last_ms, last_seq, _ = run[-1]
    if boot_ms <= last_ms:
        return False
    if seq is not None and last_seq is not None and not 1 <= (seq - last_seq) % 256 <= 128:
        return False
    vessel_s, session_s = (boot_ms - first_ms) / 1000.0, now - first_now
    return 0.5 * session_s - 0.2 <= vessel_s <= 2.0 * session_s + 0.2


def _seq_of(msg: Any) -> int | None:
    """The MAVLink packet sequence number of ``msg`` (0-255), or ``None`` if it has none."""
    try:
        return int(msg.get_seq()) & 0xFF
    except Exception:  # noqa: BLE001 - a message made in code, not received
        return None


def position_period(tel: Telemetry) -> float | None:
    """[s] the interval of ``tel``'s positions: the median of its last ones (``None``: too few yet).

    On the vessel's clock (``time_boot_ms``), so positions that reach the
    bridge together (latency, a loop that was busy) still count at the rate
    they were sent; a lost packet makes one interval of two periods, which
    the median ignores.
    """
    if len(tel.intervals) < RATE_SAMPLES:
        return None
    return float(np.median(tel.intervals))


def lost_after(tel: Telemetry, config: LiveSpec, period: float = 0.0) -> float:
    """[s] the silence after which ``tel`` is lost.

    ``lost_after_missed`` of its own position periods (:func:`position_period`),
    never less than ``period`` (the guidance period: the bridge looks at each
    step) nor more than ``stale_after``; ``stale_after`` until its rate is
    known, or with ``lost_after_missed = 0``. A vessel streaming positions at
    4 Hz is lost after 2 s of silence (8 missed) instead of 3 s, the silence
    during which the others plan on its last position while it may sail on
    (:func:`unseen_closing`). Eight in a row: at 20 % of packets lost,
    independently, that happens once in about 400 000 positions (0.2^8), a
    false loss; five would be once in about 3000.
    """
    rate_period = position_period(tel)
    if config.lost_after_missed == 0 or rate_period is None:
        return config.stale_after
    return min(config.stale_after, max(config.lost_after_missed * rate_period, period))


def unseen_closing(lost_after_s: float, v_max_a: float, v_max_b: float, period: float) -> float:
    """[m] how much two vessels may close before the bridge sees that one of them is silent.

    Until a vessel is lost, the others plan on its last position, while it
    may sail on at up to its ``v_max_a`` (Rover keeps its last target until
    its guided timeout): with the other at up to ``v_max_b``, the gap may
    close by ``(v_max_a + v_max_b) (lost_after_s + period)`` unseen (the loss
    is noticed at the next guidance step, at most a period later). After
    that, the lost vessel is avoided with a radius that grows with its last
    speed (:func:`lost_radius`).
    """
    return (v_max_a + v_max_b) * (lost_after_s + period)


def update_lost(tel: Telemetry, now: float, config: LiveSpec, period: float = 0.0) -> str | None:
    """Apply the staleness rule at ``now``; a line saying what changed, or ``None``.

    A vessel becomes lost once its last position is older than
    :func:`lost_after` (``period``: the guidance period); it rejoins once
    ``fresh_samples`` positions have come in since, the last of them fresh.
    Going stale again restarts the count.
    """
    age = tel.age(now)
    limit = lost_after(tel, config, period)
    if age > limit:
        tel.fresh_count = 0
        if not tel.lost:
            tel.lost = True
            rate_period = position_period(tel)
            why = (f"{age / rate_period:.0f} of its {1.0 / rate_period:.3g} Hz positions missed"
                   if rate_period and limit < config.stale_after
                   else f"--stale-after {config.stale_after:g} s")
            return (f"{tel.name}: lost: no position for {age:.1f} s ({why}); the others avoid its "
                    "last position and it gets stop commands")
        return None
    if tel.lost and tel.fresh_count >= config.fresh_samples:
        tel.lost = False
        tel.fresh_count = 0
        return f"{tel.name}: back with fresh positions; rejoins the formation"
    return None


def lost_radius(tel: Telemetry, now: float, safe_distance: float, horizon: float) -> float:
    """[m] radius a lost vessel is avoided by: ``d + v_last min(age, horizon)``.

    Where it may be: it sailed on at its last speed at most until Rover's
    guided timeout (3 s) stopped it; ``horizon`` (5 s by default) covers
    that timeout and the stop.
    """
    age = tel.age(now)
    return safe_distance + tel.speed * min(age if math.isfinite(age) else horizon, horizon)


def lost_obstacle(tel: Telemetry, now: float, safe_distance: float, horizon: float) -> Obstacle:
    """A lost vessel as the circular obstacle the others avoid (:func:`lost_radius`)."""
    r = lost_radius(tel, now, safe_distance, horizon)
    return Obstacle(centre=(float(tel.position[0]), float(tel.position[1])), radius=r,
                    influence_radius=LOST_INFLUENCE_SHARE * r)


def local_from_message(msg: Any, config: LiveSpec) -> tuple[float, float, float, float, int] | None:
    """``(north, east, v_north, v_east, time_boot_ms)`` from a position message, or ``None``.

    LOCAL_POSITION_NED is taken as is (the frame's origin is every vessel's
    EKF origin); GLOBAL_POSITION_INT is projected about ``config.origin``
    (as a :class:`~musv.bridges.mavlink.geo.GeoOrigin`, equirectangular). Only the
    configured source is read.
    """
    kind = msg.get_type()
    if kind == "LOCAL_POSITION_NED" and config.position == "local":
        return (float(msg.x), float(msg.y), float(msg.vx), float(msg.vy), int(msg.time_boot_ms))
    if kind == "GLOBAL_POSITION_INT" and config.position == "global":
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ValueError(f"latitude/longitude out of range ({lat}, {lon})")
        north, east = origin_of(config).to_local(lat, lon)
        return (north, east, msg.vx * 0.01, msg.vy * 0.01, int(msg.time_boot_ms))
    return None


# ---------------------------------------------------------------- the fleet seen by the guidance


@dataclass(frozen=True)
class FleetView:
    """Which vessels the guidance steers now, and which are avoided as lost.

    Attributes:
        members: 0-based indices of the vessels in the formation, ascending.
        lost: 0-based indices of the lost vessels (with a known last position), ascending.
    """

    members: tuple[int, ...]
    lost: tuple[int, ...] = ()


def view_scenario(base: Scenario, view: FleetView, lost_obstacles: tuple[Obstacle, ...]) -> Scenario:
    """``base`` for the vessels of ``view.members``, with the lost vessels as extra obstacles.

    Each member keeps its slot of ``base``'s formation (every leg's), the
    remaining slots re-centred, so nobody changes place in the formation; the
    members keep their numbers' order, so the logical collision rule ranks
    them as before. With every vessel a member and none lost, ``base`` itself.
    """
    members = list(view.members)
    if len(members) == base.n_vessels and not lost_obstacles:
        return base

    def custom(offsets: np.ndarray) -> FormationSpec:
        kept = offsets[members]
        kept = kept - kept.mean(axis=0)
        # Offsets already in the scenario frame: orientation 0 keeps them as they are.
        return FormationSpec(shape="custom", size=base.formation.size, orientation=0.0,
                             offsets=tuple((float(a), float(b)) for a, b in kept), assignment="fixed")

    legs = tuple(replace(leg, formation=custom(base.leg_scenario(k).slot_offsets()))
                 for k, leg in enumerate(base.legs))
    return replace(base, vessels=tuple(base.vessels[i] for i in members),
                   obstacles=tuple(base.obstacles) + tuple(lost_obstacles),
                   formation=custom(base.slot_offsets()), legs=legs)


def level_key(label: str, view: FleetView, n_base_obstacles: int,
              n_scenario_obstacles: int | None = None) -> tuple:
    """An identity for a level of a view's guidance (its label), stable across views.

    Avoidance levels are ``("obstacle", k)`` for the scenario's obstacles,
    ``("ais", s)`` for ship slot ``s`` (the base's obstacles from
    ``n_scenario_obstacles`` on, when given: :mod:`musv.bridges.ship_slots`),
    ``("lost", j)`` for lost vessel ``j``'s obstacle and ``("usv", j)`` for
    vessel ``j`` (0-based indices of the full fleet); other levels are
    ``(label,)``. Labels are the log's level names (``avoid_obstacle_2``,
    ``avoid_usv_3``, ``target_reaching``, ...), numbered from 1 in the view.
    """
    for prefix, kind in (("avoid_obstacle_", "obstacle"), ("avoid_usv_", "usv")):
        if label.startswith(prefix) and label[len(prefix):].isdigit():
            k = int(label[len(prefix):]) - 1
            if kind == "usv":
                return ("usv", view.members[k])
            if n_scenario_obstacles is not None and n_scenario_obstacles <= k < n_base_obstacles:
                return ("ais", k - n_scenario_obstacles)
            if k < n_base_obstacles:
                return ("obstacle", k)
            return ("lost", view.lost[k - n_base_obstacles])
    return (label,)


def full_label(key: tuple) -> str:
    """The level of the full fleet's log a level key is written to.

    A lost vessel's obstacle goes to that vessel's own avoidance column:
    ``avoid_usv_j`` then means "keeping clear of USV j", alive or lost. Ship
    slot ``s`` is ``avoid_ais_{s + 1}``.
    """
    if key[0] == "obstacle":
        return f"avoid_obstacle_{key[1] + 1}"
    if key[0] == "ais":
        return f"avoid_ais_{key[1] + 1}"
    if key[0] in ("lost", "usv"):
        return f"avoid_usv_{key[1] + 1}"
    return key[0]


# ---------------------------------------------------------------- the session's record


class StepRecord:
    """The session's steps, one row per guidance step, kept in sealed blocks.

    A row is appended in O(1), and a block of :data:`BLOCK` rows, once full,
    is stacked into arrays and never written again. So :meth:`snapshot`, what
    a periodic save takes on the control loop, costs only the rows of the
    block being filled and a list of references, however long the session;
    the concatenation of the blocks (:meth:`Snapshot.arrays`), as long as the
    session, is left to the thread that writes the log. Stacking every row at
    each save (as was done) took about 0.4 s on the control loop for an hour at
    10 Hz (``python benchmarks/live_save.py``).
    """

    #: Rows per sealed block.
    BLOCK = 256

    def __init__(self, keys: tuple[str, ...]) -> None:
        """An empty record of the named arrays."""
        self.keys = keys
        self._blocks: list[dict[str, np.ndarray]] = []
        self._rows: dict[str, list[np.ndarray]] = {k: [] for k in keys}
        self.n = 0
        self.last: dict[str, np.ndarray] = {}

    def append(self, row: dict[str, np.ndarray]) -> None:
        """One step: an array for every key (the same shape at every step)."""
        for key in self.keys:
            self._rows[key].append(row[key])
        self.last = row
        self.n += 1
        if len(self._rows[self.keys[0]]) == self.BLOCK:
            self._blocks.append({k: np.stack(v) for k, v in self._rows.items()})
            self._rows = {k: [] for k in self.keys}

    def snapshot(self) -> Snapshot:
        """The rows so far, frozen: later appends do not change it."""
        tail = {k: np.stack(v) for k, v in self._rows.items()} if self._rows[self.keys[0]] else None
        return Snapshot(blocks=list(self._blocks) + ([tail] if tail is not None else []), n=self.n)


@dataclass(frozen=True)
class Snapshot:
    """A :class:`StepRecord`'s rows at one moment: its blocks, each an array per key."""

    blocks: list[dict[str, np.ndarray]]
    n: int

    def arrays(self) -> dict[str, np.ndarray]:
        """Every key's rows as one array (first axis: the steps)."""
        return {k: np.concatenate([b[k] for b in self.blocks]) for k in self.blocks[0]}


# ---------------------------------------------------------------- the bridge


@dataclass
class _Plan:
    """The guidance for one view, rebuilt when the view changes."""

    view: FleetView
    scenario: Scenario
    guidance: Guidance
    columns: np.ndarray  # (L_view,) column of each level in the full log
    goals: np.ndarray  # (N_view, 2)


class Bridge:
    """Telemetry table, staleness, guidance and command clamping for one fleet.

    Attributes:
        scenario: the mission (after :meth:`start`, with the measured start positions).
        config: the bridge's settings: the scenario's ``[live]`` table, with
            the command line's changes (checked by :func:`check_live`).
        telemetry: one :class:`Telemetry` per vessel, in scenario order.
        events: ``(session time [s], text)`` lines for the operator, oldest first;
            the caller prints and clears them.
        ignored: reason -> count of messages dropped on every link.
    """

    def __init__(self, scenario: Scenario, config: LiveSpec | None = None,
                 sysids: tuple[int, ...] | None = None):
        """Set up the telemetry table; nothing is sent or started.

        Args:
            scenario: the mission.
            config: the settings (default: ``scenario.live``).
            sysids: each vessel's MAVLink system id (default: ``config.sysids``, else 1, 2, ...).
        """
        config = check_live(scenario.live if config is None else config)
        n = scenario.n_vessels
        sysids = tuple(sysids or config.sysids) or tuple(range(1, n + 1))
        if len(sysids) != n or len(set(sysids)) != n or not all(1 <= s <= 255 for s in sysids):
            raise LiveError(f"live: sysids: expected {n} different system ids 1-255, got {list(sysids)}")
        self.scenario = scenario
        self.config = config
        self.telemetry = [Telemetry(name=v.name, sysid=s) for v, s in zip(scenario.vessels, sysids,
                                                                          strict=True)]
        self._by_sysid = {s: i for i, s in enumerate(sysids)}
        self.events: list[tuple[float, str]] = []
        self.ignored: collections.Counter = collections.Counter()
        self.started_at: float | None = None
        self._plan: _Plan | None = None
        self._slots: ShipSlots | None = None  # the ships heard on AIS (start(), with ais_port)
        self._guided = scenario
        self._memory: GuidanceMemory | None = None
        self._heading = np.zeros(n)
        self._arrived = np.zeros(n, dtype=bool)
        self._rec = StepRecord(_RECORDED)
        self._lost_log: list[dict[str, Any]] = []
        self._thrust = None
        self.commands_sent = 0
        self._loss_stated = False
        #: The system id the bridge speaks as: COMMAND_ACKs to it are recorded (Telemetry.acks).
        self.acks_for = 255

    @property
    def period(self) -> float:
        """Guidance period [s of session time]: one over ``config.rate_hz``."""
        return period_of(self.config)

    # ------------------------------------------------------------ input

    def handle(self, msg: Any, now: float, allowed: tuple[int, ...] | None = None,
               source: Hashable | None = None) -> bool:
        """Take one message received at session time ``now`` [s] on a link.

        A vessel's messages are taken from one sender: on a link that tells
        senders apart (``source``), the first to send as its system id (a
        ground station's heartbeat aside). Another sender using that id at the
        same time is a second vehicle with the same id, or a spoofer: its
        messages are ignored and counted, and a vehicle's HEARTBEAT from it is
        recorded in :attr:`Telemetry.duplicates`, which :meth:`duplicates`
        reports (the session refuses to start on it). A sender is replaced
        only once it has been silent for ``stale_after``: a vessel whose radio
        or companion computer restarted and came back from another port.

        Args:
            msg: a pymavlink message (or anything: what is not a usable
                message from one of ``allowed``'s vessels is counted and ignored).
            now: session time [s].
            allowed: 0-based indices of the vessels on this link (``None``: any).
            source: who sent it on the link (a UDP peer's ``(host, port)``), or
                ``None`` on a link of one peer.

        Returns:
            Whether it came from one of the link's vessels, from its sender
            (what a ground station is forwarded), used or not.
        """
        try:
            kind = msg.get_type()
            src = int(msg.get_srcSystem())
        except Exception:  # noqa: BLE001 - not a pymavlink message at all
            self._ignore("not a MAVLink message")
            return False
        if kind == "BAD_DATA" or kind.startswith("UNKNOWN"):
            self._ignore("unparseable bytes or unknown message id" if kind == "BAD_DATA"
                         else "unknown message id")
            return False
        i = self._by_sysid.get(src)
        if i is None or (allowed is not None and i not in allowed):
            self._ignore(f"{kind} from system {src}, not a vessel of this link")
            return False
        tel = self.telemetry[i]
        if source is not None and not self._from_its_sender(tel, msg, kind, now, source):
            return False
        try:
            reason = self._take(tel, msg, kind, now)
        except (TypeError, ValueError, OverflowError, AttributeError) as exc:
            reason = f"malformed {kind}: {exc}"
        if reason:
            tel.ignored[reason] += 1
            self._ignore(f"{tel.name}: {reason}")
        return True

    def _from_its_sender(self, tel: Telemetry, msg: Any, kind: str, now: float,
                         source: Hashable) -> bool:
        """Whether a message of ``tel``'s system id from ``source`` is the vessel's (see :meth:`handle`)."""
        heartbeat = kind == "HEARTBEAT"
        try:
            vehicle = heartbeat and msg.type != rover.MAV_TYPE_GCS and msg.autopilot != 8
        except AttributeError:
            vehicle = False
        if heartbeat and not vehicle:
            return True  # a ground station sharing the id: _take ignores it, and it claims nothing
        if tel.source is None or tel.source == source:
            tel.source, tel.source_at = source, now
            return True
        if now - tel.source_at > self.config.stale_after:
            self._event(now, f"{tel.name}: system {tel.sysid} now heard from {_sender(source)} "
                        f"(silent from {_sender(tel.source)} for {now - tel.source_at:.1f} s)")
            tel.source, tel.source_at = source, now
            return True
        if vehicle and source not in tel.duplicates:
            tel.duplicates.append(source)
            self._event(now, f"warning: {_duplicate_text(tel)}; only {_sender(tel.source)}'s "
                        "messages are taken")
        reason = f"system {tel.sysid} from a second sender {_sender(source)} (duplicate system id)"
        tel.ignored[reason] += 1
        self._ignore(f"{tel.name}: {reason}")
        return False

    def duplicates(self) -> list[str]:
        """One line per vessel whose system id a second vehicle uses on its link."""
        return [_duplicate_text(tel) for tel in self.telemetry if tel.duplicates]

    def _take(self, tel: Telemetry, msg: Any, kind: str, now: float) -> str | None:
        if kind == "HEARTBEAT":
            if msg.type == rover.MAV_TYPE_GCS or msg.autopilot == 8:  # 8: MAV_AUTOPILOT_INVALID
                return None  # a ground station sharing the system id; not the vessel
            armed = bool(msg.base_mode & rover.MAV_MODE_FLAG_SAFETY_ARMED)
            mode = int(msg.custom_mode)
            if tel.heartbeat_at is None:
                self._event(now, f"{tel.name}: heartbeat from system {tel.sysid} (type {msg.type}), "
                            f"{_mode_text(mode, armed)}")
            elif mode != tel.mode or armed != tel.armed:
                self._event(now, f"{tel.name}: now {_mode_text(mode, armed)}")
            tel.heartbeat_at, tel.mode, tel.armed = now, mode, armed
            tel.compid = int(msg.get_srcComponent()) or 1
            return None
        if kind in ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"):
            sample = local_from_message(msg, self.config)
            if sample is None:
                return None  # the other position source
            reboots = tel.reboots
            reason = accept_position(tel, *sample, now, seq=_seq_of(msg))
            if reason:
                return reason  # and its heading too: a replayed sample's is as old as its position
            if tel.reboots != reboots:
                self._event(now, f"{tel.name}: rebooted (time_boot_ms back to {tel.boot_ms} ms); "
                            "its positions are taken on its new clock")
            if kind == "GLOBAL_POSITION_INT" and msg.hdg != HDG_UNKNOWN:
                heading = math.radians(msg.hdg * 0.01)
                if math.isfinite(heading):
                    tel.heading = wrap_yaw(heading)
            return None
        if kind == "ATTITUDE":
            yaw, rate = float(msg.yaw), float(msg.yawspeed)
            if not (math.isfinite(yaw) and math.isfinite(rate)):
                return "non-finite attitude"
            tel.heading, tel.yaw_rate = wrap_yaw(yaw), rate
            return None
        if kind == "COMMAND_ACK":
            # Only the answers to this bridge (or to every ground station): another
            # ground station on the link gets its own.
            if int(msg.target_system) in (0, self.acks_for):
                tel.acks[int(msg.command)] = (int(msg.result), now)
            return None
        return None  # a message the bridge has no use for (VFR_HUD, ...)

    def _ignore(self, reason: str) -> None:
        if self.ignored[reason] == 0:
            self.events.append((math.nan, f"ignored: {reason} (counted from now on)"))
        self.ignored[reason] += 1

    def _event(self, now: float, text: str) -> None:
        self.events.append((now, text))

    # ------------------------------------------------------------ start

    def missing(self) -> list[str]:
        """Vessels not yet ready to start: no heartbeat, or no position, or no heading."""
        out = []
        for tel in self.telemetry:
            what = [w for w, ok in (("heartbeat", tel.heartbeat_at is not None),
                                    ("position", tel.position is not None),
                                    ("heading", tel.heading is not None)) if not ok]
            if what:
                out.append(f"{tel.name} (system {tel.sysid}): no {', '.join(what)}")
        return out

    def start(self, now: float) -> None:
        """Begin the session at ``now``: the formation is laid out from the reported positions.

        As the offline simulation lays it out from the scenario's start
        positions (course, slot assignment). A vessel reported inside an
        obstacle is an error, as in a scenario file.
        """
        if self.missing():
            raise LiveError(f"live: cannot start: {'; '.join(self.missing())}")
        vessels = tuple(replace(v, position=(float(t.position[0]), float(t.position[1])),
                                heading=float(t.heading))
                        for v, t in zip(self.scenario.vessels, self.telemetry, strict=True))
        scenario = replace(self.scenario, vessels=vessels)
        try:
            check_scenario(scenario)
        except MusvError as exc:
            raise LiveError(f"live: the vessels' reported positions: {exc}") from None
        self.scenario = scenario
        self.started_at = now
        self._boot0 = [int(t.boot_ms) for t in self.telemetry]
        self._reboots = [t.reboots for t in self.telemetry]
        self._fleet_time = 0.0
        self._last_now = now
        self._slots = None
        self._guided = scenario  # what the guidance is built on: with the ship slots, if any
        if self.config.ais_port is not None:
            if "collision_avoidance" not in scenario.guidance.stack:
                raise LiveError("live: ais-port: the guidance's stack has no collision_avoidance, so "
                                "no ship heard on AIS would be avoided")
            self._slots = ShipSlots(scenario, self.config.ais_slots, self.period)
            self._guided = self._slots.guided(scenario)
        self._full = Guidance.from_scenario(self._guided)
        everyone = FleetView(members=tuple(range(scenario.n_vessels)))
        self._labels = tuple(full_label(level_key(label, everyone, len(self._guided.obstacles),
                                                  len(scenario.obstacles)))
                             for label in self._full.labels)
        self._goals_full = scenario.goals()
        self._heading = np.array([t.heading for t in self.telemetry], dtype=float)
        self._thrust = [thrust_function(self.config, scenario, i) for i in range(scenario.n_vessels)]
        self._v_max = scenario.v_max()
        self._safe = float(self._safe_distance(scenario))
        self._loss_stated = False

    def loss_detection(self) -> dict[str, Any]:
        """How soon a silent vessel is taken for lost, and what that allows (:func:`unseen_closing`).

        From each vessel's position rate as measured so far. A dict: ``"lost_after_s"``
        (one per vessel), ``"unseen_closing_m"`` (the worst pair: the two largest
        ``v_max``), ``"text"`` (a line for the operator).
        """
        period = self.period
        after = [lost_after(tel, self.config, period) for tel in self.telemetry]
        v = sorted((float(x) for x in self.scenario.v_max()), reverse=True) + [0.0]
        closing = unseen_closing(max(after), v[0], v[1], period)
        rates = [position_period(tel) for tel in self.telemetry]
        shown = ", ".join(f"{tel.name} {a:.2f} s" + (f" ({1.0 / r:.3g} Hz)" if r else "")
                          for tel, a, r in zip(self.telemetry, after, rates, strict=True))
        text = (f"a silent vessel is lost after {shown} without a position "
                f"({self.config.lost_after_missed} missed positions, at most --stale-after "
                f"{self.config.stale_after:g} s); until then two vessels may close by up to "
                f"{closing:.2f} m unseen ((v_max + v_max) x (lost after + one period))")
        return {"lost_after_s": after, "unseen_closing_m": closing, "text": text}

    @staticmethod
    def _safe_distance(scenario: Scenario) -> float:
        params = scenario.guidance.params.get("collision_avoidance")
        if params is None:
            from musv.tasks import TASK_TYPES
            params = TASK_TYPES["collision_avoidance"].Params()
        return params.vessel_safe_distance_m

    def _make_plan(self, view: FleetView, obstacles: tuple[Obstacle, ...]) -> _Plan:
        scenario = view_scenario(self._guided, view, obstacles)
        guidance = self._full if scenario is self._guided else Guidance.from_scenario(scenario)
        n_obs, n_scenario = len(self._guided.obstacles), len(self.scenario.obstacles)
        columns = np.array([self._labels.index(full_label(level_key(label, view, n_obs, n_scenario)))
                            for label in guidance.labels], dtype=int)
        return _Plan(view=view, scenario=scenario, guidance=guidance, columns=columns,
                     goals=scenario.goals())

    # ------------------------------------------------------------ one step

    @property
    def n_steps(self) -> int:
        """Guidance steps recorded so far."""
        return self._rec.n

    @property
    def session_time(self) -> float:
        """Session time of the last recorded step, from the start [s]."""
        return float(self._rec.last["time"]) if self._rec.n else 0.0

    @property
    def done(self) -> bool:
        """Every vessel in the formation has arrived (a lost vessel does not hold the session open)."""
        if self._plan is None or not self._plan.view.members:
            return False
        return bool(self._arrived[list(self._plan.view.members)].all())

    def tick(self, now: float, ships: Mapping[Hashable, Ship] | None = None) -> list[Command]:
        """One guidance step at session time ``now`` [s]: a command for every vessel.

        Lost vessels are stopped; the others get the guidance's plan as
        heading and speed (the speed along the current heading under
        ``speed_reference = "projected"``, as the offline loop's autopilot
        takes it), clamped to their limits.

        Args:
            now: session time [s].
            ships: the traffic picture at ``now`` by a key of each ship (its
                MMSI: :meth:`musv.bridges.ais.AisPicture.by_mmsi`), read when
                ``config.ais_port`` is set; the nearest ``config.ais_slots``
                are avoided (:mod:`musv.bridges.ship_slots`).
        """
        if self.started_at is None:
            raise RuntimeError("tick() before start()")
        n = self.scenario.n_vessels
        changes = []
        for tel in self.telemetry:
            change = update_lost(tel, now, self.config, self.period)
            if change:
                self._event(now, change)
                changes.append(tel)
        t = self._advance_fleet_time(now)
        if not self._loss_stated and (self.config.lost_after_missed == 0 or all(
                position_period(tel) is not None for tel in self.telemetry)):
            # Once every vessel's rate is known: the operator's figure of what a loss allows.
            self._loss_stated = True
            self._event(now, self.loss_detection()["text"])
        for tel in changes:
            self._lost_log.append({"t": t, "vessel": tel.name, "lost": tel.lost})
        members = tuple(i for i, tel in enumerate(self.telemetry) if not tel.lost)
        lost = tuple(i for i, tel in enumerate(self.telemetry) if tel.lost)
        view = FleetView(members=members, lost=lost)
        obstacles = tuple(lost_obstacle(self.telemetry[j], now, self._safe, self.config.stale_horizon)
                          for j in lost)
        previous = self._plan
        if not members:
            # Every vessel lost at once: there is no formation to plan for (a
            # scenario of no vessel is no scenario: the guidance cannot be built
            # for it), so every vessel is stopped and the last plan is kept. When
            # vessels come back, the view differs from the kept plan's, so the
            # guidance is rebuilt for them on the leg being sailed.
            plan = previous
        elif previous is not None and previous.view == view and not lost:
            plan = previous  # the same fleet as last time: the same guidance
        else:
            plan = self._plan = self._make_plan(view, obstacles)
        positions = np.stack([tel.position for tel in self.telemetry])
        headings = np.array([tel.heading for tel in self.telemetry], dtype=float)
        speeds = np.array([tel.speed for tel in self.telemetry])
        n_levels = len(self._labels)
        velocity = np.zeros((n, 2))
        unbounded = np.zeros((n, 2))
        task_velocity = np.zeros((n, n_levels, 2))
        contribution = np.zeros((n, n_levels, 2))
        active = np.zeros((n, n_levels), dtype=bool)
        leg = self._memory.leg if self._memory is not None else 0
        commands: dict[int, Command] = {}
        if self._slots is not None:
            for line in self._slots.update(ships or {}, positions[list(members)],
                                           [self.telemetry[i].name for i in members], t):
                self._event(now, line)
        if members:
            assert plan is not None  # built above for these members
            if self._slots is not None:
                self._slots.place(plan.guidance, t)
            rows = list(members)
            fleet = FleetState(positions[rows], headings[rows], speeds[rows], time=t)
            if self._memory is None:
                memory = plan.guidance.initial_memory(fleet)
            elif previous is not None and previous.view != view:
                # Another fleet, another stack: the guidance starts afresh on
                # the leg being sailed. Onset errors (eq. 13) are taken anew,
                # so an avoidance under way restarts at its full escape speed.
                memory = replace(plan.guidance.initial_memory(fleet), leg=self._memory.leg)
            else:
                memory = self._memory
            out, memory = plan.guidance.step(fleet, memory, levels=True)
            self._memory = memory
            leg = out.leg
            self._heading[rows] = out.heading
            self._scatter(out, rows, plan.columns, velocity, unbounded, task_velocity,
                          contribution, active)
            on_final = out.leg == self.scenario.n_legs - 1
            near = np.linalg.norm(positions[rows] - plan.goals, axis=1) <= (
                self.scenario.simulation.arrival_tolerance)
            self._arrived[rows] |= on_final & near
            projected = self.scenario.simulation.speed_reference == "projected"
            for r, i in enumerate(rows):
                heading, speed = float(out.heading[r]), float(out.speed[r])
                if projected:
                    # A boat cannot sail sideways: the part of the plan along its bow.
                    speed = max(0.0, speed * math.cos(heading - headings[i]))
                commands[i] = clamp_command(i, heading, speed, self._v_max[i],
                                            fallback_heading=headings[i], thrust_of=self._thrust[i]
                                            if self.config.command == "attitude" else None)
        for i in lost:
            commands[i] = stop_command(i, headings[i])
        ordered = [commands[i] for i in range(n)]
        self._record(t, positions, velocity, unbounded, task_velocity, contribution, active, headings,
                     speeds, ordered, leg)
        return ordered

    def _advance_fleet_time(self, now: float) -> float:
        """The fleet's own time since the start [s], for the log and the guidance.

        The median, over the vessels in the formation, of the ``time_boot_ms``
        elapsed since their first position of the session: the vessels' clocks,
        not the bridge's, so a bridge that is late (a busy computer) or
        vessels that are (a starved simulator) do not stretch the logged
        times. Never runs backwards; with no vessel in the formation it runs
        on the bridge's clock.
        """
        elapsed = []
        for i, tel in enumerate(self.telemetry):
            if tel.lost or tel.boot_ms is None:
                continue
            if tel.reboots != self._reboots[i] or tel.boot_ms < self._boot0[i]:
                # Rebooted: anchor its new clock to the fleet's.
                self._boot0[i] = tel.boot_ms - int(self._fleet_time * 1000.0)
                self._reboots[i] = tel.reboots
            elapsed.append((tel.boot_ms - self._boot0[i]) / 1000.0)
        if elapsed:
            t = max(self._fleet_time, float(np.median(elapsed)))
        else:
            t = self._fleet_time + max(0.0, now - self._last_now)
        self._fleet_time, self._last_now = t, now
        return t

    @staticmethod
    def _scatter(out: GuidanceOutput, rows: list[int], columns: np.ndarray, velocity: np.ndarray,
                 unbounded: np.ndarray, task_velocity: np.ndarray, contribution: np.ndarray,
                 active: np.ndarray) -> None:
        """Write a view's plan into the full fleet's arrays (rows: vessels, columns: levels)."""
        r = np.array(rows)[:, None]
        velocity[rows] = out.velocity
        unbounded[rows] = out.unbounded_velocity
        task_velocity[r, columns[None, :]] = out.task_velocity
        contribution[r, columns[None, :]] = out.contribution
        active[r, columns[None, :]] = out.active

    def _record(self, t: float, positions: np.ndarray, velocity: np.ndarray, unbounded: np.ndarray,
                task_velocity: np.ndarray, contribution: np.ndarray, active: np.ndarray,
                headings: np.ndarray, speeds: np.ndarray, commands: list[Command], leg: int) -> None:
        s = self.scenario
        distance, _, _ = boundary(s.obstacles, positions, t)
        centres = np.array([o.centre_at(t) if o.shape == "circle" else o.vertices[0]
                            for o in s.obstacles]).reshape(-1, 2)
        second = [c.thrust if self.config.command == "attitude" else c.speed for c in commands]
        command = np.column_stack([[c.heading for c in commands], second])
        yaw_rate = np.array([tel.yaw_rate for tel in self.telemetry])
        self._rec.append({
            "time": np.asarray(t), "positions": positions, "velocity": velocity,
            "unbounded_velocity": unbounded, "heading": self._heading.copy(),
            "task_velocity": task_velocity, "contribution": contribution, "active": active,
            "arrived": self._arrived.copy(), "actual_heading": headings,
            "actual_speed": speeds, "yaw_rate": yaw_rate, "command": command,
            "obstacle_distance": distance, "obstacle_centres": centres, "leg": np.asarray(leg),
        })

    def active_levels(self) -> list[tuple[str, ...]]:
        """Each vessel's active levels at the last step, by label (none before the first)."""
        if not self._rec.n:
            return [() for _ in self.telemetry]
        return [tuple(lab for lab, on in zip(self._labels, row, strict=True) if on)
                for row in self._rec.last["active"]]

    def stop_commands(self) -> list[Command]:
        """A stop for every vessel, heading held at its last known heading."""
        return [stop_command(i, tel.heading if tel.heading is not None else 0.0)
                for i, tel in enumerate(self.telemetry)]

    # ------------------------------------------------------------ the session log

    def session_log(self, *, interrupted: bool = False, meta: dict[str, Any] | None = None) -> SimLog:
        """Everything recorded so far as a :class:`~musv.log.SimLog` (``musv run``'s format).

        ``model`` is ``"live"``; ``command`` holds what was sent, heading [rad]
        and speed [m/s] (``"velocity"``) or heading and thrust (``"attitude"``);
        ``dt`` is the guidance period. A lost vessel's row holds its last
        position and a zero plan; ``meta["live"]`` lists when vessels were
        lost and back, the messages ignored and the settings.
        """
        return self.session_log_later(interrupted=interrupted, meta=meta)()

    def session_log_later(self, *, interrupted: bool = False,
                          meta: dict[str, Any] | None = None) -> Callable[[], SimLog]:
        """:meth:`session_log` as of now, to be built by calling the function returned.

        What changes as the session goes on (the record's rows, the counts
        and events of ``meta["live"]``) is taken now, at the cost of the
        rows not yet sealed in a block (:class:`StepRecord`); the function,
        called on another thread while the session goes on, does the work
        that grows with the session's length.
        """
        if self._rec.n == 0:
            raise LiveError("live: no guidance step was made, so there is no session to log")
        snapshot = self._rec.snapshot()
        s = self.scenario
        second = "thrust" if self.config.command == "attitude" else "speed"
        info = {
            "settings": {**{name: getattr(self.config, name) for name in LOGGED_SETTINGS},
                         "origin": dataclasses.asdict(origin_of(self.config)) if self.config.origin
                         else None},
            "sysids": [tel.sysid for tel in self.telemetry],
            "lost_events": [dict(e) for e in self._lost_log],
            "ignored": dict(self.ignored),
            "commands_sent": self.commands_sent,
            "loss_detection": {k: v for k, v in self.loss_detection().items() if k != "text"},
            **({"ais": self._slots.record()} if self._slots is not None else {}),
            **(meta or {}),
        }
        fixed = dict(
            scenario=s.name, method=s.guidance.method, model="live",
            vessel_names=tuple(v.name for v in s.vessels), labels=self._labels,
            command_names=("heading", second), goals=self._goals_full, waypoints=s.waypoints(),
            leg_offsets=np.stack([s.leg_scenario(k).slot_offsets() for k in range(s.n_legs)]),
            target=np.asarray(s.target, dtype=float),
            obstacle_specs=tuple(dataclasses.asdict(o) for o in s.obstacles),
            v_max=s.v_max(), slot_offsets=s.slot_offsets(), dt=self.period,
            completed=bool(self._rec.last["arrived"].all()), interrupted=interrupted,
            traffic=traffic_records(s), meta={"live": info})
        ais = info.get("ais")

        def build() -> SimLog:
            arrays = snapshot.arrays()
            if not ais:
                return SimLog(**fixed, **arrays)
            # The ships heard on AIS join the log's obstacles and traffic as they sailed.
            specs, centres, distance, ships = heard_traffic(ais, arrays["time"], arrays["positions"],
                                                            len(s.obstacles))
            arrays["obstacle_centres"] = np.concatenate([arrays["obstacle_centres"], centres], axis=1)
            arrays["obstacle_distance"] = np.concatenate([arrays["obstacle_distance"], distance], axis=2)
            return SimLog(**{**fixed, "obstacle_specs": fixed["obstacle_specs"] + tuple(specs),
                             "traffic": fixed["traffic"] + tuple(ships)}, **arrays)
        return build


def _sender(source: Hashable | None) -> str:
    """A sender for the operator: ``host:port`` of a UDP peer's address, else as it is."""
    if isinstance(source, tuple) and len(source) == 2 and isinstance(source[1], int):
        return f"{source[0]}:{source[1]}"
    return str(source)


def _duplicate_text(tel: Telemetry) -> str:
    senders = ", ".join(_sender(s) for s in (tel.source, *tel.duplicates))
    return (f"{tel.name}: {1 + len(tel.duplicates)} vehicles send heartbeats as system {tel.sysid} "
            f"({senders}): give each boat its own SYSID_THISMAV")


def _mode_text(mode: int, armed: bool) -> str:
    try:
        name = rover.RoverMode(mode).name
    except ValueError:
        name = f"mode {mode}"
    return f"{name}, {'armed' if armed else 'disarmed'}"
