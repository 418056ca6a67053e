"""The ground-station link of ``musv live``: forwarding, STATUSTEXT, the status lines and their schedule."""

from __future__ import annotations

import contextlib
import os
import queue
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

from helpers import stop_process  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from musv.bridges.mavlink import rover  # noqa: E402
from musv.bridges.mavlink.ground_station import (  # noqa: E402
    MAV_COMP_ID_ONBOARD_COMPUTER,
    STATUSTEXT_LEN,
    GroundStation,
    GroundStationError,
    Severity,
    StatusSchedule,
    VesselStatus,
    ascii_text,
    compose_status,
    mode_name,
    statustext_chunks,
)

# ---------------------------------------------------------------- helpers


def vessel_packets(sysid: int, count: int = 3) -> list[bytes]:
    """What vessel ``sysid``'s autopilot sends: a heartbeat and positions, packed as MAVLink 2."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    out = []
    for i in range(count):
        if i == 0:
            msg = mav.heartbeat_encode(rover.MAV_TYPE_SURFACE_BOAT, rover.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                       rover.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                                       | rover.MAV_MODE_FLAG_SAFETY_ARMED,
                                       rover.RoverMode.GUIDED, rover.MAV_STATE_ACTIVE)
        else:
            msg = mav.global_position_int_encode(1000 * i, 470000000 + sysid, 80000000, 400000, 0,
                                                 10 * i, 0, 0, 9000)
        out.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 17 * sysid) % 256  # a vessel's own sequence, not ours
    return out


def parsed(data: bytes) -> list:
    """The messages in ``data`` as a vessel's link hands them over (each keeps its own bytes)."""
    return mavlink.MAVLink(None).parse_buffer(bytearray(data)) or []


