"""The network loop of ``musv live``.

It runs a scenario's guidance on boats that speak MAVLink as ArduPilot Rover
does. The guidance, the telemetry table, staleness and command clamping are in
:mod:`musv.bridges.mavlink.live` (:class:`~musv.bridges.mavlink.live.Bridge`);
this module is the loop around it (:func:`run_session`): the links, the
heartbeats, arming and mode requests, the stop on exit and the session log,
rewritten as the session goes (:func:`musv.output.run_folder.save_log`). The
command line is :mod:`musv.cli.live`. pymavlink is imported inside
:func:`run_session`.
"""

from __future__ import annotations

import contextlib
import math
import select
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from musv.exceptions import MusvError

#: The system id the bridge speaks as: 255, a ground station's, as MAVProxy and QGC use.
GCS_SYSID = 255
#: MAV_COMP_ID_MISSIONPLANNER: a ground station's component id.
GCS_COMPID = 190
#: How often the bridge sends its heartbeat and repeats arming / mode requests [s of session time].
HEARTBEAT_PERIOD_S = 1.0
#: A udpin link stops answering an address silent for this long [s, wall clock].
UDP_PEER_TIMEOUT_S = 5.0
#: Stops sent to each vessel in each round of the exit, back to back before the
#: round's MAV_CMD_REQUEST_MESSAGE: on a lossy radio one of them is likely to arrive
#: with the request whose acknowledgement confirms them.
STOP_REPEATS = 2


class LiveCliError(MusvError, ValueError):
    """An option of ``musv live`` is wrong, or a vessel cannot be reached."""


@dataclass
class _Link:
    """One open MAVLink connection and the vessels on it."""

    address: str
    connection: Any
    vessels: list[int] = field(default_factory=list)
    #: UDP: each datagram is parsed on its own (see :meth:`_Session._read`).
    datagrams: bool = False
    #: The parser's expected length when empty, to reset it between datagrams.
    expected0: int = 0


def _open_links(mavutil: Any, addresses: list[str], names: list[str]) -> list[_Link]:
    """One connection per distinct address (vessels on one address share it, told apart by system id)."""
    links: dict[str, _Link] = {}
    for i, address in enumerate(addresses):
        if address not in links:
            try:
                # udp_timeout: a udpin link sends to every address it has heard
                # from; one silent for this long (a stray sender) is dropped.
                conn = mavutil.mavlink_connection(
                    address, source_system=GCS_SYSID, source_component=GCS_COMPID,
                    dialect="ardupilotmega", robust_parsing=True, autoreconnect=True,
                    udp_timeout=UDP_PEER_TIMEOUT_S)
            except Exception as exc:  # noqa: BLE001 - pymavlink raises whatever the transport raises
                for link in links.values():
                    link.connection.close()
                raise LiveCliError(f"live: --connect #{i + 1} ({names[i]}): cannot open {address}: "
                                   f"{exc}") from None
            scheme = address.split(":", 1)[0]
            links[address] = _Link(address=address, connection=conn,
                                   datagrams=scheme in ("udpin", "udp", "udpout", "udpbcast"),
                                   expected0=conn.mav.expected_length)
        links[address].vessels.append(i)
    return list(links.values())


def _recv_from(conn: Any) -> tuple[bytes, Any]:
    """One datagram of a pymavlink UDP link and its sender's address (``None`` if unknown).

    pymavlink's ``mavudp.recv`` reads the datagram with ``recvfrom`` but keeps
    the sender only in its list of peers; this reads it the same way and does
    the same bookkeeping (a udpin link answers every peer it has heard from),
    so that :meth:`Bridge.handle` can tell two senders of one system id apart.
    Any other connection: its ``recv()``, sender unknown.
    """
    import errno

    port = getattr(conn, "port", None)
    if not hasattr(port, "recvfrom") or not hasattr(conn, "udp_server"):
        return conn.recv(), None
    from pymavlink import mavutil

    try:
        data, address = port.recvfrom(mavutil.UDP_MAX_PACKET_LEN)
    except OSError as exc:
        if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
            return b"", None
        raise
    if conn.udp_server:
        conn.clients.add(address)
        conn.clients_last_alive[address] = time.time()
    elif getattr(conn, "broadcast", False):
        conn.last_address = address
    return data, address


