"""The fleet on a ground station: every vessel's telemetry forwarded, the bridge's status as STATUSTEXT.

``musv live`` talks to each boat on its own link; a ground station (QGroundControl,
MAVProxy) on one more address sees the whole fleet when the bridge copies each
vessel's messages to it unchanged and tells it, in ``STATUSTEXT``, what the
bridge is doing: the session's phase, the vessels in GUIDED, the lost ones,
each vessel's mode, arming and active behaviour levels. This module is that
copy, independent of the session loop (:mod:`musv.bridges.mavlink.session`
calls it):

* :class:`GroundStation`: one pymavlink connection to the ground station;
  :meth:`~GroundStation.forward` a vessel's message as its own bytes,
  :meth:`~GroundStation.status` a text (chunked), :meth:`~GroundStation.poll`
  what the ground station sends back (read and dropped);
* :func:`compose_status`: the status lines from plain data
  (:class:`VesselStatus`), pure;
* :class:`StatusSchedule`: when to send them (on change, and a periodic
  summary), pure, on session time.

pymavlink is imported inside the functions that open or pack, so importing
this module costs nothing.

What the ground stations do with it, from their sources
-------------------------------------------------------

**Several system ids on one link.** Both ground stations take every vehicle
from its own HEARTBEAT on any link, so forwarding each vessel's packets
byte for byte (system id, component id, sequence and all, as
``msg.get_msgbuf()``) shows each boat as itself:

* QGroundControl, ``mavlink/qgroundcontrol`` ``src/Vehicle/MultiVehicleManager.cc``,
  ``MultiVehicleManager::_vehicleHeartbeatInfo``: a vehicle is created for a
  HEARTBEAT from component ``MAV_COMP_ID_AUTOPILOT1`` (1) of a new system id
  other than 0, unless its type is ``MAV_TYPE_GCS``, ``MAV_TYPE_ONBOARD_CONTROLLER``,
  ``MAV_TYPE_GIMBAL`` or ``MAV_TYPE_ADSB``; heartbeats of other components never
  create one. ``src/Vehicle/Vehicle.cc``, ``Vehicle::_mavlinkMessageReceived``:
  a vehicle keeps only the messages of its own system id (any component).
* MAVProxy, ``ArduPilot/MAVProxy`` ``MAVProxy/modules/mavproxy_link.py``,
  ``LinkModule.master_callback``: every HEARTBEAT whose type is not
  ``MAV_TYPE_GCS`` adds ``(sysid, compid)`` to its vehicle list ("Detected
  vehicle 2:1 on link 0"); the map module draws every system's position
  (``multi_vehicle``); and its ``--out`` outputs get each message unchanged,
  ``r.write(m.get_msgbuf())``, as :meth:`GroundStation.forward` does.

**Whose STATUSTEXT is shown.**

* QGroundControl shows a STATUSTEXT only in the message list of the vehicle
  whose system id it carries (the filter above), of any component:
  ``src/MAVLink/StatusTextHandler.cc``, ``StatusTextHandler::_handleStatusText``
  reassembles chunks per component id and
  ``StatusTextHandler::handleHTMLEscapedTextMessage`` prefixes ``COMP:191``
  once a second component has spoken. A text from system 255 (a ground
  station's) belongs to no vehicle and is not shown. Texts from a component
  that never sent a HEARTBEAT are taken as plain MAVLink: the ArduPilot
  quirks of ``src/FirmwarePlugin/APM/APMFirmwarePlugin.cc``
  (``APMFirmwarePlugin::adjustIncomingMavlinkMessage``) apply only to
  components whose HEARTBEAT says ``MAV_AUTOPILOT_ARDUPILOTMEGA``. Severity
  ``<= MAV_SEVERITY_NOTICE`` (or a text starting with ``#``) is read aloud
  (``Vehicle::_chunkedStatusTextCompleted``, QGC 4.x), NOTICE and WARNING are
  shown in the warning colour, ERROR and worse as errors
  (``StatusTextHandler::handleHTMLEscapedTextMessage``, ``newErrorMessage``).
* MAVProxy prints ``AP: <text>`` only for its primary vehicle:
  ``LinkModule.master_msg_handling`` returns early unless
  ``message_is_from_primary_vehicle`` (``MAVProxy/modules/lib/mp_module.py``):
  the system id must be ``target_system`` and the component
  ``target_component``, and both are set from the first autopilot HEARTBEAT,
  so component 1. A text from component 191 is printed when
  ``target_component`` is 0 (``mavproxy.py --target-system=1
  --target-component=0``, or ``vehicle 2:0`` at the prompt). It reassembles
  chunks per ``"sysid.compid"`` and ``id`` (a chunk shorter than 50
  characters, or ``id`` 0, is the last), and drops a text equal to the
  previous one within 2 s (``emit_accumulated_statustext``).

So the bridge speaks as each boat's companion computer: per-vessel status
goes out as that vessel's system id with ``MAV_COMP_ID_ONBOARD_COMPUTER``
(191), and the fleet-wide line on every vessel that is not lost (whichever
vehicle the operator has selected shows it). Component 1 would show in
MAVProxy without ``target_component 0``, but would interleave a second
sequence counter into the autopilot's, and both ground stations count a gap
in ``seq`` per ``(sysid, compid)`` as packet loss (pymavlink's
``mavutil.mavfile.post_message``; QGC's ``src/comm/MAVLinkProtocol.cc``,
``MAVLinkProtocol::receiveBytes``, ``lastIndex[sysid][compid]``): it is an
option (``component=1``), not the default. Component 191 gets a sequence
counter of its own per vessel, so it shows no loss.

**No STATUSTEXT, and no HEARTBEAT, in the name of a lost vessel.** QGC's
``src/Vehicle/VehicleLinkManager.cc``, ``VehicleLinkManager::mavlinkMessageReceived``,
restarts a vehicle's communication-lost timer on *any* message of its system
id (``RADIO_STATUS`` aside) and announces "communication regained": a text
sent for a silent boat would hide that it is silent. So a lost vessel is
named in the fleet line on the others, never spoken for. For the same reason
the bridge sends no HEARTBEAT from component 191: neither ground station
needs one to show a text (QGC treats a component without one as plain
MAVLink, MAVProxy keys texts by ids only), and a periodic one would keep a
dead boat's link "alive" in QGC.

**Long texts** (``message_definitions/v1.0/common.xml``, ``STATUSTEXT``,
extensions ``id`` and ``chunk_seq``, MAVLink 2 only): ``text`` is 50 bytes,
without NUL when full; ``id`` 0 means the only chunk, otherwise a text's
chunks share a non-zero ``id`` and count ``chunk_seq`` from 0, and "any null
character in the text field is taken to mean this was the last chunk". As
ArduPilot does (``ArduPilot/ardupilot`` ``libraries/GCS_MAVLink/GCS_Common.cpp``,
``GCS::send_textv``): a text of at most 50 bytes goes as one chunk with
``id`` 0; a longer one gets the next ``id`` of a 16-bit counter that skips 0,
and when its length is a multiple of 50 an empty chunk follows, so that the
last chunk holds a NUL. Text is sent as ASCII: both ground stations decide
"shorter than 50" on the decoded string (QGC's ``QString::length``, MAVProxy's
``len(m.text)``), so a multi-byte character in a full chunk would end the
text early.

**Severities** (``common.xml``, ``MAV_SEVERITY``): 0 EMERGENCY, 1 ALERT,
2 CRITICAL, 3 ERROR, 4 WARNING, 5 NOTICE, 6 INFO, 7 DEBUG. The schedule uses
WARNING for a vessel newly lost (read aloud by QGC, in colour in both),
NOTICE for a change of phase, of the GUIDED count, of a vessel's mode or
arming and for a vessel back (read aloud), INFO for behaviour changes and the
periodic summary (listed, not spoken); nothing at ERROR or worse, which QGC
counts as the vehicle's errors.

**What the ground station sends back** (its HEARTBEAT, parameter and mission
requests, commands) is read and dropped, and counted by type
(:meth:`GroundStation.poll`). The bridge is the one commanding the boats in
GUIDED: a mode change or a mission upload from the ground station would
fight it, and this link never writes to a vessel. The messages are returned
as data for a log. What the operator sees of that choice: QGC asks each
vehicle for its parameters and, unanswered, says "Vehicle N did not respond
to request for parameters" (``src/FactSystem/ParameterManager.cc``,
``ParameterManager::_initialRequestTimeout``) and shows a reduced interface;
map, mode, arming, telemetry and messages are all there. To take a boat over,
the operator uses its own link or RC (``musv live`` sees the mode change).
"""