@contextlib.contextmanager
def listener():
    """A UDP socket on loopback, standing for the ground station."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(3.0)
    try:
        yield sock
    finally:
        sock.close()


def receive(sock: socket.socket, count: int) -> list[bytes]:
    return [sock.recvfrom(65536)[0] for _ in range(count)]


def decode(datagrams: list[bytes]) -> list:
    mav = mavlink.MAVLink(None)
    out = []
    for d in datagrams:
        out.extend(mav.parse_buffer(bytearray(d)) or [])
    return out


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ---------------------------------------------------------------- forwarding


def test_forward_keeps_each_vessel_byte_identical():
    packets = {1: vessel_packets(1), 2: vessel_packets(2)}
    with listener() as sock:
        port = sock.getsockname()[1]
        with GroundStation(f"udpout:127.0.0.1:{port}") as gs:
            for a, b in zip(packets[1], packets[2], strict=True):  # interleaved, as on a shared radio
                for data in (a, b):
                    (msg,) = parsed(data)
                    assert gs.forward(msg)
            got = receive(sock, 6)
            assert gs.stats.forwarded == 6 and gs.stats.send_errors == 0
    sent = [p for pair in zip(packets[1], packets[2], strict=True) for p in pair]
    assert got == sent
    msgs = decode(got)
    assert [(m.get_srcSystem(), m.get_srcComponent()) for m in msgs] == [(1, 1), (2, 1)] * 3
    assert [m.get_seq() for m in msgs] == [mavlink.MAVLink(None).parse_buffer(bytearray(p))[0].get_seq()
                                           for p in sent]
    assert msgs[0].get_type() == "HEARTBEAT" and msgs[1].custom_mode == rover.RoverMode.GUIDED


def test_forward_skips_other_systems_and_garbage():
    with listener() as sock:
        port = sock.getsockname()[1]
        with GroundStation(f"udpout:127.0.0.1:{port}", sysids=[1, 2]) as gs:
            (stranger,) = parsed(vessel_packets(7, 1)[0])
            assert not gs.forward(stranger)
            assert not gs.forward(None)
            bad = mavlink.MAVLink_bad_data(bytearray(b"\x01\x02"), "garbage")
            assert not gs.forward(bad)
            (mine,) = parsed(vessel_packets(2, 1)[0])
            assert gs.forward(mine)
            assert receive(sock, 1) == [vessel_packets(2, 1)[0]]
            assert gs.stats.skipped == 3 and gs.stats.forwarded == 1


# ---------------------------------------------------------------- STATUSTEXT


def test_status_comes_from_the_vessels_companion_computer():
    with listener() as sock:
        port = sock.getsockname()[1]
        with GroundStation(f"udpout:127.0.0.1:{port}") as gs:
            assert gs.status(2, "USV2 GUIDED armed: target_reaching", Severity.NOTICE) == 1
            assert gs.status(2, "again") == 1
            assert gs.status(3, "USV3 HOLD disarmed: -", Severity.WARNING) == 1
            msgs = decode(receive(sock, 3))
    assert [m.get_type() for m in msgs] == ["STATUSTEXT"] * 3
    companion = MAV_COMP_ID_ONBOARD_COMPUTER
    assert [(m.get_srcSystem(), m.get_srcComponent()) for m in msgs] == [
        (2, companion), (2, companion), (3, companion)]
    assert msgs[0].text == "USV2 GUIDED armed: target_reaching" and msgs[0].severity == Severity.NOTICE
    assert [(m.id, m.chunk_seq) for m in msgs] == [(0, 0)] * 3
    # one sequence counter per system id, so the ground station counts no loss
    assert msgs[1].get_seq() == (msgs[0].get_seq() + 1) % 256
    assert msgs[2].severity == Severity.WARNING


def test_status_as_the_autopilot_when_asked():
    with listener() as sock:
        port = sock.getsockname()[1]
        with GroundStation(f"udpout:127.0.0.1:{port}", component=1) as gs:
            gs.status(1, "hello")
            (msg,) = decode(receive(sock, 1))
    assert (msg.get_srcSystem(), msg.get_srcComponent(), msg.text) == (1, 1, "hello")


def reassemble(msgs: list) -> dict[tuple[int, int], list[str]]:
    """Texts by (sysid, id), joined from their chunks as the ground stations do."""
    texts: dict[tuple[int, int], dict[int, str]] = {}
    for m in msgs:
        texts.setdefault((m.get_srcSystem(), m.id), {})[m.chunk_seq] = m.text
    return {key: "".join(chunks[k] for k in sorted(chunks)) for key, chunks in texts.items()}


def test_long_text_is_chunked_and_reassembles():
    long_a = "musv guiding: 2/3 GUIDED, lost USV3 | USV1 GUIDED armed: avoid_obstacle_1 avoid_usv_3 " \
             "target_reaching"
    exact = "x" * (2 * STATUSTEXT_LEN)
    with listener() as sock:
        port = sock.getsockname()[1]
        with GroundStation(f"udpout:127.0.0.1:{port}") as gs:
            assert gs.status(1, long_a) == 3
            assert gs.status(2, exact) == 3  # 50 + 50 + an empty chunk, its NUL ending the text
            msgs = decode(receive(sock, 6))
    first, second = msgs[:3], msgs[3:]
    assert [m.chunk_seq for m in first] == [0, 1, 2] and [m.chunk_seq for m in second] == [0, 1, 2]
    assert len({m.id for m in first}) == 1 and first[0].id != 0
    assert len({m.id for m in second}) == 1 and second[0].id not in (0, first[0].id)
    assert [len(m.text) for m in first] == [50, 50, len(long_a) - 100]
    assert second[2].text == ""
    assert reassemble(msgs) == {(1, first[0].id): long_a, (2, second[0].id): exact}


def test_chunks_follow_the_mavlink_rules():
    assert statustext_chunks("") == []
    assert statustext_chunks("a" * 50) == [b"a" * 50]
    assert statustext_chunks("a" * 51) == [b"a" * 50, b"a"]
    assert statustext_chunks("a" * 100) == [b"a" * 50, b"a" * 50, b""]
    cut = statustext_chunks("a" * 10_000)
    assert len(cut) == 16 and len(cut[-1]) == 49  # the last one keeps its NUL
    assert ascii_text("Bateau é\nß") == b"Bateau e ?"


def test_text_ids_skip_zero_when_they_wrap():
    class Sink:
        def __init__(self):
            self.data = []

        def write(self, buf):
            self.data.append(bytes(buf))

        def recv_msg(self):
            return None

        def close(self):
            pass

    sink = Sink()
    gs = GroundStation("udpout:127.0.0.1:9", connection=sink)
    gs._text_id = 65534
    ids = []
    for _ in range(3):
        gs.status(1, "y" * 60)
    for m in decode(sink.data):
        ids.append(m.id)
    assert ids == [65535, 65535, 1, 1, 2, 2]


# ---------------------------------------------------------------- send failures and the way back


def test_a_send_failure_never_raises():
    # nobody listens on the port: UDP does not tell, the call returns as usual
    port = free_udp_port()
    gs = GroundStation(f"udpout:127.0.0.1:{port}")
    (msg,) = parsed(vessel_packets(1, 1)[0])
    for _ in range(3):
        gs.forward(msg)
        gs.status(1, "nobody hears this " * 5)
    assert gs.poll() == []
    # a closed link: counted, not raised
    gs.close()
    assert not gs.forward(msg)
    assert gs.status(1, "closed") == 0
    assert gs.poll() == []
    assert gs.stats.send_errors == 2

    class Broken:
        def write(self, buf):
            raise OSError("network is unreachable")

        def recv_msg(self):
            raise OSError("connection reset")

        def close(self):
            raise OSError("already closed")

    broken = GroundStation("udpout:127.0.0.1:9", connection=Broken())
    assert not broken.forward(msg)
    assert broken.status(1, "x" * 120) == 0
    assert broken.poll() == []
    broken.close()
    assert broken.stats.send_errors == 4 and broken.stats.receive_errors == 1
    assert broken.stats.forwarded == 0 and broken.stats.texts == 0


def test_a_wrong_address_is_a_clear_error():
    with pytest.raises(GroundStationError, match="ground station"):
        GroundStation("nowhere:1")
    with pytest.raises(ValueError, match="component"):
        GroundStation("udpout:127.0.0.1:9", component=0, connection=object())


def test_what_the_ground_station_sends_is_read_and_dropped():
    with listener() as sock:
        port = sock.getsockname()[1]
        with GroundStation(f"udpout:127.0.0.1:{port}") as gs:
            gs.status(1, "hello")
            _, back = sock.recvfrom(65536)  # the bridge's socket, where the ground station answers
            qgc = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
            sock.sendto(bytes(qgc.heartbeat_encode(rover.MAV_TYPE_GCS, 8, 0, 0, 4).pack(qgc)), back)
            sock.sendto(bytes(qgc.param_request_list_encode(1, 1).pack(qgc)), back)
            got = []
            deadline = time.monotonic() + 3.0
            while len(got) < 2 and time.monotonic() < deadline:
                got.extend(gs.poll())
                time.sleep(0.01)
    assert [m.get_type() for m in got] == ["HEARTBEAT", "PARAM_REQUEST_LIST"]
    assert gs.stats.received == 2
    assert gs.stats.received_by_type == {"HEARTBEAT": 1, "PARAM_REQUEST_LIST": 1}


def test_udpin_answers_the_ground_station_once_heard_from():
    port = free_udp_port()
    with GroundStation(f"udpin:127.0.0.1:{port}") as gs, listener() as sock:
        gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        sock.sendto(bytes(gcs.heartbeat_encode(rover.MAV_TYPE_GCS, 8, 0, 0, 4).pack(gcs)),
                    ("127.0.0.1", port))
        deadline = time.monotonic() + 3.0
        while not gs.poll() and time.monotonic() < deadline:
            time.sleep(0.01)
        (msg,) = parsed(vessel_packets(1, 1)[0])
        gs.forward(msg)
        assert receive(sock, 1) == [vessel_packets(1, 1)[0]]


# ---------------------------------------------------------------- the status lines


def fleet(**changes) -> list[VesselStatus]:
    vessels = {
        1: VesselStatus("USV1", 1, "GUIDED", True, False, ("avoid_obstacle_1", "target_reaching")),
        2: VesselStatus("USV2", 2, "GUIDED", True, False, ("target_reaching",)),
        3: VesselStatus("USV3", 3, "HOLD", False, False, ()),
    }
    for key, value in changes.items():
        sysid = int(key[1:])
        vessels[sysid] = VesselStatus(**{**vessels[sysid].__dict__, **value})
    return list(vessels.values())


def test_compose_status_from_plain_data():
    lines = compose_status(fleet(), "guiding")
    assert lines.fleet == "musv guiding: 2/3 GUIDED, none lost"
    assert lines.vessels == {
        1: "USV1 GUIDED armed: avoid_obstacle_1 target_reaching",
        2: "USV2 GUIDED armed: target_reaching",
        3: "USV3 HOLD disarmed: -",
    }
    lost = compose_status(fleet(v2={"lost": True}))
    assert lost.fleet == "musv: 1/3 GUIDED, lost USV2"
    assert lost.vessels[2] == "USV2 LOST, last GUIDED armed: target_reaching"
    assert lost.summary(1) == ("musv: 1/3 GUIDED, lost USV2 | "
                               "USV1 GUIDED armed: avoid_obstacle_1 target_reaching")
    assert compose_status([]).fleet == "musv: 0/0 GUIDED, none lost"
    assert (mode_name(15), mode_name(4), mode_name(2), mode_name(None)) == ("GUIDED", "HOLD", "MODE2", "?")


def texts(lines) -> list[tuple[int, str, int]]:
    return [(line.sysid, line.text, line.severity) for line in lines]


def test_schedule_summary_then_changes_only():
    s = StatusSchedule(period_s=5.0, hold_s=2.0)
    first = s.update(0.0, fleet(), "guiding")
    summary = compose_status(fleet(), "guiding")
    assert texts(first) == [(k, summary.summary(k), Severity.INFO) for k in (1, 2, 3)]
    # nothing changed: nothing sent until the next summary
    for t in (0.5, 1.0, 4.5):
        assert s.update(t, fleet(), "guiding") == []
    # a mode change: at once, NOTICE, in the vessel's own name (and the GUIDED count moves)
    out = s.update(4.6, fleet(v3={"mode": "GUIDED", "armed": True}), "guiding")
    assert texts(out) == [
        (1, "musv guiding: 3/3 GUIDED, none lost", Severity.NOTICE),
        (2, "musv guiding: 3/3 GUIDED, none lost", Severity.NOTICE),
        (3, "musv guiding: 3/3 GUIDED, none lost", Severity.NOTICE),
        (3, "USV3 GUIDED armed: -", Severity.NOTICE),
    ]
    # the summary, every 5 s of session time
    now = fleet(v3={"mode": "GUIDED", "armed": True})
    out = s.update(5.0, now, "guiding")
    assert [line.sysid for line in out] == [1, 2, 3]
    assert all(line.severity == Severity.INFO and " | " in line.text for line in out)
    assert s.update(9.9, now, "guiding") == []
    assert len(s.update(10.0, now, "guiding")) == 3


def test_schedule_holds_behaviour_changes_and_ignores_flicker():
    s = StatusSchedule(period_s=100.0, hold_s=2.0)
    s.update(0.0, fleet())
    avoiding = fleet(v2={"behaviours": ("avoid_usv_1", "target_reaching")})
    assert s.update(1.0, avoiding) == []  # within the hold of the summary sent at 0 s
    assert s.update(1.5, fleet()) == []  # back as it was
    assert s.update(2.5, fleet()) == []  # ... so nothing to say once the hold is over
    assert s.update(3.0, avoiding) == texts_of(2, "USV2 GUIDED armed: avoid_usv_1 target_reaching",
                                                Severity.INFO)
    assert s.update(3.5, fleet()) == []  # held again
    assert s.update(5.0, fleet()) == texts_of(2, "USV2 GUIDED armed: target_reaching", Severity.INFO)


def texts_of(sysid, text, severity):
    from musv.bridges.mavlink.ground_station import StatusLine

    return [StatusLine(sysid, text, int(severity))]


def test_schedule_never_speaks_for_a_lost_vessel():
    s = StatusSchedule(period_s=5.0, hold_s=2.0)
    s.update(0.0, fleet(), "guiding")
    lost = fleet(v2={"lost": True})
    out = s.update(1.0, lost, "guiding")
    assert texts(out) == [(1, "musv guiding: 1/3 GUIDED, lost USV2", Severity.WARNING),
                          (3, "musv guiding: 1/3 GUIDED, lost USV2", Severity.WARNING)]
    # its summary goes to the others only
    out = s.update(5.0, lost, "guiding")
    assert [line.sysid for line in out] == [1, 3]
    # back: the fleet line (NOTICE) and its own line at once
    out = s.update(6.0, fleet(), "guiding")
    assert texts(out) == [(1, "musv guiding: 2/3 GUIDED, none lost", Severity.NOTICE),
                          (2, "musv guiding: 2/3 GUIDED, none lost", Severity.NOTICE),
                          (3, "musv guiding: 2/3 GUIDED, none lost", Severity.NOTICE),
                          (2, "USV2 GUIDED armed: target_reaching", Severity.NOTICE)]
    # every vessel lost: nothing to send it on
    assert s.update(7.0, [VesselStatus(**{**v.__dict__, "lost": True}) for v in fleet()], "guiding") == []


def test_summary_carries_the_severity_of_what_changed_with_it():
    s = StatusSchedule(period_s=5.0, hold_s=2.0)
    s.update(0.0, fleet())
    out = s.update(5.0, fleet(v1={"lost": True}))
    assert [(line.sysid, line.severity) for line in out] == [(2, Severity.WARNING), (3, Severity.WARNING)]
    out = s.update(10.0, fleet(v1={"lost": True}, v3={"mode": "MANUAL"}), "stopping")
    assert [(line.sysid, line.severity) for line in out] == [(2, Severity.NOTICE), (3, Severity.NOTICE)]


def test_schedule_checks_its_settings():
    with pytest.raises(ValueError, match="period_s"):
        StatusSchedule(period_s=0.0)
    with pytest.raises(ValueError, match="hold_s"):
        StatusSchedule(hold_s=float("nan"))


def test_schedule_and_link_together():
    s = StatusSchedule()
    with listener() as sock:
        port = sock.getsockname()[1]
        with GroundStation(f"udpout:127.0.0.1:{port}") as gs:
            sent = gs.send_lines(s.update(0.0, fleet(), "guiding"))
            msgs = decode(receive(sock, sent))
    assert sent == sum(len(statustext_chunks(compose_status(fleet(), "guiding").summary(k)))
                       for k in (1, 2, 3))
    assert sorted(reassemble(msgs).values()) == sorted(
        compose_status(fleet(), "guiding").summary(k) for k in (1, 2, 3))


# ---------------------------------------------------------------- MAVProxy, for real


def mavproxy_command() -> list[str] | None:
    path = Path(sys.executable).with_name("mavproxy.py")
    if not path.exists():
        found = shutil.which("mavproxy.py")
        if found is None:
            return None
        path = Path(found)
    return [sys.executable, str(path)]


@pytest.mark.skipif(mavproxy_command() is None, reason="MAVProxy is not installed")
def test_mavproxy_sees_both_vessels_and_the_bridges_text(tmp_path):
    # MAVProxy prints the STATUSTEXT of its primary vehicle only, matching system and component:
    # target_component 0 takes every component of system 1, the companion computer's (191) included.
    port = free_udp_port()
    cmd = [*mavproxy_command(), f"--master=udpin:127.0.0.1:{port}", "--daemon", "--nowait", "--no-state",
           "--default-modules=link", "--target-system=1", "--target-component=0"]
    env = {**os.environ, "HOME": str(tmp_path), "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, cwd=tmp_path, env=env)
    lines: queue.Queue[str] = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout], daemon=True)
    reader.start()
    text = "musv guiding: 2/2 GUIDED, none lost | USV1 GUIDED armed: avoid_usv_2 target_reaching"
    wanted = {"Detected vehicle 1:1", "Detected vehicle 2:1", f"AP: {text}"}
    seen: list[str] = []
    try:
        with GroundStation(f"udpout:127.0.0.1:{port}", sysids=[1, 2]) as gs:
            deadline = time.monotonic() + 60.0
            while wanted and time.monotonic() < deadline:
                for sysid in (1, 2):
                    for data in vessel_packets(sysid, 2):
                        for msg in parsed(data):
                            gs.forward(msg)
                gs.status(1, text)
                gs.poll()
                end = time.monotonic() + 0.3
                while time.monotonic() < end:
                    try:
                        line = lines.get(timeout=0.05).strip()
                    except queue.Empty:
                        continue
                    seen.append(line)
                    wanted = {w for w in wanted if not line.startswith(w)}
    finally:
        stop_process(proc)
    assert not wanted, f"MAVProxy printed {seen}"
