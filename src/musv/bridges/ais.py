"""AIS targets for live runs: NMEA ``!AIVDM`` sentences in, ships in the scenario's frame out.

What an AIS receiver (or a ground station forwarding one, as OpenCPN and
MAVProxy can) sends over UDP are NMEA 0183 ``!AIVDM`` sentences, decoded
here with ``pyais``. :class:`AisPicture` keeps the latest report of each
vessel (by MMSI) and gives them as :class:`musv.traffic.Ship` in the
scenario's frame, each dead-reckoned to the time asked for;
:class:`AisUdp` reads sentences from a UDP port without blocking, as the
live loop's tick needs.

The meaning of the fields is ITU-R M.1371's (the AIS standard, as pyais
decodes it):

* **Position reports** (types 1, 2, 3: class A; 18, 19: class B):
  longitude and latitude [deg] (181 and 91: not available), speed over
  ground [kn] in 0.1 kn steps (102.3: not available), course over ground
  [deg] (360: not available), true heading [deg] (511: not available). A
  report without a position is ignored; one without speed or course is a
  ship of unknown motion, taken as stopped.
* **Static data** (type 5: class A; 24 part B: class B; 19 carries both):
  the ship's name and its dimensions from the position reference (the GNSS
  antenna): ``to_bow`` A, ``to_stern`` B, ``to_port`` C, ``to_starboard``
  D [m], so that its length is A + B and its beam C + D, and its centre lies
  ``(A - B) / 2`` ahead of the reported position and ``(D - C) / 2`` to
  starboard. Until they arrive (type 5 comes every 6 minutes) the ship has
  :attr:`AisPicture.default_length` and :attr:`AisPicture.default_beam`.

Frame: the geodetic position is mapped to the scenario's (x north, y east)
by the session's :class:`musv.bridges.mavlink.geo.GeoOrigin`, as the boats'
own positions are; course and heading are true, so they are the frame's
headings as they are.
"""

from __future__ import annotations

import math
import socket
from dataclasses import dataclass, field

from musv.bridges.mavlink.geo import GeoOrigin
from musv.traffic import Ship, hull_radius

#: One knot [m/s] (1852 m per hour).
KNOT = 1852.0 / 3600.0

#: ITU-R M.1371's "not available" values, as pyais decodes them.
LON_NA, LAT_NA, SOG_NA, COG_NA, HEADING_NA = 181.0, 91.0, 102.3, 360.0, 511

#: The message types that carry a position, and those that carry dimensions.
POSITION_TYPES = (1, 2, 3, 18, 19)
STATIC_TYPES = (5, 19, 24)


@dataclass
class AisTarget:
    """What is known of one vessel: its latest position report and its static data.

    Attributes:
        mmsi: its Maritime Mobile Service Identity.
        name: its name from static data ("" until it comes).
        x, y: the reported position in the scenario's frame [m] (the antenna's).
        course: course over ground [rad]; speed: speed over ground [m/s]
            (0 when not available).
        heading: true heading [rad], or None when not available.
        time: when the report was received [s], on the caller's clock.
        to_bow, to_stern, to_port, to_starboard: dimensions from the antenna
            [m], None until static data comes.
    """

    mmsi: int
    name: str = ""
    x: float = 0.0
    y: float = 0.0
    course: float = 0.0
    speed: float = 0.0
    heading: float | None = None
    time: float = -math.inf
    to_bow: float | None = None
    to_stern: float | None = None
    to_port: float | None = None
    to_starboard: float | None = None