from __future__ import annotations

import collections
import unicodedata
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

from musv.exceptions import MusvError

#: MAV_COMP_ID_ONBOARD_COMPUTER: the component the bridge's texts come from, a companion computer.
MAV_COMP_ID_ONBOARD_COMPUTER = 191
#: MAV_COMP_ID_AUTOPILOT1: the autopilot's component (``component=1``: texts as the autopilot).
MAV_COMP_ID_AUTOPILOT1 = 1
#: Bytes of STATUSTEXT's ``text`` field.
STATUSTEXT_LEN = 50
#: Chunks of one text at most; a longer text is cut (the last chunk keeps room for its NUL).
MAX_CHUNKS = 16
#: The summary line's period [s of session time].
SUMMARY_PERIOD_S = 5.0
#: Least time between two lines of one vessel for a behaviour change [s of session time].
BEHAVIOUR_HOLD_S = 2.0


class Severity(IntEnum):
    """MAV_SEVERITY (common.xml): lower is more severe."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class GroundStationError(MusvError, ValueError):
    """The ground-station address cannot be opened."""


# ---------------------------------------------------------------- text and chunks


def ascii_text(text: str) -> bytes:
    """``text`` as the ASCII bytes a STATUSTEXT carries.

    Accents are dropped (``é`` -> ``e``), other non-ASCII characters become
    ``?`` and control characters (newlines) spaces, so that every byte is
    one character for the ground station's "shorter than 50" test.
    """
    flat = unicodedata.normalize("NFKD", text)
    out = []
    for ch in flat:
        if unicodedata.combining(ch):
            continue
        if ch.isascii():
            out.append(ch if ch.isprintable() else " ")
        else:
            out.append("?")
    return "".join(out).encode("ascii")


def statustext_chunks(text: str) -> list[bytes]:
    """The ``text`` fields of the STATUSTEXT packets that carry ``text``.

    One field for a text of at most :data:`STATUSTEXT_LEN` bytes; otherwise
    50-byte pieces, and an empty one after them when the last is full (so
    that it holds a NUL). A text longer than :data:`MAX_CHUNKS` fields is cut.
    An empty text gives no field.
    """
    data = ascii_text(text)
    if not data:
        return []
    if len(data) <= STATUSTEXT_LEN:
        return [data]
    data = data[:MAX_CHUNKS * STATUSTEXT_LEN - 1]
    chunks = [data[k:k + STATUSTEXT_LEN] for k in range(0, len(data), STATUSTEXT_LEN)]
    if len(chunks[-1]) == STATUSTEXT_LEN:
        chunks.append(b"")
    return chunks


# ---------------------------------------------------------------- what is said


def mode_name(custom_mode: int | None) -> str:
    """ArduPilot Rover's name of a ``HEARTBEAT.custom_mode`` (``GUIDED``), ``MODE<n>``, or ``?``."""
    from musv.bridges.mavlink.rover import RoverMode

    if custom_mode is None:
        return "?"
    try:
        return RoverMode(custom_mode).name
    except ValueError:
        return f"MODE{custom_mode}"


