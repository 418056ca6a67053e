"""AIS targets: AIVDM sentences (made with pyais's encoder) into ships in the scenario's frame."""

from __future__ import annotations

import math
import socket
import time

import pytest

pyais = pytest.importorskip("pyais")

from musv.bridges.ais import KNOT, AisPicture, AisUdp  # noqa: E402
from musv.bridges.mavlink.geo import GeoOrigin  # noqa: E402

ORIGIN = GeoOrigin(lat_deg=59.9, lon_deg=10.7)
R = 6_378_100.0  # ArduPilot's earth radius, the projection's (docs/live.md)


def sentences(**fields) -> list[str]:
    """One AIS message as the NMEA sentences a receiver sends (``!AIVDM``, channel A)."""
    return pyais.encode_dict(fields, sentence_type="VDM")


def local(lat: float, lon: float) -> tuple[float, float]:
    """North and east of the origin [m], the equirectangular projection written out."""
    north = math.radians(lat - ORIGIN.lat_deg) * R
    east = math.radians(lon - ORIGIN.lon_deg) * R * math.cos(math.radians(ORIGIN.lat_deg))
    return north, east


def feed(picture: AisPicture, lines: list[str], now: float = 0.0) -> list[int | None]:
    return [picture.feed(line, now) for line in lines]


def test_a_class_a_position_report_is_a_ship_at_its_place_course_and_speed():
    picture = AisPicture(ORIGIN)
    lat, lon = 59.9012, 10.7034  # about 134 m north, 190 m east
    got = feed(picture, sentences(type=1, mmsi=257000001, lat=lat, lon=lon, speed=9.7, course=271.5,
                                  heading=270, status=0))
    assert got == [257000001]
    (ship,) = picture.ships(0.0)
    north, east = local(lat, lon)
    # pyais carries positions in 1/10000 minute (about 0.2 m): the sentence's own rounding.
    assert ship.position == pytest.approx((north, east), abs=0.3)
    assert ship.speed == pytest.approx(9.7 * KNOT)
    assert ship.course == pytest.approx(math.radians(271.5))
    assert ship.name == "MMSI 257000001"
    assert (ship.length, ship.beam) == (picture.default_length, picture.default_beam)
    assert ship.domain == max(2.0 * picture.default_length, picture.min_domain_m)
    # 10 s later it is where its course and speed took it.
    (later,) = picture.ships(10.0)
    step = 9.7 * KNOT * 10.0
    assert later.position[0] - ship.position[0] == pytest.approx(step * math.cos(math.radians(271.5)))
    assert later.position[1] - ship.position[1] == pytest.approx(step * math.sin(math.radians(271.5)))


def test_static_data_in_two_parts_gives_the_name_size_and_centre():
    picture = AisPicture(ORIGIN)
    feed(picture, sentences(type=1, mmsi=257000002, lat=ORIGIN.lat_deg, lon=ORIGIN.lon_deg, speed=0.0,
                            course=90.0, heading=90))
    static = sentences(type=5, mmsi=257000002, shipname="MV TESTER", to_bow=30, to_stern=10, to_port=2,
                       to_starboard=8)
    assert len(static) == 2  # type 5 is a two-sentence message
    assert feed(picture, static) == [None, 257000002]  # taken on its last part
    (ship,) = picture.ships(0.0)
    assert (ship.name, ship.length, ship.beam) == ("MV TESTER", 40.0, 10.0)
    assert ship.domain == 80.0  # two lengths
    # The antenna is 30 m from the bow and 2 m from the port side: heading east, the
    # centre is 10 m east of it and 3 m to starboard, which is south.
    assert ship.position == pytest.approx((-3.0, 10.0), abs=1e-6)


def test_class_b_reports_and_their_static_part_b():
    picture = AisPicture(ORIGIN)
    feed(picture, sentences(type=18, mmsi=257000003, lat=59.9, lon=10.7, speed=4.0, course=180.0,
                            heading=511))
    feed(picture, sentences(type=24, mmsi=257000003, partno=1, ship_type=37, to_bow=5, to_stern=5,
                            to_port=1, to_starboard=1))
    (ship,) = picture.ships(0.0)
    assert (ship.length, ship.beam) == (10.0, 2.0)
    assert ship.domain == picture.min_domain_m  # two lengths are less than the least domain
    assert ship.course == pytest.approx(math.pi) and ship.speed == pytest.approx(4.0 * KNOT)


def test_not_available_values_and_bad_sentences_are_not_taken():
    picture = AisPicture(ORIGIN)
    # No position (lat 91, lon 181): nothing to place.
    assert feed(picture, sentences(type=1, mmsi=1, lat=91.0, lon=181.0, speed=5.0, course=10.0)) == [None]
    # No speed over ground (102.3 kn) or no course (360): a ship of unknown motion, taken as stopped.
    feed(picture, sentences(type=1, mmsi=2, lat=59.9, lon=10.7, speed=102.3, course=10.0))
    feed(picture, sentences(type=1, mmsi=3, lat=59.9, lon=10.7, speed=5.0, course=360.0))
    assert [s.speed for s in picture.ships(0.0)] == [0.0, 0.0]
    # A corrupted checksum, a truncated sentence and a line that is not NMEA at all.
    good = sentences(type=1, mmsi=4, lat=59.9, lon=10.7, speed=5.0, course=10.0)[0]
    bad = good[:-2] + ("00" if not good.endswith("00") else "11")
    before = picture.ignored
    assert feed(picture, [bad, good[:12], "hello"]) == [None, None, None]
    assert picture.ignored == before + 3
    assert 4 not in picture.targets


def test_a_vessel_not_heard_from_is_dropped():
    picture = AisPicture(ORIGIN, max_age_s=30.0)
    feed(picture, sentences(type=1, mmsi=5, lat=59.9, lon=10.7, speed=1.0, course=0.0), now=100.0)
    assert len(picture.ships(129.0)) == 1
    assert picture.ships(131.0) == ()


def test_sentences_over_udp_are_read_without_blocking():
    picture = AisPicture(ORIGIN)
    link = AisUdp(picture, "127.0.0.1", 0)
    try:
        assert link.poll(0.0) == 0  # nothing waiting: returns at once
        out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        lines = (sentences(type=1, mmsi=6, lat=59.9001, lon=10.7, speed=3.0, course=45.0)
                 + sentences(type=5, mmsi=6, shipname="UDP", to_bow=6, to_stern=6, to_port=2, to_starboard=2))
        out.sendto(lines[0].encode() + b"\r\n", link.address)
        out.sendto(("\r\n".join(lines[1:]) + "\r\n").encode(), link.address)  # two sentences in one datagram
        out.close()
        read, deadline = 0, time.monotonic() + 5.0
        while read < 3 and time.monotonic() < deadline:  # a loaded machine may take a moment
            read += link.poll(1.0)
            time.sleep(0.01)
        assert read == 3
        (ship,) = picture.ships(1.0)
        assert ship.name == "UDP" and ship.length == 12.0
    finally:
        link.close()
