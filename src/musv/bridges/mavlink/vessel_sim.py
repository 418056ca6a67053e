"""One Dolphin-I vessel behind a MAVLink endpoint, behaving as ArduPilot Rover in GUIDED mode.

Two layers:

* :class:`VesselSim`, the vehicle, pure and socket-free: it takes decoded
  MAVLink messages (:meth:`VesselSim.handle`), advances the vessel model
  (:meth:`VesselSim.advance_to`, one control cycle per :meth:`VesselSim.step`)
  and produces the telemetry due at a given time (:meth:`VesselSim.outgoing`).
  Time is passed in, never read from a clock, so tests drive it step by step.
* :func:`serve`, the thin network loop: it reads packets from a pymavlink
  connection, passes them through the :class:`~musv.bridges.mavlink.faults.FaultInjector`,
  and writes the replies and the telemetry back, at wall-clock rate times a
  speed-up factor.

The vessel is the engine's: :class:`~musv.dynamics.NomotoModel` (eq. 6)
integrated with :func:`~musv.dynamics.rk4_step` at ``dt`` (0.1 s, the paper's
cycle) under the PID autopilot of :mod:`musv.control` (eq. 18). ArduPilot's
guided targets become the autopilot's heading and speed references by Rover's
own rules (``Rover/GCS_MAVLink_Rover.cpp``; ``docs/live.md`` cites them):

* ``SET_POSITION_TARGET_LOCAL_NED`` (``handle_set_position_target_local_ned``):
  a vector counts as ignored when any of its x/y bits is set
  (``Rover/defines.h``); velocity gives the speed ``|(vx, vy)|`` and the
  heading ``atan2(vy, vx)``; a yaw replaces that heading, a yaw rate turns
  the heading at that rate; body frames add the current heading. With the
  velocity *and* a yaw or yaw rate, ``vx < 0`` means astern (Rover's
  ``speed_dir = -1``, in every frame): the bow is steered to the heading
  and the boat goes astern at the speed. A target whose acceleration is not
  ignored is dropped, as Rover drops it;
* ``SET_ATTITUDE_TARGET`` (``handle_set_attitude_target``) with thrust: the
  heading of the quaternion, or a turn rate when the body yaw rate is not
  ignored; thrust in [-1, 1], its magnitude spanning the voltage range
  linearly, the speed reference the speed of that voltage, astern when the
  thrust is negative. Rover instead scales its cruise speed by the thrust;
  over the voltage range both give 0 at 0 and the top speed at 1.

Astern: Rover's heading controller still steers the bow (``AP_MotorsUGV``
reverses the rudder when backing up), so astern here is the same heading
loop with the propeller reversed: the vessel moves along ``-bow`` at the
speed the voltage gives ahead (Dolphin-I has no identified astern map; this
is the symmetric one).

Every received target is clamped to the vessel's limits (speed within
``[-max_speed, max_speed]``, heading wrapped) before it reaches the autopilot,
whose rudder and voltage are saturated by the model; both what was received and
what was applied are recorded (:class:`CommandRecord`, :class:`ActuatorRecord`).

Frame: project x is north, y is east (:mod:`musv.bridges.mavlink.geo`), so the
project heading is MAVLink's yaw.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from musv.bridges.mavlink import rover
from musv.bridges.mavlink.faults import FaultInjector
from musv.bridges.mavlink.geo import GeoOrigin
from musv.bridges.mavlink.rover import RoverMode
from musv.control import AutopilotConfig, AutopilotState, autopilot_step
from musv.dynamics import NomotoModel, NomotoParams, rk4_step, speed_map

try:  # pymavlink is the optional extra ``musv[live]``; name it when it is missing.
    from pymavlink.dialects.v20 import ardupilotmega as mavlink
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError(
        "musv.bridges.mavlink.vessel_sim needs pymavlink: pip install 'musv[live]'") from exc

#: A callable returning one position-noise sample, (north, east) [m].
NoiseFn = Callable[[], tuple[float, float]]
#: A callable receiving every record as ``(kind, fields)``, e.g. a JSONL writer.
RecordSink = Callable[[str, dict[str, Any]], None]

#: Slack when comparing simulated times [s], against rounding in k * dt.
_EPS = 1e-9


@dataclass(frozen=True)
class TelemetryRates:
    """Publication rates of the telemetry [Hz, simulated time]; 0 disables a message.

    The defaults are those a ground station typically gets from ArduPilot
    (heartbeat 1 Hz, position and attitude at the ``SR*`` "10 Hz" streams,
    VFR_HUD at 4 Hz).
    """

    heartbeat_hz: float = 1.0
    global_position_hz: float = 10.0
    local_position_hz: float = 10.0
    attitude_hz: float = 10.0
    vfr_hud_hz: float = 4.0

    def __post_init__(self) -> None:
        """Check that every rate is finite and >= 0 [Hz]."""
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{f.name}: expected a finite rate >= 0 [Hz], got {value}")


@dataclass(frozen=True)
class VesselSimConfig:
    """One simulated vessel.

    Attributes:
        sysid: MAVLink system id, 1..255 (one per vessel).
        compid: MAVLink component id (1, the autopilot).
        params: vessel model parameters (Dolphin-I by default); scalars only.
        dt: control and integration step [s].
        origin: geodetic point of the project frame's origin.
        start_north_m: initial x (north) [m].
        start_east_m: initial y (east) [m].
        start_heading: initial heading [rad], from north toward east.
        guided_timeout_s: time without a new guided target after which the
            vessel stops [s] (ArduPilot Rover: 3 s).
        initial_mode: the mode at boot (ArduPilot Rover's ``INITIAL_MODE``, MANUAL).
        rates: telemetry rates.
        history: how many records of each kind are kept in memory.
    """

    sysid: int = 1
    compid: int = 1
    params: NomotoParams = field(default_factory=NomotoParams)
    dt: float = 0.1
    origin: GeoOrigin = field(default_factory=GeoOrigin)
    start_north_m: float = 0.0
    start_east_m: float = 0.0
    start_heading: float = 0.0
    guided_timeout_s: float = 3.0
    initial_mode: RoverMode = RoverMode.MANUAL
    rates: TelemetryRates = field(default_factory=TelemetryRates)
    history: int = 100_000

    def __post_init__(self) -> None:
        """Check the ids, the step, the guided timeout, scalar parameters, the mode and the start."""
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"sysid: expected 1..255, got {self.sysid}")
        if not 0 <= self.compid <= 255:
            raise ValueError(f"compid: expected 0..255, got {self.compid}")
        if not (math.isfinite(self.dt) and 0.0 < self.dt <= 1.0):
            raise ValueError(f"dt: expected a step in (0, 1] [s], got {self.dt}")
        if not (math.isfinite(self.guided_timeout_s) and self.guided_timeout_s > 0.0):
            raise ValueError(f"guided timeout: expected a finite value > 0 [s], "
                             f"got {self.guided_timeout_s}")
        if np.ndim(self.params.K) != 0:
            raise ValueError("params: one vessel per simulator, expected scalar parameters")
        if self.initial_mode not in rover.SUPPORTED_MODES:
            raise ValueError(f"initial mode: expected one of "
                             f"{sorted(m.name for m in rover.SUPPORTED_MODES)}, got {self.initial_mode}")
        for name in ("start_north_m", "start_east_m", "start_heading"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name}: expected a finite value, got {getattr(self, name)}")


@dataclass(frozen=True)
class CommandRecord:
    """One guided target as received and as applied.

    Attributes:
        t: simulated time of receipt [s].
        message: MAVLink message name.
        accepted: whether the target was acted upon.
        reason: why not, when not accepted ("" otherwise).
        heading_requested: heading asked for [rad] (None when the message had none usable).
        speed_requested: speed asked for [m/s] (velocity targets): ``|(vx, vy)|``,
            negative when Rover's rules read the target as astern.
        thrust_requested: thrust asked for [-1..1] (attitude targets).
        turn_rate_requested: turn rate asked for [rad/s] (turn-rate targets).
        heading_applied: heading reference given to the autopilot [rad], wrapped
            (for a turn-rate target, where the turn starts).
        speed_applied: speed reference given to the autopilot [m/s], within
            [-max_speed, max_speed]; negative: astern.
    """

    t: float
    message: str
    accepted: bool
    reason: str = ""
    heading_requested: float | None = None
    speed_requested: float | None = None
    thrust_requested: float | None = None
    turn_rate_requested: float | None = None
    heading_applied: float | None = None
    speed_applied: float | None = None


@dataclass(frozen=True)
class ActuatorRecord:
    """One control cycle: references, the applied actuator command and the state after it.

    Attributes:
        t: simulated time at the start of the cycle [s].
        mode: Rover mode name.
        armed: armed state.
        heading_ref: heading reference [rad] (None when the actuators are idle).
        speed_ref: speed reference [m/s], negative astern (None when the actuators are idle).
        rudder: applied rudder [rad].
        voltage: applied propeller voltage [V] (its magnitude: astern reverses the propeller).
        north: x after the cycle [m].
        east: y after the cycle [m].
        heading: heading after the cycle [rad], wrapped.
        speed: speed through the water along the bow over the cycle [m/s]; negative: astern.
    """

    t: float
    mode: str
    armed: bool
    heading_ref: float | None
    speed_ref: float | None
    rudder: float
    voltage: float
    north: float
    east: float
    heading: float
    speed: float


class VesselSim:
    """The vehicle: ArduPilot Rover's GUIDED-mode protocol around the Dolphin-I model.

    Not thread-safe; one owner calls :meth:`handle`, :meth:`advance_to` and
    :meth:`outgoing` with non-decreasing times.

    Attributes:
        config: the vessel.
        commands: the last ``config.history`` guided targets (:class:`CommandRecord`).
        actuators: the last ``config.history`` control cycles (:class:`ActuatorRecord`).
        events: the last ``config.history`` state changes as ``(t [s], text)``.
    """

    def __init__(self, config: VesselSimConfig | None = None, *, noise: NoiseFn | None = None,
                 sink: RecordSink | None = None) -> None:
        """Boot the vessel at rest, disarmed, in ``config.initial_mode``.

        Args:
            config: the vessel (defaults: Dolphin-I, sysid 1).
            noise: position noise for the reported positions (none by default).
            sink: receives every record as it is made, e.g. to write a log file.
        """
        self.config = config or VesselSimConfig()
        self._noise = noise
        self._sink = sink
        self.model = NomotoModel(self.config.params)
        self.autopilot = AutopilotConfig.for_vessel(self.config.params)
        c = self.config
        self._x, self._u = self.model.initial_state(
            [[c.start_north_m, c.start_east_m]], [c.start_heading], [0.0])
        self._ap_state = AutopilotState()
        self.t = 0.0
        self._steps = 0
        self.mode = c.initial_mode
        self.armed = False
        # (heading [rad], speed [m/s], negative astern, turn rate [rad/s] turning the
        # heading, or None for a heading target)
        self._target: tuple[float, float, float | None] | None = None
        self._direction = 1.0  # +1 ahead, -1 astern: the propeller's sense over the last cycle
        self._target_time = -math.inf
        self._hold_heading = c.start_heading
        self.commands: collections.deque[CommandRecord] = collections.deque(maxlen=c.history)
        self.actuators: collections.deque[ActuatorRecord] = collections.deque(maxlen=c.history)
        self.events: collections.deque[tuple[float, str]] = collections.deque(maxlen=c.history)
        self._intervals = {
            rover.MSG_ID_HEARTBEAT: _interval(c.rates.heartbeat_hz),
            rover.MSG_ID_GLOBAL_POSITION_INT: _interval(c.rates.global_position_hz),
            rover.MSG_ID_LOCAL_POSITION_NED: _interval(c.rates.local_position_hz),
            rover.MSG_ID_ATTITUDE: _interval(c.rates.attitude_hz),
            rover.MSG_ID_VFR_HUD: _interval(c.rates.vfr_hud_hz),
        }
        self._default_intervals = dict(self._intervals)
        self._next_due = {msg_id: 0.0 for msg_id in self._intervals}

    # ------------------------------------------------------------------ state

    @property
    def max_speed(self) -> float:
        """Top speed of the vessel [m/s]: the speed map at the top of the voltage range."""
        return float(self.config.params.max_speed)

    @property
    def position(self) -> tuple[float, float]:
        """True (noise-free) position (north, east) [m]."""
        return float(self._x[0, 0]), float(self._x[0, 1])

    @property
    def heading(self) -> float:
        """True heading [rad], wrapped to (-pi, pi]."""
        return float(self.model.outputs(self._x, self._u).heading[0])

    @property
    def speed(self) -> float:
        """Speed through the water along the bow under the applied voltage [m/s]; negative: astern."""
        return self._direction * float(self.model.outputs(self._x, self._u).speed[0])

    @property
    def guided_active(self) -> bool:
        """True while the vessel follows a guided target (armed, GUIDED, target not timed out)."""
        return self.armed and self.mode == RoverMode.GUIDED and self._target is not None

    # ------------------------------------------------------------------ input

    def handle(self, msg: Any, now: float) -> list[Any]:
        """Act on one decoded MAVLink message received at simulated time ``now`` [s].

        Messages for other systems, malformed values and unknown messages are
        ignored (a ground station's own heartbeat, ``BAD_DATA``, ...); nothing a
        peer sends can raise.

        Args:
            msg: a pymavlink message object.
            now: simulated time [s].

        Returns:
            Replies to send (``COMMAND_ACK``), possibly none.
        """
        try:
            kind = msg.get_type()
        except Exception:  # noqa: BLE001 - not a MAVLink message at all
            return []
        handler = self._HANDLERS.get(kind)
        if handler is None:
            return []
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.config.sysid):
            return []  # addressed to another vessel on a shared link
        try:
            return handler(self, msg, now)
        except (TypeError, ValueError, OverflowError, AttributeError, IndexError) as exc:
            # A message whose fields decode to values no handler expects: a
            # real autopilot drops it too, and the sim must stay up.
            self._event(now, f"ignored malformed {kind}: {exc}")
            return []

    def _on_command_long(self, msg: Any, now: float) -> list[Any]:
        cmd = int(msg.command)
        if cmd == rover.MAV_CMD_COMPONENT_ARM_DISARM:
            result = self._arm_disarm(msg.param1, now)
        elif cmd == rover.MAV_CMD_DO_SET_MODE:
            if not _is_finite(msg.param1) or not int(msg.param1) & rover.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                result = rover.MAV_RESULT_UNSUPPORTED  # only custom (ArduPilot) modes exist
            else:
                result = self._set_mode(msg.param2, now)
        elif cmd == rover.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(msg.param1, msg.param2, now)
        elif cmd == rover.MAV_CMD_REQUEST_MESSAGE:
            # ArduPilot (GCS_MAVLINK::handle_command_request_message): ACCEPTED and
            # the message sent, or FAILED for a message it cannot send.
            key = int(msg.param1) if _is_finite(msg.param1) else -1
            if key not in self._intervals:
                return [self._ack(cmd, rover.MAV_RESULT_FAILED, msg)]
            return [self._ack(cmd, rover.MAV_RESULT_ACCEPTED, msg), *self._telemetry([key], now)]
        else:
            result = rover.MAV_RESULT_UNSUPPORTED
        return [self._ack(cmd, result, msg)]

    def _on_set_mode(self, msg: Any, now: float) -> list[Any]:
        if not int(msg.base_mode) & rover.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            result = rover.MAV_RESULT_UNSUPPORTED
        else:
            result = self._set_mode(msg.custom_mode, now)
        # ArduPilot acknowledges SET_MODE with the message id as the command.
        return [self._ack(rover.MSG_ID_SET_MODE, result, msg)]

    def _on_position_target(self, msg: Any, now: float) -> list[Any]:
        """Rover's ``handle_set_position_target_local_ned``, case by case."""
        name = "SET_POSITION_TARGET_LOCAL_NED"
        mask = int(msg.type_mask)
        frame = int(msg.coordinate_frame)
        body = frame in (rover.MAV_FRAME_BODY_NED, rover.MAV_FRAME_BODY_OFFSET_NED)
        if frame not in (rover.MAV_FRAME_LOCAL_NED, rover.MAV_FRAME_LOCAL_OFFSET_NED) and not body:
            return self._reject(now, name, f"unsupported coordinate frame {frame}")
        # As Rover reads them: any x/y bit of a vector set means the vector is ignored.
        pos_ignore = bool(mask & rover.ROVER_POS_IGNORE_BITS)
        vel_ignore = bool(mask & rover.ROVER_VEL_IGNORE_BITS)
        acc_ignore = bool(mask & rover.ROVER_ACC_IGNORE_BITS)
        yaw_ignore = bool(mask & rover.POSITION_TARGET_TYPEMASK_YAW_IGNORE)
        rate_ignore = bool(mask & rover.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
        if not acc_ignore:
            # Rover answers "Ignoring SET_POSITION_TARGET_LOCAL_NED; set ACC_IGNORE in mask".
            return self._reject(now, name, f"type_mask {mask:#06x}: acceleration not ignored "
                                           "(Rover drops it: set ACC_IGNORE)")
        if not pos_ignore:
            # Valid Rover input (a waypoint), but no waypoint navigation is simulated.
            return self._reject(now, name, f"type_mask {mask:#06x}: position targets are not simulated")
        vx, vy, yaw, yaw_rate = float(msg.vx), float(msg.vy), float(msg.yaw), float(msg.yaw_rate)
        used = [v for v, ignored in ((vx, vel_ignore), (vy, vel_ignore), (yaw, yaw_ignore),
                                     (yaw_rate, rate_ignore)) if not ignored]
        if not all(_is_finite(v) for v in used):
            return self._reject(now, name, "non-finite velocity, yaw or yaw rate")
        turn = self.heading if body else 0.0  # body frames are relative to the bow
        heading = speed = rate = None
        if not vel_ignore:
            speed = math.hypot(vx, vy)  # Rover's constrain to its top speed is _accept's clamp
            # Rover takes the velocity's direction even for |v| = 0: atan2(0, 0) is north.
            heading = math.atan2(vy, vx) + turn
        if not yaw_ignore:
            heading = yaw + turn
        if not rate_ignore:
            rate = yaw_rate
        if not vel_ignore and (not yaw_ignore or not rate_ignore) and vx <= -rover.FLT_EPSILON:
            # Rover's speed_dir = -1: with a yaw or yaw rate, vx < 0 means astern, whatever
            # the frame (its source says so); the bow goes to the yaw, the boat astern.
            speed = -math.hypot(vx, vy)
        if vel_ignore:
            speed = 0.0
        if not yaw_ignore and not rate_ignore:
            # Rover's if-chain has no case for both: it sets no target.
            return self._reject(now, name, f"type_mask {mask:#06x}: yaw and yaw rate both given "
                                           "(Rover ignores it)")
        if yaw_ignore and rate_ignore and vel_ignore:
            return self._reject(now, name, f"type_mask {mask:#06x}: nothing to act on")
        if rate is not None:
            return self._accept(now, name, heading=None, speed=speed, thrust=None, rate=rate)
        return self._accept(now, name, heading=heading, speed=speed, thrust=None)

    def _on_attitude_target(self, msg: Any, now: float) -> list[Any]:
        """Rover's ``handle_set_attitude_target``: thrust always, then the quaternion or the yaw rate."""
        name = "SET_ATTITUDE_TARGET"
        mask = int(msg.type_mask)
        if mask & rover.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE:
            return self._reject(now, name, "thrust ignored by the type_mask (Rover needs it)")
        thrust = float(msg.thrust)
        if not _is_finite(thrust):
            return self._reject(now, name, "non-finite thrust")
        if not mask & rover.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE:
            # Rover uses the body yaw rate whenever it is not ignored (the quaternion is not read).
            rate = float(msg.body_yaw_rate)
            if not _is_finite(rate):
                return self._reject(now, name, "non-finite body yaw rate")
            return self._accept(now, name, heading=None, speed=None, thrust=thrust, rate=rate)
        # Rover reads the quaternion whenever the yaw rate is ignored, whatever
        # ATTITUDE_IGNORE says.
        q = [float(v) for v in msg.q]
        if len(q) != 4 or not all(_is_finite(v) for v in q):
            return self._reject(now, name, "non-finite quaternion")
        w, x, y, z = q
        if w * w + x * x + y * y + z * z < 1e-12:
            return self._reject(now, name, "zero quaternion")
        # Yaw of the quaternion (NED, ZYX Euler angles), written so that it
        # needs no normalisation: both arguments scale with |q|^2.
        heading = math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)
        return self._accept(now, name, heading=heading, speed=None, thrust=thrust)

    _HANDLERS: dict[str, Callable[[VesselSim, Any, float], list[Any]]] = {
        "COMMAND_LONG": _on_command_long,
        "SET_MODE": _on_set_mode,
        "SET_POSITION_TARGET_LOCAL_NED": _on_position_target,
        "SET_ATTITUDE_TARGET": _on_attitude_target,
    }

    def _arm_disarm(self, param1: float, now: float) -> int:
        if not _is_finite(param1):
            return rover.MAV_RESULT_UNSUPPORTED
        if param1 == 1.0:
            if not self.armed:
                self.armed = True
                self._enter_stop(now, "armed")
            return rover.MAV_RESULT_ACCEPTED
        if param1 == 0.0:
            if self.armed:
                self.armed = False
                self._target = None
                self._event(now, "disarmed")
            return rover.MAV_RESULT_ACCEPTED
        return rover.MAV_RESULT_UNSUPPORTED

    def _set_mode(self, custom_mode: float, now: float) -> int:
        if not _is_finite(custom_mode):
            return rover.MAV_RESULT_DENIED
        number = int(custom_mode)
        try:
            mode = RoverMode(number)
        except ValueError:
            return rover.MAV_RESULT_DENIED  # no such mode on a Rover
        if mode not in rover.SUPPORTED_MODES:
            self._event(now, f"mode {mode.name} refused: not simulated")
            return rover.MAV_RESULT_UNSUPPORTED
        if mode != self.mode:
            self.mode = mode
            # Entering GUIDED, Rover stops until it gets its first target.
            self._enter_stop(now, f"mode {mode.name}")
        return rover.MAV_RESULT_ACCEPTED

    def _set_interval(self, msg_id: float, interval_us: float, now: float) -> int:
        if not (_is_finite(msg_id) and _is_finite(interval_us)):
            return rover.MAV_RESULT_DENIED
        key = int(msg_id)
        if key not in self._intervals:
            return rover.MAV_RESULT_UNSUPPORTED
        if interval_us < 0:
            self._intervals[key] = None
        elif interval_us == 0:
            self._intervals[key] = self._default_intervals[key]
        else:
            self._intervals[key] = interval_us * 1e-6
        self._next_due[key] = now
        self._event(now, f"message {key} interval {self._intervals[key]} s")
        return rover.MAV_RESULT_ACCEPTED

    def _reject(self, now: float, name: str, reason: str) -> list[Any]:
        self._record_command(CommandRecord(t=now, message=name, accepted=False, reason=reason))
        return []

    def _accept(self, now: float, name: str, *, heading: float | None, speed: float | None,
                thrust: float | None, rate: float | None = None) -> list[Any]:
        """Apply a decoded target, unless the vessel is not armed in GUIDED.

        ``heading`` [rad] (``None``: the current one, or the turn under way),
        ``speed`` [m/s] signed (negative astern) or ``thrust`` [-1, 1], and a
        turn ``rate`` [rad/s] (``None``: a heading target).
        """
        record = CommandRecord(t=now, message=name, accepted=False, heading_requested=heading,
                               speed_requested=speed, thrust_requested=thrust,
                               turn_rate_requested=rate)
        if self.mode != RoverMode.GUIDED:
            reason = f"not in GUIDED (mode {self.mode.name})"
        elif not self.armed:
            reason = "disarmed"
        else:
            reason = ""
        if reason:
            # Rover takes guided targets in GUIDED only and moves only when armed.
            self._record_command(dataclasses.replace(record, reason=reason))
            return []
        p = self.config.params
        if thrust is not None:
            # |thrust| spans the voltage range; negative thrust is astern, as Rover's
            # thrust x cruise speed is.
            share = min(abs(thrust), 1.0)
            voltage = p.voltage_min + share * (p.voltage_max - p.voltage_min)
            speed_ref = math.copysign(float(speed_map(p, voltage)), thrust)
        else:
            speed_ref = float(speed if speed is not None else 0.0)
        speed_ref = min(max(speed_ref, -self.max_speed), self.max_speed)
        if heading is not None:
            heading_ref = float(_wrap(heading))
        elif rate is not None and self._target is not None and self._target[2] is not None:
            heading_ref = self._target[0]  # the turn goes on: Rover's rate loop keeps its state
        else:
            heading_ref = self.heading
        self._target = (heading_ref, speed_ref, rate)
        self._target_time = now
        self._record_command(dataclasses.replace(record, accepted=True, heading_applied=heading_ref,
                                                 speed_applied=speed_ref))
        return []

    def _ack(self, command: int, result: int, msg: Any) -> Any:
        return mavlink.MAVLink_command_ack_message(
            command=command, result=result, progress=0, result_param2=0,
            target_system=_byte(msg.get_srcSystem()), target_component=_byte(msg.get_srcComponent()))

    # ------------------------------------------------------------------ dynamics

    def advance_to(self, now: float) -> None:
        """Run control cycles until the vessel's time reaches ``now`` [s] (to within one step)."""
        while self.t + self.config.dt <= now + _EPS:
            self.step()

    def step(self) -> None:
        """One control cycle of ``config.dt``: guided timeout, autopilot, saturation, RK4."""
        c, dt = self.config, self.config.dt
        if self._target is not None and self.t - self._target_time > c.guided_timeout_s + _EPS:
            self._enter_stop(self.t, f"guided timeout: no target for {c.guided_timeout_s:g} s")
        heading_ref: float | None
        speed_ref: float | None
        if self.armed and self.mode == RoverMode.GUIDED:
            heading_ref, speed_ref, rate = self._target or (self._hold_heading, 0.0, None)
            if rate is not None:
                # A turn-rate target: the heading reference turns at that rate (the
                # autopilot has a heading loop, no rate loop).
                heading_ref = _wrap(heading_ref + rate * dt)
                self._target = (heading_ref, speed_ref, rate)
            self._direction = -1.0 if speed_ref < 0.0 else 1.0
            # The propeller's sense is the direction; the loops see magnitudes, as Rover's
            # steering does once AP_MotorsUGV has reversed the rudder for going astern.
            measured = self.model.outputs(self._x, self._u)
            rudder, voltage, self._ap_state = autopilot_step(
                self.autopilot, [heading_ref], [abs(speed_ref)], measured, self._ap_state, dt)
            command = np.column_stack([rudder, voltage])
        else:
            # Disarmed, or MANUAL / HOLD with no RC transmitter: rudder
            # amidships and the propeller stopped, and the autopilot forgets.
            heading_ref = speed_ref = None
            self._ap_state = AutopilotState()
            self._direction = 1.0
            command = np.zeros((1, 2))
        self._u = self.model.saturate(command, self._u, dt)
        self._x = rk4_step(self._derivative, self.t, self._x, self._u, dt)
        self._steps += 1
        t_start, self.t = self.t, self._steps * dt
        out = self.model.outputs(self._x, self._u)
        record = ActuatorRecord(
            t=t_start, mode=self.mode.name, armed=self.armed, heading_ref=heading_ref,
            speed_ref=speed_ref, rudder=float(self._u[0, 0]), voltage=float(self._u[0, 1]),
            north=float(out.position[0, 0]), east=float(out.position[0, 1]),
            heading=float(out.heading[0]), speed=self._direction * float(out.speed[0]))
        self.actuators.append(record)
        self._emit("actuator", dataclasses.asdict(record))

    def _derivative(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Eq. 6 with the propeller's sense: astern, the vessel moves along -bow."""
        dx = self.model.derivative(t, x, u)
        if self._direction < 0.0:
            dx[:, :2] *= -1.0
        return dx

    def _enter_stop(self, now: float, why: str) -> None:
        """Drop the guided target and hold the current heading at zero speed."""
        self._target = None
        self._target_time = -math.inf
        self._hold_heading = self.heading
        self._event(now, why)

    # ------------------------------------------------------------------ output

    def next_event(self) -> float:
        """Simulated time [s] of the next control cycle or telemetry message, whichever is first."""
        due = [self._next_due[k] for k, v in self._intervals.items() if v is not None]
        return min([self.t + self.config.dt, *due])

    def outgoing(self, now: float) -> list[Any]:
        """Telemetry due at simulated time ``now`` [s], as pymavlink message objects.

        Each message is sent at most once per call, so a late call does not
        produce a burst; its schedule then restarts from ``now``.
        """
        due = []
        for key, interval in self._intervals.items():
            if interval is None or self._next_due[key] > now + _EPS:
                continue
            due.append(key)
            nxt = self._next_due[key] + interval
            self._next_due[key] = nxt if nxt > now else now + interval
        return self._telemetry(due, now)

    def _telemetry(self, due: list[int], now: float) -> list[Any]:
        """The messages of ids ``due`` describing the vessel at ``now`` [s]."""
        if not due:
            return []
        out = self.model.outputs(self._x, self._u)
        heading = float(out.heading[0])
        speed = self._direction * float(out.speed[0])  # along the bow: negative astern
        yaw_rate = float(out.yaw_rate[0])
        v_north, v_east = speed * math.cos(heading), speed * math.sin(heading)
        north, east = float(out.position[0, 0]), float(out.position[0, 1])
        if self._noise is not None and (rover.MSG_ID_GLOBAL_POSITION_INT in due
                                        or rover.MSG_ID_LOCAL_POSITION_NED in due):
            dn, de = self._noise()  # one fix, reported alike by both position messages
            north, east = north + dn, east + de
        boot_ms = int(round(now * 1000.0)) & 0xFFFFFFFF
        origin = self.config.origin
        heading_deg = math.degrees(heading) % 360.0
        messages: list[Any] = []
        for key in due:
            if key == rover.MSG_ID_HEARTBEAT:
                messages.append(self.heartbeat())
            elif key == rover.MSG_ID_GLOBAL_POSITION_INT:
                lat, lon = origin.to_geodetic(north, east)
                messages.append(mavlink.MAVLink_global_position_int_message(
                    time_boot_ms=boot_ms, lat=int(round(lat * 1e7)), lon=int(round(lon * 1e7)),
                    alt=int(round(origin.alt_m * 1000.0)), relative_alt=0,
                    vx=int(round(v_north * 100.0)), vy=int(round(v_east * 100.0)), vz=0,
                    hdg=int(round(heading_deg * 100.0)) % 36000))
            elif key == rover.MSG_ID_LOCAL_POSITION_NED:
                messages.append(mavlink.MAVLink_local_position_ned_message(
                    time_boot_ms=boot_ms, x=north, y=east, z=0.0, vx=v_north, vy=v_east, vz=0.0))
            elif key == rover.MSG_ID_ATTITUDE:
                messages.append(mavlink.MAVLink_attitude_message(
                    time_boot_ms=boot_ms, roll=0.0, pitch=0.0, yaw=heading,
                    rollspeed=0.0, pitchspeed=0.0, yawspeed=yaw_rate))
            elif key == rover.MSG_ID_VFR_HUD:
                p = self.config.params
                throttle = 100.0 * float(self._u[0, 1]) / float(p.voltage_max)
                messages.append(mavlink.MAVLink_vfr_hud_message(
                    airspeed=abs(speed), groundspeed=abs(speed), heading=int(round(heading_deg)) % 360,
                    throttle=int(round(throttle)), alt=origin.alt_m, climb=0.0))
        return messages

    def heartbeat(self) -> Any:
        """The vessel's HEARTBEAT now: a surface boat on ArduPilot, its mode and arming state."""
        base = rover.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | rover.MAV_MODE_FLAG_STABILIZE_ENABLED
        # As ArduPilot Rover's GCS_MAVLINK_Rover::base_mode() sets the flags.
        if self.mode == RoverMode.MANUAL:
            base |= rover.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode == RoverMode.GUIDED:
            base |= rover.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= rover.MAV_MODE_FLAG_SAFETY_ARMED
        return mavlink.MAVLink_heartbeat_message(
            type=rover.MAV_TYPE_SURFACE_BOAT, autopilot=rover.MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode=base, custom_mode=int(self.mode),
            system_status=rover.MAV_STATE_ACTIVE if self.armed else rover.MAV_STATE_STANDBY,
            mavlink_version=3)

    # ------------------------------------------------------------------ records

    def _record_command(self, record: CommandRecord) -> None:
        self.commands.append(record)
        self._emit("command", dataclasses.asdict(record))

    def _event(self, now: float, text: str) -> None:
        self.events.append((now, text))
        self._emit("event", {"t": now, "text": text})

    def _emit(self, kind: str, fields: dict[str, Any]) -> None:
        if self._sink is not None:
            self._sink(kind, fields)


def serve(sim: VesselSim, connection: Any, faults: FaultInjector, *,
          should_stop: Callable[[], bool], speedup: float = 1.0,
          clock: Callable[[], float] | None = None) -> None:
    """Run ``sim`` behind ``connection`` until ``should_stop()`` is true.

    Simulated time runs at ``speedup`` times the wall clock from the call.
    A ``clock`` record (``t`` 0, ``wall_clock`` the clock's reading at the
    call, ``speedup``) goes to the vessel's sink first, so that the logs of
    several simulators can be put on one time line (``time.monotonic`` is
    the machine's, shared by its processes). Each pass: advance the vessel
    to the current time, read every pending packet (each may be lost), act
    on it and queue the replies, queue the telemetry due, send what the
    latency lets through, then wait for the next packet or event (at most
    50 ms of wall-clock time, so a stop request is seen promptly).

    Args:
        sim: the vessel.
        connection: a pymavlink ``mavfile`` (e.g. from ``mavutil.mavlink_connection``)
            whose source system and component are the vessel's.
        faults: the link's faults.
        should_stop: polled every pass.
        speedup: simulated seconds per wall-clock second (> 0).
        clock: wall clock [s] (``time.monotonic`` by default).
    """
    if not (math.isfinite(speedup) and speedup > 0):
        raise ValueError(f"speedup: expected a finite value > 0, got {speedup}")
    clock = clock or time.monotonic
    start = clock()
    sim._emit("clock", {"t": 0.0, "wall_clock": start, "speedup": speedup})
    while not should_stop():
        now = (clock() - start) * speedup
        sim.advance_to(now)
        for msg in _receive(connection, faults, now):
            for reply in sim.handle(msg, now):
                faults.submit(_pack(connection, reply), now)
        for msg in sim.outgoing(now):
            faults.submit(_pack(connection, msg), now)
        for packet in faults.due(now):
            try:
                connection.write(packet)
            except OSError:
                pass  # no peer yet, or the peer went away: the link simply loses it
        wake = min(sim.next_event(), faults.next_due() or math.inf)
        wait = min(max((wake - now) / speedup, 0.0), 0.05)
        try:
            connection.select(wait)
        except (OSError, ValueError):
            time.sleep(wait)


def _receive(connection: Any, faults: FaultInjector, now: float) -> Iterable[Any]:
    """Every message pending on ``connection`` that the faults let through."""
    for _ in range(1000):  # bounded, so a flood cannot starve the vessel's clock
        try:
            msg = connection.recv_msg()
        except Exception:  # noqa: BLE001 - pymavlink raises assorted errors on garbage
            continue
        if msg is None:
            return
        if msg.get_type() == "BAD_DATA":
            continue
        if faults.accept_incoming(now):
            yield msg


def _pack(connection: Any, msg: Any) -> bytes:
    """Encode ``msg`` with the connection's system id and next sequence number.

    The sequence number advances whether or not the packet survives the
    faults, so a lossy link shows up as gaps, as on a real radio.
    """
    mav = connection.mav
    buf = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    mav.total_packets_sent += 1
    mav.total_bytes_sent += len(buf)
    return bytes(buf)


def _interval(rate_hz: float) -> float | None:
    return 1.0 / rate_hz if rate_hz > 0 else None


def _wrap(angle: float) -> float:
    a = (angle + math.pi) % (2.0 * math.pi) - math.pi
    return math.pi if a == -math.pi else a


def _is_finite(value: Any) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def _byte(value: Any) -> int:
    try:
        return int(value) & 0xFF
    except (TypeError, ValueError):
        return 0