@dataclass(frozen=True)
class VesselStatus:
    """One vessel as the status lines describe it (plain data, from the bridge's tables).

    Attributes:
        name: the scenario's name of the vessel (``USV1``).
        sysid: its MAVLink system id: the texts about it carry it.
        mode: its mode's name (:func:`mode_name`), ``?`` before its first heartbeat.
        armed: its arming state.
        lost: excluded from the formation by the bridge (stale, or back but not yet trusted).
        behaviours: the labels of its active behaviour levels, in the guidance's
            order (``avoid_obstacle_1``, ``avoid_usv_3``, ``target_reaching``).
    """

    name: str
    sysid: int
    mode: str
    armed: bool
    lost: bool = False
    behaviours: tuple[str, ...] = ()


@dataclass(frozen=True)
class StatusLines:
    """The bridge's status, composed: one fleet line and one line per vessel.

    Attributes:
        fleet: ``musv <phase>: <g>/<n> GUIDED, lost <names>`` (or ``none lost``).
        vessels: by system id, ``<name> <mode> armed|disarmed: <behaviours>``
            (``-`` when none is active), lost vessels included.
    """

    fleet: str
    vessels: dict[int, str]

    def summary(self, sysid: int) -> str:
        """The fleet line and vessel ``sysid``'s line, as one text (chunked when long)."""
        return f"{self.fleet} | {self.vessels[sysid]}"