@dataclass(frozen=True)
class SessionOutcome:
    """How a session ended.

    Attributes:
        log: the session log as written (``None`` when the guidance never started).
        interrupted: stopped by Ctrl-C or SIGTERM.
        arrived: every vessel in the formation arrived.
        packets_sent: MAVLink packets sent to the vessels.
        messages_ignored: messages received and ignored, on every link.
    """

    log: Any
    interrupted: bool
    arrived: bool
    packets_sent: int
    messages_ignored: int


def run_session(scenario: Any, config: Any, *, speedup: float, max_time: float, out: Path,
                arm: bool, guided: bool, save_every: float) -> SessionOutcome:
    """Run one live session until every vessel has arrived, ``max_time``, Ctrl-C or SIGTERM.

    Args:
        scenario: the mission.
        config: the settings, a :class:`~musv.scenario.schema.LiveSpec` (the
            scenario's ``[live]`` table with the command line's changes):
            ``connections`` one address per vessel, ``sysids``, ``wait``, the rate ...
        speedup: session seconds per wall-clock second.
        max_time: end the session after this long [s of session time].
        out: the session's folder: ``log.npz``, ``log.csv`` (rewritten every
            ``save_every`` wall-clock seconds and at the end) and ``events.log``.
        arm: ask each vessel to arm at the start.
        guided: ask for GUIDED at the start and HOLD on exit.
        save_every: [s, wall clock].

    Raises:
        LiveCliError: a link cannot be opened, or the fleet is not ready after ``config.wait``.
    """
    from pymavlink import mavutil

    from musv.bridges.mavlink.live import Bridge
    from musv.bridges.mavlink.warm_up import warm_up

    bridge = Bridge(scenario, config)
    bridge.acks_for = GCS_SYSID
    # Everything the session runs is compiled before any link opens, so before any
    # boat is armed or put in GUIDED (musv.bridges.mavlink.warm_up).
    warm_up(scenario, config)
    names = [v.name for v in scenario.vessels]
    links = _open_links(mavutil, list(config.connections), names)
    station = None
    if config.ground_station:
        from musv.bridges.mavlink.ground_station import GroundStation, GroundStationError

        try:
            station = GroundStation(config.ground_station, sysids=[t.sysid for t in bridge.telemetry])
        except GroundStationError as exc:
            for link in links:
                link.connection.close()
            raise LiveCliError(f"live: --ground-station: {exc}") from None
    ais = None
    if config.ais_port is not None:
        from musv.bridges.ais import AisPicture, AisUdp
        from musv.bridges.mavlink.live import origin_of

        origin = origin_of(config)
        assert origin is not None  # check_live: an AIS port needs the origin
        try:
            ais = AisUdp(AisPicture(origin, max_age_s=config.ais_max_age), port=config.ais_port)
        except OSError as exc:
            for link in links:
                link.connection.close()
            if station is not None:
                station.close()
            raise LiveCliError(f"live: --ais-port {config.ais_port}: cannot listen for AIS: {exc}") from None
    out.mkdir(parents=True, exist_ok=True)
    session = _Session(bridge, links, speedup=speedup, wait=config.wait, max_time=max_time, out=out,
                       arm=arm, guided=guided, save_every=save_every,
                       events=(out / "events.log").open("w", buffering=1), station=station, ais=ais)
    stop = {"requested": False}

    def request_stop(signum: int, frame: object) -> None:
        stop["requested"] = True

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    session.say(f"musv live: {scenario.name} ({scenario.guidance.method.upper()}), "
                f"{scenario.n_vessels} vessels on {len(links)} link(s), {config.command} commands at "
                f"{config.rate_hz:g} Hz, positions from {config.position}, speedup {speedup:g}; "
                f"arm {'yes' if arm else 'no'}, set GUIDED {'yes' if guided else 'no'}")
    log = None
    try:
        session.run(lambda: stop["requested"])
    finally:
        session.stop_all()
        for s, handler in previous.items():
            signal.signal(s, handler)
        log = session.finish(interrupted=stop["requested"])
        for link in links:
            with contextlib.suppress(Exception):
                link.connection.close()
        if station is not None:
            station.close()
        if ais is not None:
            ais.close()
    return SessionOutcome(log=log, interrupted=stop["requested"], arrived=bridge.done,
                          packets_sent=session.sent, messages_ignored=sum(bridge.ignored.values()))