@dataclass
class AisPicture:
    """The traffic picture: the latest of every vessel heard, as ships in the scenario's frame.

    Attributes:
        origin: the session's geodetic origin.
        default_length, default_beam: [m] a ship's size until its static data comes.
        domain_lengths: a ship's safe domain in ship lengths (a ``[[traffic]]``
            table's default: 2), at least ``min_domain_m``.
        min_domain_m: [m] the smallest safe domain.
        max_age_s: [s] a vessel not heard from for longer is dropped.
        ignored: sentences that could not be decoded, or carried nothing used.
    """

    origin: GeoOrigin
    default_length: float = 20.0
    default_beam: float = 6.0
    domain_lengths: float = 2.0
    min_domain_m: float = 20.0
    max_age_s: float = 60.0
    ignored: int = 0
    targets: dict[int, AisTarget] = field(default_factory=dict)
    _parts: dict[tuple[str, str], list[bytes]] = field(default_factory=dict)

    def feed(self, sentence: bytes | str, now: float) -> int | None:
        """Take one NMEA sentence received at ``now`` [s]; the MMSI it updated, or None.

        A multi-part message is kept until its last part; a sentence that
        does not decode, or carries nothing used here, is counted in
        :attr:`ignored`, never raised.
        """
        from pyais import decode
        from pyais.exceptions import AISBaseException

        raw = sentence.encode("ascii", "replace") if isinstance(sentence, str) else bytes(sentence)
        raw = raw.strip()
        if not raw.startswith((b"!", b"$")):
            self.ignored += 1
            return None
        fields = raw.split(b",")
        try:
            count, number = int(fields[1]), int(fields[2])
        except (IndexError, ValueError):
            self.ignored += 1
            return None
        parts = [raw]
        if count > 1:
            key = (fields[3].decode("ascii", "replace"), fields[4].decode("ascii", "replace"))
            pending = self._parts.setdefault(key, [])
            if number == 1:
                pending.clear()
            pending.append(raw)
            if number < count:
                return None
            parts = self._parts.pop(key)
            if len(parts) != count:
                self.ignored += 1
                return None
        try:
            message = decode(*parts, error_if_checksum_invalid=True).asdict()
        except (AISBaseException, ValueError, IndexError, KeyError):
            self.ignored += 1
            return None
        return self._take(message, now)

    def _take(self, m: dict, now: float) -> int | None:
        kind, mmsi = int(m.get("msg_type", 0)), int(m.get("mmsi", 0))
        used = False
        target = self.targets.get(mmsi) or AisTarget(mmsi=mmsi)
        if kind in POSITION_TYPES:
            lat, lon = float(m.get("lat", LAT_NA)), float(m.get("lon", LON_NA))
            if abs(lat) <= 90.0 and abs(lon) <= 180.0:
                target.x, target.y = self.origin.to_local(lat, lon)
                sog, cog = float(m.get("speed", SOG_NA)), float(m.get("course", COG_NA))
                known = sog < SOG_NA - 1e-6 and 0.0 <= cog < COG_NA
                target.speed = sog * KNOT if known else 0.0
                target.course = math.radians(cog) if known else 0.0
                heading = m.get("heading", HEADING_NA)
                target.heading = math.radians(float(heading)) if 0 <= int(heading) < 360 else None
                target.time = now
                used = True
        if kind in STATIC_TYPES:
            name = str(m.get("shipname", "") or "").strip(" @")
            if name:
                target.name = name
            dims = [m.get(k) for k in ("to_bow", "to_stern", "to_port", "to_starboard")]
            sized = all(isinstance(d, int | float) for d in dims)
            if sized and dims[0] + dims[1] > 0 and dims[2] + dims[3] > 0:
                target.to_bow, target.to_stern, target.to_port, target.to_starboard = (float(d) for d in dims)
            used = used or bool(name) or target.to_bow is not None
        if not used:
            self.ignored += 1
            return None
        self.targets[mmsi] = target
        return mmsi

    def ships(self, now: float) -> tuple[Ship, ...]:
        """Every vessel heard within :attr:`max_age_s` of ``now`` [s], as a ship at ``now``.

        Each is dead-reckoned from its report along its course at its speed,
        its centre placed from the antenna by its dimensions (the heading's
        axis, else the course's), with a constant velocity from ``now`` on
        (the ship's ``position`` is its centre at ``now``). Sorted by MMSI.
        """
        return tuple(self.by_mmsi(now).values())

    def by_mmsi(self, now: float) -> dict[int, Ship]:
        """:meth:`ships`, each under its MMSI (what :class:`musv.bridges.ship_slots.ShipSlots` takes)."""
        out = {}
        for mmsi in sorted(self.targets):
            t = self.targets[mmsi]
            if not math.isfinite(t.time) or now - t.time > self.max_age_s:
                continue
            age = max(now - t.time, 0.0)
            x = t.x + t.speed * age * math.cos(t.course)
            y = t.y + t.speed * age * math.sin(t.course)
            if t.to_bow is not None:
                assert t.to_stern is not None and t.to_port is not None and t.to_starboard is not None
                length, beam = t.to_bow + t.to_stern, t.to_port + t.to_starboard
                ahead, starboard = 0.5 * (t.to_bow - t.to_stern), 0.5 * (t.to_starboard - t.to_port)
                axis = t.heading if t.heading is not None else t.course
                x += ahead * math.cos(axis) - starboard * math.sin(axis)
                y += ahead * math.sin(axis) + starboard * math.cos(axis)
            else:
                length, beam = self.default_length, self.default_beam
            length, beam = max(length, beam), min(length, beam)
            domain = max(self.domain_lengths * length, self.min_domain_m, hull_radius(length, beam))
            out[mmsi] = Ship(name=t.name or f"MMSI {mmsi}", length=length, beam=beam, domain=domain,
                             position=(x, y), course=t.course, speed=t.speed)
        return out


class AisUdp:
    """NMEA sentences from a UDP port, read without blocking into an :class:`AisPicture`."""

    def __init__(self, picture: AisPicture, host: str = "0.0.0.0", port: int = 10110) -> None:
        """Bind ``host:port`` (10110: the usual NMEA-over-UDP port)."""
        self.picture = picture
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.setblocking(False)

    @property
    def address(self) -> tuple[str, int]:
        """The bound ``(host, port)``."""
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def poll(self, now: float) -> int:
        """Read every datagram waiting (each may hold several sentences); how many sentences were read."""
        read = 0
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return read
            for line in data.splitlines():
                if line.strip():
                    self.picture.feed(line, now)
                    read += 1

    def close(self) -> None:
        """Release the port."""
        self.sock.close()