def compose_status(vessels: Sequence[VesselStatus], phase: str | None = None) -> StatusLines:
    """The bridge's status lines from plain data.

    Args:
        vessels: every vessel of the fleet, in the scenario's order.
        phase: what the bridge is doing (``waiting``, ``guiding``, ``stopping``
            ...), shown after ``musv``; ``None`` leaves it out.

    Returns:
        The fleet line (vessels in GUIDED and not lost, of all; the lost ones by
        name) and each vessel's line.
    """
    guided = sum(1 for v in vessels if v.mode == "GUIDED" and not v.lost)
    lost = [v.name for v in vessels if v.lost]
    head = f"musv {phase}" if phase else "musv"
    fleet = f"{head}: {guided}/{len(vessels)} GUIDED, " + (f"lost {' '.join(lost)}" if lost else "none lost")
    lines = {}
    for v in vessels:
        state = "LOST, last " + v.mode if v.lost else v.mode
        lines[v.sysid] = (f"{v.name} {state} {'armed' if v.armed else 'disarmed'}: "
                          f"{' '.join(v.behaviours) if v.behaviours else '-'}")
    return StatusLines(fleet=fleet, vessels=lines)


# ---------------------------------------------------------------- when it is said


@dataclass(frozen=True)
class StatusLine:
    """One text to send: as vessel ``sysid`` (the ground station's vehicle it appears on)."""

    sysid: int
    text: str
    severity: int


@dataclass
class _Sent:
    text: str
    at: float
    mode: str
    armed: bool