class _Session:
    """The network loop: read every link, tick the bridge at its rate, send, log."""

    def __init__(self, bridge: Any, links: list[_Link], *, speedup: float, wait: float,
                 max_time: float, out: Path, arm: bool, guided: bool, save_every: float,
                 events: Any, station: Any = None, ais: Any = None) -> None:
        self.bridge = bridge
        self.links = links
        self.speedup = speedup
        self.wait = wait
        self.max_time = max_time
        self.out = out
        self.arm = arm
        self.guided = guided
        self.save_every = save_every
        self.events = events
        self.link_of = {i: link for link in links for i in link.vessels}
        self.dialect = links[0].connection.mav.__class__.__module__
        self.dialect = sys.modules[self.dialect]
        self.t0 = time.monotonic()
        self.sent = 0
        self.reached_time_limit = False
        self._saver: threading.Thread | None = None
        #: The ground station (a GroundStation, or None): every vessel's messages, and the status.
        self.station = station
        #: The AIS receiver (an AisUdp, or None): the ships each tick hands the bridge.
        self.ais = ais
        self.ais_sentences = 0
        self._schedule: Any = None
        if station is not None:
            from musv.bridges.mavlink.ground_station import StatusSchedule

            self._schedule = StatusSchedule()

    def now(self) -> float:
        """Session time [s]: the wall clock since the start, times the speed-up."""
        return (time.monotonic() - self.t0) * self.speedup

    def say(self, text: str, t: float | None = None) -> None:
        stamp = "" if t is None or not math.isfinite(t) else f"[{t:8.1f} s] "
        line = f"{stamp}{text}"
        print(line, flush=True)
        self.events.write(line + "\n")

    def _flush_events(self) -> None:
        start = self.bridge.started_at or 0.0
        for t, text in self.bridge.events:
            self.say(f"musv live: {text}", t - start if math.isfinite(t) else None)
        self.bridge.events.clear()

    # ------------------------------------------------------------ I/O

    def _read(self, now: float) -> None:
        if self.ais is not None:
            self.ais_sentences += self.ais.poll(now)
        for link in self.links:
            if link.datagrams:
                self._read_datagrams(link, now)
                continue
            allowed = tuple(link.vessels)
            for _ in range(2000):  # bounded, so a flood cannot starve the guidance
                try:
                    msg = link.connection.recv_msg()
                except Exception:  # noqa: BLE001 - pymavlink raises assorted errors on garbage
                    self.bridge.handle(None, now, allowed)
                    continue
                if msg is None:
                    break
                if self.bridge.handle(msg, now, allowed) and self.station is not None:
                    self.station.forward(msg)

    def _read_datagrams(self, link: _Link, now: float) -> None:
        """Every pending datagram of a UDP link, each parsed on its own.

        A datagram carries whole MAVLink messages, so bytes left over at its
        end are garbage, not the start of the next one: the parser is reset
        between datagrams, and a stray packet claiming a long frame cannot
        swallow the vessel's next ones (pymavlink's stream parser would wait
        for the claimed length across datagrams).
        """
        conn, mav = link.connection, link.connection.mav
        allowed = tuple(link.vessels)
        for _ in range(500):  # bounded, so a flood cannot starve the guidance
            try:
                data, source = _recv_from(conn)
            except OSError:
                return
            if not data:
                return
            try:
                messages = mav.parse_buffer(bytearray(data)) or []
            except Exception:  # noqa: BLE001 - pymavlink raises assorted errors on garbage
                messages = [None]
            mav.buf = bytearray()
            mav.buf_index = 0
            mav.expected_length = link.expected0
            mav.have_prefix_error = False
            # The datagram's sender: on a udpin link every peer's messages come in
            # here, and a vessel's are taken from one of them (Bridge.handle).
            for msg in messages:
                if self.bridge.handle(msg, now, allowed, source) and self.station is not None:
                    self.station.forward(msg)

    def _status(self, phase: str) -> None:
        """The ground station's share of this pass of the loop: its messages read, the status sent.

        What it sends is read and dropped (the bridge commands the boats);
        :class:`~musv.bridges.mavlink.ground_station.StatusSchedule` decides
        which status lines go out (on change, and a summary every few seconds).
        """
        if self.station is None:
            return
        from musv.bridges.mavlink.ground_station import VesselStatus, mode_name

        self.station.poll()
        levels = self.bridge.active_levels()
        vessels = [VesselStatus(name=tel.name, sysid=tel.sysid, mode=mode_name(tel.mode), armed=tel.armed,
                                lost=tel.lost, behaviours=levels[i])
                   for i, tel in enumerate(self.bridge.telemetry)]
        self.station.send_lines(self._schedule.update(self.now(), vessels, phase))

    def _send(self, vessel: int, msg: Any) -> None:
        link = self.link_of[vessel]
        try:
            link.connection.mav.send(msg)
            self.sent += 1
        except Exception:  # noqa: BLE001 - no peer yet, or it went away: the radio lost it
            pass

    def _command_message(self, cmd: Any, now: float) -> Any:
        from musv.bridges.mavlink.live import command_message

        tel = self.bridge.telemetry[cmd.vessel]
        return command_message(self.dialect, cmd, self.bridge.config.command, tel.sysid, tel.compid,
                               int(now * 1000.0))

    def _send_commands(self, commands: list[Any], now: float) -> None:
        for cmd in commands:
            self._send(cmd.vessel, self._command_message(cmd, now))
        self.bridge.commands_sent += len(commands)

    def _heartbeat(self) -> None:
        from musv.bridges.mavlink import rover

        for link in self.links:
            with contextlib.suppress(Exception):
                # MAV_AUTOPILOT_INVALID (8): a ground station, not a vehicle.
                link.connection.mav.heartbeat_send(rover.MAV_TYPE_GCS, 8, 0, 0, rover.MAV_STATE_ACTIVE)

    def _command_long(self, vessel: int, command: int, *params: float) -> None:
        tel = self.bridge.telemetry[vessel]
        p = [*params, *[0.0] * (7 - len(params))]
        msg = self.link_of[vessel].connection.mav.command_long_encode(tel.sysid, tel.compid, command,
                                                                      0, *p)
        self._send(vessel, msg)

    def _request_control(self) -> None:
        """Ask for GUIDED and arming where the flags allow it and the vessel is not there yet."""
        from musv.bridges.mavlink import rover

        for i, tel in enumerate(self.bridge.telemetry):
            if tel.heartbeat_at is None:
                continue
            in_guided = tel.mode == rover.RoverMode.GUIDED
            if self.guided and not in_guided:
                self._command_long(i, rover.MAV_CMD_DO_SET_MODE, rover.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                   float(rover.RoverMode.GUIDED))
            elif self.arm and not tel.armed:
                self._command_long(i, rover.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    def _control_missing(self) -> list[str]:
        from musv.bridges.mavlink import rover

        out = []
        for tel in self.bridge.telemetry:
            if self.guided and tel.mode != rover.RoverMode.GUIDED:
                out.append(f"{tel.name}: not in GUIDED ({tel.mode_name})")
            if self.arm and not tel.armed:
                out.append(f"{tel.name}: not armed")
        return out

    def _select(self, timeout: float) -> None:
        fds = [self.ais.sock.fileno()] if self.ais is not None else []
        for link in self.links:
            fd = getattr(link.connection, "fd", None)
            if isinstance(fd, int) and fd >= 0:
                fds.append(fd)
        try:
            if fds:
                select.select(fds, [], [], max(timeout, 0.0))
            else:
                time.sleep(max(timeout, 0.0))
        except (OSError, ValueError):
            time.sleep(max(timeout, 0.0))

    # ------------------------------------------------------------ phases

    def run(self, should_stop: Any) -> None:
        """Wait for the fleet, then guide it until done, the time limit or ``should_stop()``."""
        from musv.bridges.mavlink import rover

        bridge = self.bridge
        deadline = time.monotonic() + self.wait
        next_beat = 0.0
        while not should_stop():
            now = self.now()
            self._read(now)
            self._flush_events()
            self._status("waiting")
            if now >= next_beat:
                self._heartbeat()
                self._request_control()
                next_beat = now + HEARTBEAT_PERIOD_S
            if bridge.duplicates():
                raise LiveCliError(f"live: cannot start: {'; '.join(bridge.duplicates())}")
            missing = bridge.missing() + self._control_missing()
            if not missing:
                break
            if time.monotonic() > deadline:
                raise LiveCliError(f"live: after waiting {self.wait:g} s: {'; '.join(missing)} "
                                   f"(links: {', '.join(link.address for link in self.links)})")
            self._select(min(0.05, max(next_beat - now, 0.0) / self.speedup))
        if should_stop():
            return
        for tel in bridge.telemetry:
            if tel.mode != rover.RoverMode.GUIDED or not tel.armed:
                self.say(f"musv live: warning: {tel.name} is {tel.mode_name}, "
                         f"{'armed' if tel.armed else 'disarmed'}: its commands take effect once it "
                         "is armed and in GUIDED (--arm / --guided ask for it)")
        start = self.now()
        bridge.start(start)
        self.say("musv live: guidance started; formation laid out from the reported positions", 0.0)
        period = bridge.period
        next_tick = start
        last_save = time.monotonic()
        while not should_stop():
            now = self.now()
            self._read(now)
            if now >= next_beat:
                self._heartbeat()
                next_beat = now + HEARTBEAT_PERIOD_S
            if now >= next_tick:
                ships = self.ais.picture.by_mmsi(now) if self.ais is not None else None
                self._send_commands(bridge.tick(now, ships), now)
                # Keep the rate in session time; after a stall, do not burst.
                next_tick = max(next_tick + period, now + 0.5 * period)
                if bridge.done:
                    self._flush_events()
                    self.say("musv live: every vessel in the formation has arrived", bridge.session_time)
                    break
                if bridge.session_time >= self.max_time:
                    self.reached_time_limit = True
                    self.say(f"musv live: time limit {self.max_time:g} s reached", bridge.session_time)
                    break
                if time.monotonic() - last_save >= self.save_every:
                    self._save_in_background()
                    last_save = time.monotonic()
            self._flush_events()
            self._status("guiding")
            wake = min(next_tick, next_beat)
            self._select(min(0.05, max(wake - self.now(), 0.0) / self.speedup))

    def stop_all(self) -> None:
        """Stop every vessel, and once it has confirmed its stop, HOLD it (with ``--guided``).

        Rover acknowledges no guided target, so a vessel not yet confirmed is
        sent its stop (:data:`STOP_REPEATS` times) and then a
        ``MAV_CMD_REQUEST_MESSAGE``, which it does acknowledge: a link delivers
        in order (a radio's serial stream, UDP between two hosts), so the
        acknowledgement means the stops before the request have arrived, and
        were taken if it was in GUIDED, since its HOLD has not been asked for
        yet. This repeats every guidance period. Each vessel then gets its HOLD
        request, repeated each period until acknowledged, without waiting for
        the others. Either phase gives up on a vessel after ``stale_after``
        (the silence after which the bridge takes a vessel for lost) and names
        it. No stop is sent after a vessel's HOLD: Rover would refuse it
        ("not in GUIDED").
        """
        from musv.bridges.mavlink import rover

        bridge = self.bridge
        period, bound = bridge.period, bridge.config.stale_after
        n = len(bridge.telemetry)
        t_log = bridge.session_time if bridge.started_at is not None else None
        heard = [i for i, tel in enumerate(bridge.telemetry) if tel.heartbeat_at is not None]
        silent = [i for i in range(n) if i not in heard]
        if silent:
            # Never heard from: one stop round and a HOLD request, nothing to wait for.
            self._stop_round(silent)
            if self.guided:
                self._request_hold(silent)
        # Per vessel: its phase, when the phase began, when to send again.
        phase = {i: "stop" for i in heard}
        began = {i: self.now() for i in heard}
        due = dict(began)
        failed: dict[str, list[int]] = {"stop": [], "hold": []}
        # Each vessel's mode as last heard when its stop phase ended: before its
        # HOLD was asked for, so HOLD there is not ours.
        mode_at_stop: dict[int, int | None] = {}
        acked = {"stop": rover.MAV_CMD_REQUEST_MESSAGE, "hold": rover.MAV_CMD_DO_SET_MODE}
        while phase:
            now = self.now()
            for i in sorted(phase):
                if now < due[i]:
                    continue
                if now - began[i] > bound:
                    failed[phase[i]].append(i)
                    if phase[i] == "stop":
                        mode_at_stop[i] = bridge.telemetry[i].mode
                    self._next_phase(phase, began, due, i, now, mode_at_stop)
                    continue
                (self._stop_round if phase[i] == "stop" else self._request_hold)([i])
                due[i] = now + period
            self._read(self.now())
            self._status("stopping")
            for i in sorted(phase):
                # An acknowledgement counts when it came after the phase's first request.
                if bridge.telemetry[i].acks.get(acked[phase[i]], (0, -math.inf))[1] >= began[i]:
                    if phase[i] == "stop":
                        mode_at_stop[i] = bridge.telemetry[i].mode
                    self._next_phase(phase, began, due, i, self.now(), mode_at_stop)
            if phase:
                wake = min(due.values())
                self._select(min(0.05, max(wake - self.now(), 0.0) / self.speedup))

        def names(vessels: list[int]) -> str:
            return ", ".join(bridge.telemetry[i].name for i in sorted(vessels))

        # Rover takes a stop only in GUIDED: one that arrived in another mode (the
        # operator took the boat over) was dropped, whatever its confirmation says.
        manual = [i for i in heard if mode_at_stop.get(i) != rover.RoverMode.GUIDED]
        self.say("musv live: stop sent to every vessel; " + (
            f"no confirmation from {names(failed['stop'])} within {bound:g} s" if failed["stop"]
            else "every vessel confirmed it") + (
            f"; not in GUIDED, so not taken: {names(manual)}" if manual else ""), t_log)
        if self.guided:
            held = [i for i in heard if i not in manual]
            refused = [i for i in held if i not in failed["hold"]
                       and bridge.telemetry[i].acks.get(rover.MAV_CMD_DO_SET_MODE, (0,))[0]
                       != rover.MAV_RESULT_ACCEPTED]
            self.say("musv live: HOLD requested" + (
                f"; not acknowledged by {names(failed['hold'])} within {bound:g} s" if failed["hold"]
                else " and acknowledged by every vessel in GUIDED") + (
                f"; refused by {names(refused)}" if refused else "") + (
                f"; left in the operator's mode: {names(manual)}" if manual else ""), t_log)

    def _next_phase(self, phase: dict[int, str], began: dict[int, float], due: dict[int, float],
                    i: int, now: float, mode_at_stop: dict[int, int | None]) -> None:
        """Vessel ``i`` is done with its phase: on to HOLD, or finished.

        HOLD only with ``--guided`` and for a vessel last heard in GUIDED: one
        in another mode was taken over by its operator, whose choice stands.
        """
        from musv.bridges.mavlink import rover

        if phase[i] == "stop" and self.guided and mode_at_stop.get(i) == rover.RoverMode.GUIDED:
            phase[i], began[i], due[i] = "hold", now, now
        else:
            del phase[i]

    def _stop_round(self, vessels: list[int]) -> None:
        """Stops to ``vessels``, then a request each acknowledges once they have arrived."""
        from musv.bridges.mavlink import rover

        stops = self.bridge.stop_commands()
        now = self.now()
        for _ in range(STOP_REPEATS):
            self._send_commands([stops[i] for i in vessels], now)
        for i in vessels:
            self._command_long(i, rover.MAV_CMD_REQUEST_MESSAGE, float(rover.MSG_ID_HEARTBEAT))

    def _request_hold(self, vessels: list[int]) -> None:
        from musv.bridges.mavlink import rover

        for i in vessels:
            self._command_long(i, rover.MAV_CMD_DO_SET_MODE, rover.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                               float(rover.RoverMode.HOLD))

    # ------------------------------------------------------------ the log

    def _save(self, log: Any) -> None:
        """Write ``log`` into the session's folder, each file replaced whole.

        So a reader (or a second Ctrl-C) never finds a half-written file.
        """
        from musv.output.run_folder import save_log

        save_log(log, self.out)

    def _save_in_background(self) -> None:
        if self._saver is not None and self._saver.is_alive():
            return
        # The log is taken as of now (cheap: StepRecord.snapshot) and built and
        # written on the thread, so the control loop never waits for either.
        build = self.bridge.session_log_later(interrupted=True, meta=self._meta())
        self._saver = threading.Thread(target=lambda: self._save(build()), daemon=True)
        self._saver.start()

    def _meta(self) -> dict[str, Any]:
        meta: dict[str, Any] = {
            "links": [{"address": link.address, "vessels": link.vessels} for link in self.links],
            "speedup": self.speedup, "packets_sent": self.sent}
        if self.station is not None:
            st = self.station.stats
            meta["ground_station"] = {"address": self.station.address, "forwarded": st.forwarded,
                                      "texts": st.texts, "received": st.received,
                                      "send_errors": st.send_errors}
        if self.ais is not None:
            meta["ais_receiver"] = {"address": list(self.ais.address), "sentences": self.ais_sentences,
                                    "ignored": self.ais.picture.ignored}
        return meta

    def finish(self, *, interrupted: bool) -> Any:
        """The final session log, written; ``None`` when the guidance never started."""
        self._flush_events()
        if self._saver is not None:
            self._saver.join()
        if self.bridge.n_steps == 0:
            self.events.close()
            return None
        log = self.bridge.session_log(interrupted=interrupted, meta=self._meta())
        self._save(log)
        self.events.close()
        return log