class StatusSchedule:
    """When the status lines are sent, on session time: on change, and a periodic summary.

    Call :meth:`update` as often as convenient (each guidance step); it
    returns what to send now, each line addressed to a vessel that is not
    lost (nothing is ever sent in a lost vessel's name, see the module's
    notes):

    * the **summary** (:meth:`StatusLines.summary`: the fleet line and the
      vessel's own, one text) to every vessel not lost, at the first call
      and then every ``period_s``; it stands for whatever changed at that
      moment, at the most severe of those changes' severities (INFO else);
    * between summaries, the **fleet line** to every vessel not lost as soon
      as it changes (phase, GUIDED count, lost set): WARNING when a vessel is
      newly lost, NOTICE otherwise;
    * a **vessel's line**, in its own name, when it differs from the last
      one sent for it: at once (NOTICE) when its mode or arming changed or it
      is back from lost; for a change of behaviours only (INFO), once
      ``hold_s`` has passed since its last line, the latest text then (a
      behaviour that flickers and comes back says nothing).

    So a steady fleet of n vessels costs n texts every ``period_s`` (one
    entry per vehicle in QGC's list), and a busy one at most one more per
    vessel every ``hold_s``.
    """

    def __init__(self, period_s: float = SUMMARY_PERIOD_S, hold_s: float = BEHAVIOUR_HOLD_S) -> None:
        """Nothing sent yet: the first :meth:`update` sends the summary.

        Args:
            period_s: the summary's period [s]; ``math.inf`` sends it only at the first call.
            hold_s: least time between two behaviour-only lines of one vessel [s].

        Raises:
            ValueError: ``period_s`` not > 0 or ``hold_s`` not >= 0.
        """
        if not period_s > 0.0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        if not hold_s >= 0.0:
            raise ValueError(f"hold_s must be >= 0, got {hold_s}")
        self.period_s = period_s
        self.hold_s = hold_s
        self._summary_at: float | None = None
        self._fleet: str | None = None
        self._lost: set[int] = set()
        self._sent: dict[int, _Sent] = {}

    def update(self, now: float, vessels: Sequence[VesselStatus],
               phase: str | None = None) -> list[StatusLine]:
        """What to send at session time ``now`` for the fleet as it is.

        Args:
            now: session time [s], never decreasing.
            vessels: every vessel of the fleet (:class:`VesselStatus`).
            phase: the bridge's phase, as :func:`compose_status` takes it.

        Returns:
            The lines to send now, in order (fleet lines first).
        """
        lines = compose_status(vessels, phase)
        live = [v for v in vessels if not v.lost]
        lost = {v.sysid for v in vessels if v.lost}

        fleet_severity: int | None = None
        if self._fleet is not None and lines.fleet != self._fleet:
            fleet_severity = Severity.WARNING if lost - self._lost else Severity.NOTICE

        changed: dict[int, int] = {}
        for v in live:
            sent = self._sent.get(v.sysid)
            back = v.sysid in self._lost
            text = lines.vessels[v.sysid]
            if sent is None or back or v.mode != sent.mode or v.armed != sent.armed:
                changed[v.sysid] = Severity.NOTICE
            elif text != sent.text and now - sent.at >= self.hold_s:
                changed[v.sysid] = Severity.INFO

        out: list[StatusLine] = []
        if self._summary_at is None or now - self._summary_at >= self.period_s:
            first = self._summary_at is None
            for v in live:
                severity = Severity.INFO if first else min(
                    Severity.INFO, fleet_severity or Severity.INFO, changed.get(v.sysid, Severity.INFO))
                out.append(StatusLine(v.sysid, lines.summary(v.sysid), int(severity)))
                self._record(v, lines, now)
            self._summary_at = now
        else:
            if fleet_severity is not None:
                out.extend(StatusLine(v.sysid, lines.fleet, int(fleet_severity)) for v in live)
            for v in live:
                if v.sysid in changed:
                    out.append(StatusLine(v.sysid, lines.vessels[v.sysid], int(changed[v.sysid])))
                    self._record(v, lines, now)
        self._fleet = lines.fleet
        self._lost = lost
        return out

    def _record(self, v: VesselStatus, lines: StatusLines, now: float) -> None:
        self._sent[v.sysid] = _Sent(text=lines.vessels[v.sysid], at=now, mode=v.mode, armed=v.armed)


# ---------------------------------------------------------------- the link


@dataclass
class GroundStationStats:
    """What went through a :class:`GroundStation`.

    Attributes:
        forwarded: vessel messages written to the ground station.
        skipped: messages not forwarded (unparsed data, a system id not in the fleet).
        texts: STATUSTEXT texts sent; ``chunks``: their packets.
        send_errors: writes the link refused (an exception). A UDP datagram
            lost on the way, or sent to a port nobody listens on, is not one:
            UDP does not tell, and pymavlink's UDP and TCP writes swallow
            socket errors themselves.
        received: messages read from the ground station, and dropped;
            ``received_by_type`` counts them by type (``BAD_DATA`` for garbage).
        receive_errors: reads that raised.
    """

    forwarded: int = 0
    skipped: int = 0
    texts: int = 0
    chunks: int = 0
    send_errors: int = 0
    received: int = 0
    received_by_type: collections.Counter = field(default_factory=collections.Counter)
    receive_errors: int = 0


class GroundStation:
    """One link to a ground station: the vessels' messages out, the bridge's texts out, nothing in.

    :meth:`forward`, :meth:`status` and :meth:`poll` never raise: a ground
    station that goes away costs the session nothing (:attr:`stats` counts
    what happened).
    """

    def __init__(self, address: str, *, sysids: Iterable[int] | None = None,
                 component: int = MAV_COMP_ID_ONBOARD_COMPUTER, connection: Any = None) -> None:
        """Open the link (pymavlink is imported here); nothing is sent yet.

        Args:
            address: a pymavlink connection string: ``udpout:HOST:PORT`` (send to a
                ground station that listens: QGC's default UDP port 14550,
                MAVProxy's ``--master=udpin:...``), ``udpin:HOST:PORT`` (listen: the
                ground station sends first, and gets answers once heard from, see
                :meth:`poll`), ``tcp:HOST:PORT``, ``tcpin:HOST:PORT``.
            sysids: forward only the messages of these system ids (the fleet's);
                ``None`` forwards every system's.
            component: the component id the texts come from:
                :data:`MAV_COMP_ID_ONBOARD_COMPUTER` (191, the default), or
                :data:`MAV_COMP_ID_AUTOPILOT1` (1) to show in a MAVProxy left at
                its default ``target_component`` (see the module's notes).
            connection: an open pymavlink ``mavfile`` (or anything with ``write``,
                ``recv_msg`` and ``close``) to use instead of opening ``address``.

        Raises:
            GroundStationError: ``address`` cannot be opened.
            ValueError: ``component`` is not 1-255.
        """
        if not 0 < component < 256:
            raise ValueError(f"component must be 1-255, got {component}")
        self.address = address
        self.component = component
        self.sysids = None if sysids is None else frozenset(int(s) for s in sysids)
        self.stats = GroundStationStats()
        self._connection = connection if connection is not None else _open(address)
        self._packers: dict[int, Any] = {}
        self._text_id = 0
        self._closed = False

    # ------------------------------------------------------------ out

    def forward(self, msg: Any) -> bool:
        """Write a vessel's message to the ground station as it was received.

        Its own bytes (``msg.get_msgbuf()``): system and component id,
        sequence, signature unchanged, so the ground station sees the vessel
        itself. Never raises.

        Args:
            msg: a pymavlink message read from a vessel's link (``None`` and
                unparsed data are skipped).

        Returns:
            Whether it was written (a UDP datagram may still be lost).
        """
        try:
            if msg is None or msg.get_type() == "BAD_DATA":
                self.stats.skipped += 1
                return False
            if self.sysids is not None and msg.get_srcSystem() not in self.sysids:
                self.stats.skipped += 1
                return False
            buf = msg.get_msgbuf()
        except Exception:  # noqa: BLE001 - not a message pymavlink built
            self.stats.skipped += 1
            return False
        if not buf:
            self.stats.skipped += 1
            return False
        if self._write(bytes(buf)):
            self.stats.forwarded += 1
            return True
        return False

    def status(self, sysid: int, text: str, severity: int = Severity.INFO) -> int:
        """Send ``text`` as a STATUSTEXT from vessel ``sysid``'s companion computer.

        From system ``sysid``, component :attr:`component`, with a sequence
        counter of its own for that pair; chunked as :func:`statustext_chunks`
        says, the chunks of one text sharing a non-zero ``id``. Never raises.

        Args:
            sysid: the system id the text is sent as (a vessel's: the ground
                station shows it on that vehicle).
            text: the text (ASCII is sent, see :func:`ascii_text`).
            severity: MAV_SEVERITY (:class:`Severity`).

        Returns:
            The packets written (0 for an empty text or a refused write).
        """
        chunks = statustext_chunks(text)
        if not chunks:
            return 0
        text_id = 0
        if len(chunks) > 1:
            self._text_id = self._text_id % 65535 + 1  # 1 .. 65535, never 0
            text_id = self._text_id
        try:
            packer = self._packer(sysid)
        except Exception:  # noqa: BLE001 - pymavlink missing or a bad system id
            self.stats.send_errors += 1
            return 0
        written = 0
        for seq, chunk in enumerate(chunks):
            try:
                msg = packer.statustext_encode(int(severity), chunk, text_id, seq)
                buf = msg.pack(packer)
            except Exception:  # noqa: BLE001 - a severity out of range
                self.stats.send_errors += 1
                return written
            packer.seq = (packer.seq + 1) % 256
            if self._write(buf):
                written += 1
        self.stats.chunks += written
        if written:
            self.stats.texts += 1
        return written

    def send_lines(self, lines: Iterable[StatusLine]) -> int:
        """:meth:`status` for each line (:meth:`StatusSchedule.update`'s); the packets written."""
        return sum(self.status(line.sysid, line.text, line.severity) for line in lines)

    # ------------------------------------------------------------ in

    def poll(self, limit: int = 500) -> list[Any]:
        """Read what the ground station sent, and drop it.

        Its heartbeat, parameter and mission requests, commands: none goes to
        a vessel (the module's notes say why); they are counted in
        :attr:`stats` and returned, for a log. Call it regularly: on a
        ``udpin`` address the ground station's address is learnt from what
        it sends, and nothing reaches it before. Never raises.

        Args:
            limit: messages read at most in one call.

        Returns:
            The messages read.
        """
        got: list[Any] = []
        if self._closed:
            return got
        for _ in range(limit):
            try:
                msg = self._connection.recv_msg()
            except Exception:  # noqa: BLE001 - pymavlink raises assorted errors on garbage
                self.stats.receive_errors += 1
                break
            if msg is None:
                break
            self.stats.received += 1
            try:
                kind = msg.get_type()
            except Exception:  # noqa: BLE001
                kind = "?"
            self.stats.received_by_type[kind] += 1
            got.append(msg)
        return got

    # ------------------------------------------------------------ life

    def close(self) -> None:
        """Close the link (later writes are counted as errors, reads return nothing)."""
        if not self._closed:
            self._closed = True
            try:
                self._connection.close()
            except Exception:  # noqa: BLE001
                pass

    def __enter__(self) -> GroundStation:
        """The link itself, closed on leaving the ``with`` block."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close the link."""
        self.close()

    # ------------------------------------------------------------ inside

    def _write(self, buf: bytes) -> bool:
        if self._closed:
            self.stats.send_errors += 1
            return False
        try:
            self._connection.write(buf)
        except Exception:  # noqa: BLE001 - whatever the transport raises
            self.stats.send_errors += 1
            return False
        return True

    def _packer(self, sysid: int) -> Any:
        """A MAVLink 2 packer speaking as ``(sysid, component)``, one per system id (its own ``seq``)."""
        packer = self._packers.get(sysid)
        if packer is None:
            if not 0 < sysid < 256:
                raise ValueError(f"system id must be 1-255, got {sysid}")
            from pymavlink.dialects.v20 import ardupilotmega

            packer = ardupilotmega.MAVLink(None, srcSystem=sysid, srcComponent=self.component)
            self._packers[sysid] = packer
        return packer


def _open(address: str) -> Any:
    """A pymavlink connection to ``address``; :class:`GroundStationError` when it cannot be opened."""
    from musv.bridges.mavlink.address import address_problem

    problem = address_problem(address)
    if problem is not None:
        raise GroundStationError(f"ground station: {problem}")
    try:
        from pymavlink import mavutil
    except ImportError:
        raise GroundStationError("ground station: pymavlink is missing (pip install musv[live])") from None
    try:
        # udp_timeout: a udpin address writes to every ground station heard from
        # within this long (QGC and MAVProxy may both listen).
        return mavutil.mavlink_connection(address, source_system=255,
                                          source_component=MAV_COMP_ID_ONBOARD_COMPUTER,
                                          dialect="ardupilotmega", autoreconnect=True, udp_timeout=5.0)
    except Exception as exc:  # noqa: BLE001 - pymavlink raises whatever the transport raises
        raise GroundStationError(f"ground station: cannot open {address}: {exc}") from None
