"""``musv live``'s core without sockets: clamping, staleness, message conversion, the closed loop.

The closed-loop tests run :class:`musv.bridges.mavlink.live.Bridge` against
:class:`musv.bridges.mavlink.vessel_sim.VesselSim` cores on one simulated clock
(``live_support.closed_loop``), every message through the MAVLink wire format.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

os.environ.setdefault("MAVLINK20", "1")
pytest.importorskip("pymavlink")

from live_support import (  # noqa: E402
    SimConnection,
    closed_loop,
    old_velocity_yaw_message,
    rover_sims,
    short_scenario,
    with_target,
)
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from musv.bridges.mavlink import rover  # noqa: E402
from musv.bridges.mavlink.geo import GeoOrigin  # noqa: E402
from musv.bridges.mavlink.live import (  # noqa: E402
    REBOOT_CONFIRM,
    Bridge,
    FleetView,
    LiveError,
    Telemetry,
    accept_position,
    check_live,
    clamp_command,
    command_message,
    full_label,
    level_key,
    local_from_message,
    lost_after,
    lost_obstacle,
    lost_radius,
    position_period,
    quaternion_from_yaw,
    stop_command,
    thrust_function,
    unseen_closing,
    update_lost,
    view_scenario,
    wrap_yaw,
)
from musv.bridges.mavlink.session import _Link, _Session  # noqa: E402
from musv.bridges.mavlink.vessel_sim import VesselSim, VesselSimConfig  # noqa: E402
from musv.cli import main  # noqa: E402
from musv.dynamics import NomotoParams, speed_map  # noqa: E402
from musv.exceptions import ScenarioError  # noqa: E402
from musv.log import SimLog  # noqa: E402
from musv.metrics import compute_metrics  # noqa: E402
from musv.scenario import load_scenario, parse_scenario  # noqa: E402
from musv.scenario.schema import LiveSpec  # noqa: E402
from musv.simulate import simulate  # noqa: E402

finite = st.floats(allow_nan=True, allow_infinity=True, width=64)


# ---------------------------------------------------------------- commands


@given(heading=finite, speed=finite, v_max=st.floats(0.01, 5.0), thrust_scale=finite)
def test_every_command_lies_within_the_limits(heading: float, speed: float, v_max: float,
                                              thrust_scale: float) -> None:
    cmd = clamp_command(0, heading, speed, v_max, fallback_heading=0.3,
                        thrust_of=lambda s: s * thrust_scale)
    assert 0.0 <= cmd.speed <= v_max
    assert -math.pi <= cmd.heading < math.pi
    assert 0.0 <= cmd.thrust <= 1.0
    if not (math.isfinite(heading) and math.isfinite(speed)):
        assert cmd.stop and cmd.speed == 0.0 and cmd.heading == pytest.approx(0.3)


def test_clamping_keeps_what_is_within_and_cuts_what_is_not() -> None:
    assert clamp_command(1, 0.5, 0.7, 1.0, fallback_heading=0.0).speed == pytest.approx(0.7)
    assert clamp_command(1, 0.5, 3.0, 1.0, fallback_heading=0.0).speed == 1.0
    assert clamp_command(1, 0.5, -0.2, 1.0, fallback_heading=0.0).speed == 0.0
    assert clamp_command(1, math.pi, 0.5, 1.0, fallback_heading=0.0).heading == pytest.approx(-math.pi)
    assert clamp_command(1, 3 * math.pi / 2, 0.5, 1.0, fallback_heading=0.0).heading == pytest.approx(
        -math.pi / 2)
    assert wrap_yaw(-math.pi) == pytest.approx(-math.pi)
    stop = stop_command(2, 7.0)
    assert stop.stop and stop.speed == 0.0 and stop.thrust == 0.0 and stop.heading == pytest.approx(
        wrap_yaw(7.0))


def test_velocity_command_message_is_what_rover_takes_in_guided() -> None:
    cmd = clamp_command(0, math.radians(150), 0.8, 1.0, fallback_heading=0.0)
    msg = command_message(mavlink, cmd, "velocity", 3, 1, 1234)
    assert msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert (msg.target_system, msg.target_component) == (3, 1)
    assert msg.coordinate_frame == rover.MAV_FRAME_LOCAL_NED
    # Velocity only: no yaw, so Rover's speed_dir stays +1 whatever the sign of vx.
    assert msg.type_mask == rover.TYPE_MASK_VELOCITY == 0x0DC7
    assert math.hypot(msg.vx, msg.vy) == pytest.approx(0.8)
    assert math.atan2(msg.vy, msg.vx) == pytest.approx(math.radians(150))
    # A stop has no direction: zero velocity with the yaw, and vx = 0 is not negative.
    stop = command_message(mavlink, stop_command(0, math.radians(-170)), "velocity", 3, 1, 1234)
    assert stop.type_mask == rover.TYPE_MASK_VELOCITY_YAW == 0x09C7
    assert (stop.vx, stop.vy) == (0.0, 0.0) and stop.yaw == pytest.approx(math.radians(-170))


def _as_rover_takes_it(msg, heading: float) -> tuple[float, float]:  # noqa: ANN001
    """(heading applied [rad], speed applied [m/s], negative astern) by a VesselSim headed ``heading``."""
    sim = VesselSim(VesselSimConfig(start_heading=heading, initial_mode=rover.RoverMode.GUIDED))
    sim.handle(mavlink.MAVLink_command_long_message(1, 1, rover.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                    1, 0, 0, 0, 0, 0, 0), 0.0)
    sender = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    sim.handle(mavlink.MAVLink(None).parse_char(bytearray(msg.pack(sender))), 0.0)
    rec = sim.commands[-1]
    assert rec.accepted, rec.reason
    return rec.heading_applied, rec.speed_applied


@pytest.mark.parametrize("kind", ["velocity", "attitude"])
def test_every_planned_heading_is_sailed_ahead(kind: str) -> None:
    """Each command form, read by Rover's rules (musv vessel-sim's), over every heading:
    the heading applied is the one planned and the speed is ahead (>= 0)."""
    for heading in np.radians(np.arange(-180.0, 180.0, 7.5)):
        cmd = clamp_command(0, heading, 0.8, 1.0, fallback_heading=0.0, thrust_of=lambda s: s)
        applied, speed = _as_rover_takes_it(command_message(mavlink, cmd, kind, 1, 1, 0), heading)
        assert abs(math.remainder(applied - cmd.heading, 2 * math.pi)) < 1e-6
        assert speed > 0.0, (math.degrees(heading), speed)


def test_the_old_velocity_and_yaw_form_is_astern_beyond_90_degrees_from_north() -> None:
    """Velocity along the heading with the yaw (0x09C7), as musv live sent it: Rover's
    speed_dir = -1 exactly when cos(heading) < 0."""
    for heading in np.radians(np.arange(-180.0, 180.0, 7.5)):
        vn, ve = 0.8 * math.cos(heading), 0.8 * math.sin(heading)
        msg = mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, rover.MAV_FRAME_LOCAL_NED, rover.TYPE_MASK_VELOCITY_YAW, 0, 0, 0, vn, ve, 0,
            0, 0, 0, heading, 0)
        _, speed = _as_rover_takes_it(msg, heading)
        assert (speed < 0.0) == (math.cos(heading) < -1e-9), (math.degrees(heading), speed)


def test_attitude_command_message_carries_the_heading_in_its_quaternion() -> None:
    for yaw in (-3.0, -1.0, 0.0, 0.4, 2.9):
        w, x, y, z = quaternion_from_yaw(yaw)
        # The yaw of a quaternion as ArduPilot (and musv vessel-sim) reads it.
        assert math.atan2(2 * (w * z + x * y), w * w + x * x - y * y - z * z) == pytest.approx(yaw)
    cmd = clamp_command(0, 1.0, 0.5, 1.0, fallback_heading=0.0, thrust_of=lambda s: s / 1.0)
    msg = command_message(mavlink, cmd, "attitude", 2, 1, 0)
    assert msg.get_type() == "SET_ATTITUDE_TARGET" and msg.type_mask == rover.TYPE_MASK_ATTITUDE_THRUST
    assert msg.thrust == pytest.approx(0.5)


def test_thrust_maps(tmp_path: Path) -> None:
    s = short_scenario(tmp_path)
    rover_map = thrust_function(LiveSpec(command="attitude"), s, 0)
    assert rover_map(0.5) == pytest.approx(0.5)  # v_max 1 m/s is the cruise speed
    assert thrust_function(LiveSpec(command="attitude", cruise_speed=2.0), s, 0)(0.5) == pytest.approx(0.25)
    nomoto = thrust_function(LiveSpec(command="attitude", thrust_map="nomoto"), s, 0)
    p = NomotoParams()
    assert nomoto(0.0) == 0.0
    assert nomoto(float(p.max_speed)) == pytest.approx(1.0)
    thrust = nomoto(0.6)  # the voltage share whose speed, on the speed map, is 0.6 m/s
    volts = p.voltage_min + thrust * (p.voltage_max - p.voltage_min)
    assert float(speed_map(p, volts)) == pytest.approx(0.6)


# ---------------------------------------------------------------- telemetry and staleness


def test_positions_are_refused_when_not_finite_or_out_of_order_and_a_reboot_is_taken() -> None:
    tel = Telemetry(name="USV1", sysid=1)
    assert accept_position(tel, 1.0, 2.0, 0.5, 0.0, 1000, now=1.0) is None
    assert "non-finite" in accept_position(tel, math.nan, 2.0, 0.5, 0.0, 1100, now=1.1)
    assert "older" in accept_position(tel, 3.0, 2.0, 0.5, 0.0, 900, now=1.2)
    assert "older" in accept_position(tel, 3.0, 2.0, 0.5, 0.0, 1000, now=1.2)  # repeated
    assert tel.position.tolist() == [1.0, 2.0] and tel.position_at == 1.0
    # A rebooted autopilot: its clock restarts near zero and goes on, packet after packet.
    tel.boot_ms = 50_000
    assert "far behind" in accept_position(tel, 5.0, 6.0, 0.0, 0.0, 10, now=2.0, seq=3)
    assert "far behind" in accept_position(tel, 5.0, 6.5, 0.0, 0.0, 260, now=2.25, seq=9)
    assert tel.position.tolist() == [1.0, 2.0] and tel.reboots == 0
    assert accept_position(tel, 5.0, 7.0, 0.0, 0.0, 510, now=2.5, seq=14) is None
    assert tel.position.tolist() == [5.0, 7.0] and tel.reboots == 1 and tel.boot_ms == 510
    assert accept_position(tel, 5.0, 7.5, 0.0, 0.0, 760, now=2.75, seq=20) is None


def test_replayed_positions_are_not_taken_for_a_reboot() -> None:
    tel = Telemetry(name="USV1", sysid=1)
    for k in range(4):
        assert accept_position(tel, 100.0 + k, 0.0, 1.0, 0.0, 600_000 + 250 * k, now=600.0 + 0.25 * k,
                               seq=k * 5) is None
    # Old packets of this boot, far into it: replayed, never a reboot.
    assert "replayed" in accept_position(tel, 0.0, 0.0, 0.0, 0.0, 400_000, now=601.0, seq=200)
    # Old packets from early in this boot, one by one: each time the live clock goes on.
    for k in range(5):
        assert "far behind" in accept_position(tel, 0.0, 0.0, 0.0, 0.0, 1000 + 250 * k,
                                               now=601.0 + 0.5 * k, seq=100 + k)
        assert accept_position(tel, 104.0 + k, 0.0, 1.0, 0.0, 601_000 + 500 * k,
                               now=601.1 + 0.5 * k, seq=20 + 5 * k) is None
    # A burst of them, in order, arriving at once: old packets, not a clock going on.
    for k in range(REBOOT_CONFIRM + 2):
        assert "far behind" in accept_position(tel, 0.0, 0.0, 0.0, 0.0, 1000 + 250 * k, now=604.0,
                                               seq=(100 + k) % 256)
    # Out of sequence (the packet counter jumps back), though on time.
    tel.reboot_run.clear()
    for k, seq in enumerate((50, 40, 30, 20)):
        assert "far behind" in accept_position(tel, 0.0, 0.0, 0.0, 0.0, 1000 + 250 * k,
                                               now=605.0 + 0.25 * k, seq=seq)
    assert tel.reboots == 0 and tel.position.tolist() == [108.0, 0.0]


def test_staleness_rule_lost_then_back_after_fresh_samples() -> None:
    cfg = LiveSpec(stale_after=3.0, fresh_samples=3)
    tel = Telemetry(name="USV2", sysid=2)
    accept_position(tel, 0.0, 0.0, 0.8, 0.6, 0, now=0.0)
    assert update_lost(tel, 2.9, cfg) is None and not tel.lost
    assert "lost" in update_lost(tel, 3.1, cfg) and tel.lost
    # Its radius: the safe distance plus its last speed (1 m/s) times the age, capped.
    assert lost_radius(tel, 4.0, 2.0, horizon=5.0) == pytest.approx(2.0 + 1.0 * 4.0)
    assert lost_radius(tel, 60.0, 2.0, horizon=5.0) == pytest.approx(7.0)
    obstacle = lost_obstacle(tel, 4.0, 2.0, 5.0)
    assert obstacle.centre == (0.0, 0.0) and obstacle.radius == pytest.approx(6.0)
    assert obstacle.influence_radius == pytest.approx(0.2 * 6.0)
    for k in range(2):
        accept_position(tel, 1.0, 0.0, 0.0, 0.0, 10_000 + k, now=10.0 + k)
        assert update_lost(tel, 10.0 + k, cfg) is None and tel.lost  # back, not yet trusted
    accept_position(tel, 1.0, 0.0, 0.0, 0.0, 10_002, now=12.0)
    assert "rejoins" in update_lost(tel, 12.0, cfg) and not tel.lost


def test_a_vessel_is_lost_after_missing_a_few_of_its_own_position_periods() -> None:
    """At 4 Hz, 5 missed positions: lost after 1.25 s of silence, not 3 s; at 0.5 Hz, 5 periods
    would be 10 s, so stale_after (3 s) bounds it; until the rate is known, stale_after; with
    lost_after_missed = 0, stale_after only; never sooner than the guidance period."""
    cfg = LiveSpec(stale_after=3.0, lost_after_missed=5)

    def streamed(hz: float, n: int) -> Telemetry:
        tel = Telemetry(name="USV1", sysid=1)
        for k in range(n):
            accept_position(tel, 0.0, 0.0, 1.0, 0.0, 1000 + int(k * 1000 / hz), now=k / hz)
        return tel

    fast, slow, new = streamed(4.0, 20), streamed(0.5, 20), streamed(4.0, 3)
    assert position_period(fast) == pytest.approx(0.25) and position_period(new) is None
    # The rate is the vessel's (time_boot_ms): positions that reach the bridge together
    # (latency, a busy loop), or with one lost between, do not change it.
    bunched = Telemetry(name="USV1", sysid=1)
    for k in [*range(10), *range(11, 20)]:
        accept_position(bunched, 0.0, 0.0, 1.0, 0.0, 1000 + 250 * k, now=float(k // 4))
    assert position_period(bunched) == pytest.approx(0.25)
    assert lost_after(fast, cfg) == pytest.approx(1.25)
    assert lost_after(slow, cfg) == 3.0 and lost_after(new, cfg) == 3.0
    assert lost_after(fast, replace(cfg, lost_after_missed=0)) == 3.0
    assert lost_after(streamed(50.0, 20), cfg, period=0.5) == 0.5
    last = 19 / 4.0
    assert update_lost(fast, last + 1.2, cfg) is None and not fast.lost
    text = update_lost(fast, last + 1.3, cfg)
    assert fast.lost and "lost: no position for 1.3 s (5 of its 4 Hz positions missed)" in text
    # Until it is seen lost, the others plan on its last position: two vessels of 1 m/s close
    # by at most (1 + 1) m/s x (1.25 s + one 0.5 s period) unseen.
    assert unseen_closing(1.25, 1.0, 1.0, 0.5) == pytest.approx(3.5)


def test_global_position_is_projected_into_the_scenario_frame() -> None:
    origin = GeoOrigin(47.0, 8.0, 400.0)
    cfg = LiveSpec(position="global", origin=(47.0, 8.0, 400.0))
    for north, east in ((0.0, 0.0), (400.0, 300.0), (-1234.5, 987.6)):
        lat, lon = origin.to_geodetic(north, east)
        msg = mavlink.MAVLink_global_position_int_message(
            5000, int(round(lat * 1e7)), int(round(lon * 1e7)), 400_000, 0, 80, -60, 0, 9000)
        n, e, vn, ve, boot = local_from_message(msg, cfg)
        # 1e-7 deg is 1.1 cm of latitude: the wire's resolution.
        assert (n, e) == pytest.approx((north, east), abs=0.02)
        assert (vn, ve, boot) == pytest.approx((0.8, -0.6, 5000))
    local = mavlink.MAVLink_local_position_ned_message(10, 1.0, 2.0, 0.0, 0.1, 0.2, 0.0)
    assert local_from_message(local, cfg) is None  # only the configured source is read
    with pytest.raises(LiveError, match="origin"):
        check_live(LiveSpec(position="global"))


def _heartbeat(mode: int = rover.RoverMode.GUIDED, armed: bool = True,
               kind: int = rover.MAV_TYPE_SURFACE_BOAT):
    base = rover.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (rover.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return mavlink.MAVLink_heartbeat_message(kind, rover.MAV_AUTOPILOT_ARDUPILOTMEGA, base, int(mode),
                                             rover.MAV_STATE_ACTIVE, 3)


def _from(msg, sysid: int):
    """``msg`` as received from system ``sysid`` (through the wire format)."""
    sender = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    receiver = mavlink.MAVLink(None)
    return receiver.parse_char(bytearray(msg.pack(sender)))


def test_the_bridge_ignores_what_is_malformed_unexpected_or_from_another_system(tmp_path: Path) -> None:
    s = short_scenario(tmp_path)
    bridge = Bridge(s, LiveSpec())
    nan_position = mavlink.MAVLink_local_position_ned_message(10, math.nan, 2.0, 0.0, 0.1, 0.2, 0.0)
    good = mavlink.MAVLink_local_position_ned_message(20, 1.0, 2.0, 0.0, 0.1, 0.2, 0.0)
    nan_attitude = mavlink.MAVLink_attitude_message(30, 0.0, 0.0, math.inf, 0.0, 0.0, 0.0)
    garbage = mavlink.MAVLink(None)
    garbage.robust_parsing = True
    bad = garbage.parse_char(bytearray(b"\xfd\x09\x00\x00\x00\x01\x01\x00\x00\x00" + bytes(11)))
    for msg, link in [(None, None), ("text", (0,)), (bad, (0,)), (_from(good, 42), (0,)),
                      (_from(good, 2), (0,)), (_from(nan_position, 1), (0,)),
                      (_from(nan_attitude, 1), (0,)), (_from(_heartbeat(kind=rover.MAV_TYPE_GCS), 1), (0,))]:
        bridge.handle(msg, 1.0, link)
    tel = bridge.telemetry[0]
    assert tel.position is None and tel.heading is None and tel.heartbeat_at is None
    assert sum(bridge.ignored.values()) == 7
    assert any("system 42" in r for r in bridge.ignored) and any("system 2" in r for r in bridge.ignored)
    assert any("non-finite position" in r for r in bridge.ignored)
    bridge.handle(_from(good, 1), 1.0, (0,))
    bridge.handle(_from(_heartbeat(), 1), 1.0, (0,))
    assert tel.position.tolist() == [1.0, 2.0] and tel.heartbeat_at == 1.0 and tel.armed
    with pytest.raises(LiveError, match="cannot start"):
        bridge.start(1.0)


@given(st.integers(min_value=1, max_value=700))
def test_the_step_record_holds_every_row_and_a_snapshot_does_not_change(n: int) -> None:
    from musv.bridges.mavlink.live import StepRecord

    rng = np.random.default_rng(n)
    rows = [{"a": rng.normal(size=(3, 2)), "b": np.asarray(float(k))} for k in range(n)]
    record = StepRecord(("a", "b"))
    for row in rows[: n // 2]:
        record.append(row)
    early = record.snapshot() if n // 2 else None
    for row in rows[n // 2:]:
        record.append(row)
    arrays = record.snapshot().arrays()
    assert record.n == n and float(record.last["b"]) == n - 1
    np.testing.assert_array_equal(arrays["a"], np.stack([r["a"] for r in rows]))
    np.testing.assert_array_equal(arrays["b"], np.arange(n, dtype=float))
    if early is not None:
        np.testing.assert_array_equal(early.arrays()["b"], np.arange(n // 2, dtype=float))


def test_a_second_sender_of_a_vessels_system_id_is_refused(tmp_path: Path) -> None:
    """Messages of system 1 from a second UDP peer are not USV1's: ignored and counted; its
    HEARTBEAT is reported as a duplicate id; a ground station's is not; a sender silent past
    stale_after hands over to a new one (a restarted radio on another port)."""
    s = short_scenario(tmp_path)
    bridge = Bridge(s, LiveSpec())
    a, b, gcs = ("127.0.0.1", 40001), ("127.0.0.1", 40002), ("127.0.0.1", 14550)
    pos = mavlink.MAVLink_local_position_ned_message
    bridge.handle(_from(_heartbeat(), 1), 1.0, (0,), a)
    bridge.handle(_from(pos(100, 1.0, 2.0, 0.0, 0.0, 0.0, 0.0), 1), 1.0, (0,), a)
    bridge.handle(_from(_heartbeat(kind=rover.MAV_TYPE_GCS), 1), 1.1, (0,), gcs)
    assert bridge.duplicates() == []
    bridge.handle(_from(pos(200, 50.0, 60.0, 0.0, 0.0, 0.0, 0.0), 1), 1.2, (0,), b)
    assert bridge.duplicates() == []  # a position alone claims no vehicle, but is not taken
    bridge.handle(_from(_heartbeat(), 1), 1.3, (0,), b)
    tel = bridge.telemetry[0]
    assert tel.position.tolist() == [1.0, 2.0] and tel.boot_ms == 100
    assert bridge.duplicates() == ["USV1: 2 vehicles send heartbeats as system 1 (127.0.0.1:40001, "
                                   "127.0.0.1:40002): give each boat its own SYSID_THISMAV"]
    assert sum(n for r, n in tel.ignored.items() if "duplicate system id" in r) == 2
    assert any("warning: USV1: 2 vehicles" in text for _, text in bridge.events)
    # USV2's own sender is not affected.
    bridge.handle(_from(pos(100, 5.0, 6.0, 0.0, 0.0, 0.0, 0.0), 2), 1.3, (1,), b)
    assert bridge.telemetry[1].position.tolist() == [5.0, 6.0]
    # a silent for longer than stale_after (3 s): b's messages are now USV1's.
    bridge.handle(_from(pos(5000, 7.0, 8.0, 0.0, 0.0, 0.0, 0.0), 1), 1.0 + 3.5, (0,), b)
    assert tel.source == b and tel.position.tolist() == [7.0, 8.0]
    assert any("now heard from 127.0.0.1:40002" in text for _, text in bridge.events)


def test_two_vehicles_with_one_system_id_on_a_link_stop_the_start(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture) -> None:
    import socket
    import threading

    from live_support import free_udp_port

    path = _scenario_text(tmp_path, "")
    ports = [free_udp_port(), free_udp_port()]
    senders = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    for sock in senders:
        sock.bind(("127.0.0.1", 0))
    stop = threading.Event()

    def beat() -> None:
        frame = bytes(_heartbeat().pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1)))
        while not stop.is_set():
            for sock in senders:
                sock.sendto(frame, ("127.0.0.1", ports[0]))
            stop.wait(0.05)

    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    try:
        code = main(["live", str(path), "--out", str(tmp_path / "out"), "--wait", "20",
                     *[a for p in ports for a in ("--connect", f"udpin:127.0.0.1:{p}")]])
    finally:
        stop.set()
        thread.join(timeout=5)
    err = capsys.readouterr().err.strip()
    first, second = (f"127.0.0.1:{sock.getsockname()[1]}" for sock in senders)
    for sock in senders:
        sock.close()
    assert code == 2 and "\n" not in err, err
    assert err.startswith("musv: error: live: cannot start: USV1: 2 vehicles send heartbeats as system 1")
    assert first in err and second in err and "SYSID_THISMAV" in err


# ---------------------------------------------------------------- the fleet the guidance sees


def test_a_lost_vessel_leaves_the_formation_and_becomes_an_obstacle(tmp_path: Path) -> None:
    s = short_scenario(tmp_path)
    view = FleetView(members=(0, 1, 3, 4), lost=(2,))
    tel = Telemetry(name="USV3", sysid=3)
    accept_position(tel, 50.0, 40.0, 1.0, 0.0, 0, now=0.0)
    obstacle = lost_obstacle(tel, 4.0, 2.0, 5.0)
    sub = view_scenario(s, view, (obstacle,))
    assert [v.name for v in sub.vessels] == ["USV1", "USV2", "USV4", "USV5"]
    assert sub.obstacles == (*s.obstacles, obstacle)
    # The members keep their slots: the same offsets between them, re-centred.
    full = s.slot_offsets()[[0, 1, 3, 4]]
    assert np.allclose(sub.slot_offsets(), full - full.mean(axis=0))
    assert view_scenario(s, FleetView(members=(0, 1, 2, 3, 4)), ()) is s
    # Levels of the view's stack map to the full fleet's log columns.
    assert full_label(level_key("avoid_obstacle_1", view, 1)) == "avoid_obstacle_1"
    assert full_label(level_key("avoid_obstacle_2", view, 1)) == "avoid_usv_3"  # the lost vessel
    assert full_label(level_key("avoid_usv_3", view, 1)) == "avoid_usv_4"
    assert full_label(level_key("formation", view, 1)) == "formation"


# ---------------------------------------------------------------- closed loop, in one process


def test_closed_loop_matches_the_offline_simulation(tmp_path: Path) -> None:
    """The bridge at 2 Hz on five simulated Rovers, against ``musv.simulate`` at 10 Hz.

    Tolerances as docs/live.md states them for the loopback test.
    """
    s = short_scenario(tmp_path)
    offline = compute_metrics(simulate(s))
    result = closed_loop(s, LiveSpec(), t_end=1000.0)
    log = result.bridge.session_log()
    live = compute_metrics(log)
    assert log.completed and result.bridge.done
    assert live.sailing_time_s == pytest.approx(offline.sailing_time_s, rel=0.05)
    assert live.formation_rms_error_m == pytest.approx(offline.formation_rms_error_m, rel=0.10)
    assert live.min_inter_vessel_distance_m == pytest.approx(offline.min_inter_vessel_distance_m, abs=0.5)
    assert live.min_obstacle_clearance_m == pytest.approx(offline.min_obstacle_clearance_m, abs=0.5)
    assert live.speed_bound_violations == 0
    for sim in result.sims:
        for r in sim.commands:
            assert r.accepted and 0.0 <= r.speed_requested <= 1.0 + 1e-6
    # The session log is musv run's format.
    log.save(tmp_path / "session")
    again = SimLog.load(tmp_path / "session")
    assert again.model == "live" and again.n_steps == log.n_steps
    assert compute_metrics(again).sailing_time_s == live.sailing_time_s


def _southward(tmp_path: Path):  # noqa: ANN202
    """The short nominal case with the target 200 m south of the fleet: headings near 180 deg."""
    s = short_scenario(tmp_path)
    centre = s.initial_positions().mean(axis=0)
    return with_target(s, (float(centre[0]) - 200.0, float(centre[1])))


def test_a_southward_mission_is_sailed_ahead(tmp_path: Path) -> None:
    """Every boat sails forward all the way south: no control cycle of any simulator astern."""
    s = _southward(tmp_path)
    result = closed_loop(s, s.live, t_end=600.0)  # arrives at about 420 s
    assert result.bridge.done
    # The case at stake: most of the way, the planned heading is more than 90 deg from north
    # (vx < 0), where the old form went astern.
    moving = [c for tick in result.commands for c in tick if c.speed > 0.1]
    assert np.mean([math.cos(c.heading) < 0.0 for c in moving]) > 0.8
    for sim, v in zip(result.sims, s.vessels, strict=True):
        speeds = np.array([a.speed for a in sim.actuators])
        assert speeds.min() >= 0.0, speeds.min()  # never astern
        assert sim.position[0] < v.position[0] - 150.0  # and it did sail south


def test_the_old_velocity_and_yaw_form_sails_a_southward_mission_astern(tmp_path: Path) -> None:
    """The same mission with the old 0x09C7 form: Rover's vx < 0 rule sends every boat astern,
    its bow south, and it makes way north, away from its goal."""
    s = _southward(tmp_path)
    result = closed_loop(s, s.live, t_end=60.0, message=old_velocity_yaw_message)
    goals = result.bridge._plan.goals  # noqa: SLF001 - the slots being sailed to
    for i, sim in enumerate(result.sims):
        late = [a for a in sim.actuators if a.t >= 20.0]
        astern = np.mean([a.speed < 0.0 for a in late])
        assert astern > 0.9, (sim.config.sysid, astern)
        assert min(a.speed for a in late) < -0.5
        start = np.array([s.vessels[i].position])
        assert np.linalg.norm(np.array(sim.position) - goals[i]) > np.linalg.norm(start - goals[i]) + 10.0


def test_a_silent_vessel_is_avoided_stopped_when_back_and_rejoins(tmp_path: Path) -> None:
    """USV 3's link is dead from 100 s to 200 s: it coasts until Rover's guided timeout, then
    stops; USV 2, sailing behind it, keeps clear of it; back, it is stopped until three fresh
    positions have come in, then rejoins, and every vessel arrives."""
    s = short_scenario(tmp_path)
    dead = (100.0, 200.0)
    seen: list[tuple[float, list]] = []

    def on_tick(bridge: Bridge, t: float) -> None:
        seen.append((t, [tel.lost for tel in bridge.telemetry]))

    result = closed_loop(s, LiveSpec(), t_end=1000.0, link_up=lambda i, t: i != 2 or not (
        dead[0] <= t < dead[1]), on_tick=on_tick)
    bridge = result.bridge
    log = bridge.session_log()
    assert bridge.done and log.completed  # every vessel, USV 3 too, arrived
    events = log.meta["live"]["lost_events"]
    assert [(e["vessel"], e["lost"]) for e in events] == [("USV3", True), ("USV3", False)]
    lost_at, back_at = events[0]["t"], events[1]["t"]
    # Positions at 4 Hz, lost after 8 missed (2 s), seen at the next 2 Hz step.
    assert dead[0] + 1.75 < lost_at <= dead[0] + 2.0 + 0.5
    assert dead[1] < back_at <= dead[1] + 1.5  # three positions at 4 Hz
    # While lost, the others keep clear of where it really was.
    sim3 = {round(a.t, 1): (a.north, a.east) for a in result.sims[2].actuators}
    for i in (0, 1, 3, 4):
        for a in result.sims[i].actuators:
            if lost_at <= a.t <= back_at:
                p3 = sim3[round(a.t, 1)]
                assert math.hypot(a.north - p3[0], a.east - p3[1]) > 2.0 + 0.5
    # USV 2 sails behind USV 3 and is the one that had to avoid it.
    usv3 = log.labels.index("avoid_usv_3")
    k = (log.time >= lost_at) & (log.time < back_at)
    assert log.active[k, 1, usv3].any()
    # Back on the link but not yet trusted: only stops.
    back_cmds = [r for r in result.sims[2].commands if dead[1] <= r.t < back_at]
    assert back_cmds and all(r.speed_requested == 0.0 for r in back_cmds)


def test_every_vessel_silent_at_once_is_stopped_waited_for_and_the_mission_completes(
        tmp_path: Path) -> None:
    """Every link dead from 100 s to 105 s (as if every simulator were paused): the guidance has
    no vessel to plan for, so every vessel gets stops until it is back (it used to end in
    ``ValueError: matmul`` building a guidance of no vessel); then every vessel arrives."""
    s = short_scenario(tmp_path)
    dead = (100.0, 105.0)
    seen: list[list[bool]] = []  # per tick, which vessels were lost

    def on_tick(bridge: Bridge, t: float) -> None:
        seen.append([tel.lost for tel in bridge.telemetry])

    result = closed_loop(s, LiveSpec(), t_end=1000.0, link_up=lambda i, t: not (dead[0] <= t < dead[1]),
                         on_tick=on_tick)
    bridge = result.bridge
    log = bridge.session_log()
    assert bridge.done and log.completed
    events = log.meta["live"]["lost_events"]
    assert sorted(e["vessel"] for e in events if e["lost"]) == [v.name for v in s.vessels]
    assert sorted(e["vessel"] for e in events if not e["lost"]) == [v.name for v in s.vessels]
    all_lost = [cmds for lost, cmds in zip(seen, result.commands, strict=True) if all(lost)]
    assert all_lost, "no tick saw every vessel lost"
    assert all(c.stop and c.speed == 0.0 for cmds in all_lost for c in cmds)
    m = compute_metrics(log)
    assert math.isfinite(m.sailing_time_s) and m.min_inter_vessel_distance_m > 2.0


@pytest.mark.parametrize("position", ["local", "global"])
def test_a_replayed_position_is_ignored(tmp_path: Path, position: str) -> None:
    """At 100 s, USV1's first position of the session comes again (time_boot_ms 0.25 s), alone
    and then as a burst of the first few: counted and ignored, so the session is the very one
    without it. It was taken for a reboot: USV1 jumped back to its start."""
    s = short_scenario(tmp_path)
    origin = GeoOrigin()  # VesselSim's
    config = LiveSpec(position=position, origin=(origin.lat_deg, origin.lon_deg, origin.alt_m)
                      if position == "global" else None)
    x0, y0 = s.vessels[0].position
    old = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)  # its packet counter, as then
    receiver = mavlink.MAVLink(None)

    def old_sample(k: int):  # noqa: ANN202
        boot = 250 * (k + 1)
        if position == "local":
            msg = mavlink.MAVLink_local_position_ned_message(boot, x0, y0, 0.0, 0.0, 0.0, 0.0)
        else:
            lat, lon = origin.to_geodetic(x0, y0)
            msg = mavlink.MAVLink_global_position_int_message(boot, int(lat * 1e7), int(lon * 1e7), 0, 0,
                                                              0, 0, 0, 0)
        return receiver.parse_char(bytearray(msg.pack(old)))

    def replay(bridge: Bridge, t: float) -> None:
        if 100.0 <= t < 100.4:
            bridge.handle(old_sample(0), t, (0,))
        elif 110.0 <= t < 110.4:
            for k in range(REBOOT_CONFIRM + 1):
                bridge.handle(old_sample(k), t, (0,))

    replayed = closed_loop(s, config, t_end=1000.0, on_tick=replay).bridge
    plain = closed_loop(s, config, t_end=1000.0).bridge
    log, ref = replayed.session_log(), plain.session_log()
    assert log.completed and ref.completed
    assert replayed.telemetry[0].reboots == 0 and not log.meta["live"]["lost_events"]
    ignored = log.meta["live"]["ignored"]
    assert sum(n for reason, n in ignored.items() if reason.startswith("USV1: position")) == (
        1 + REBOOT_CONFIRM + 1)
    np.testing.assert_array_equal(log.time, ref.time)
    np.testing.assert_array_equal(log.positions, ref.positions)
    m, m_ref = compute_metrics(log), compute_metrics(ref)
    assert m.sailing_time_s == m_ref.sailing_time_s
    assert m.min_inter_vessel_distance_m == m_ref.min_inter_vessel_distance_m


def test_a_session_interrupted_with_every_vessel_lost_still_has_its_metrics(tmp_path: Path) -> None:
    s = short_scenario(tmp_path)
    result = closed_loop(s, LiveSpec(), t_end=60.0, link_up=lambda i, t: t < 50.0)
    assert all(tel.lost for tel in result.bridge.telemetry)
    log = result.bridge.session_log(interrupted=True)
    assert log.interrupted and not log.completed
    m = compute_metrics(log)
    assert math.isfinite(m.min_inter_vessel_distance_m)


# ---------------------------------------------------------------- [live] table and command line


def _scenario_text(tmp_path: Path, live: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text("[mission]\ntarget_m = [100.0, 0.0]\n[[vessel]]\nposition_m = [0.0, -10.0]\n"
                    "[[vessel]]\nposition_m = [0.0, 10.0]\n" + live)
    return path


# ---------------------------------------------------------------- the exit


def _sailing_session(tmp_path: Path, drop=lambda i, outgoing: False):  # noqa: ANN001, ANN202
    """musv live's network loop on five VesselSim cores (armed, GUIDED, sailing at 0.5 m/s), with
    --guided, at --speedup 1: the exit's rounds (every 0.5 s) and its bound (stale_after, 3 s)
    are then wall-clock seconds, which a busy machine does not take up."""
    s = short_scenario(tmp_path)
    sims = rover_sims(s, armed=False)
    bridge = Bridge(s, s.live)
    session: list[_Session] = []
    conn = SimConnection(sims, lambda: session[0].now(), drop)
    session.append(_Session(bridge, [_Link(address="sim", connection=conn, vessels=list(range(5)))],
                            speedup=1.0, wait=30.0, max_time=100.0, out=tmp_path, arm=True, guided=True,
                            save_every=1e9, events=(tmp_path / "events.log").open("w", buffering=1)))
    run = session[0]
    for i in range(len(sims)):  # as --arm does
        run._command_long(i, rover.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    while bridge.missing() and run.now() < 30.0:  # a heartbeat of each (1 Hz) is all it takes
        run._read(run.now())
        run._select(0.01)
    assert not bridge.missing(), bridge.missing()
    for i in range(5):
        run._send(i, command_message(mavlink, clamp_command(i, 0.3, 0.5, 1.0, fallback_heading=0.0),
                                     "velocity", i + 1, 1, 0))
    assert all(sim.guided_active for sim in sims)
    return run, sims


def test_a_ground_station_sees_every_vessel_and_the_bridges_status(tmp_path: Path) -> None:
    """--ground-station: a listener on UDP gets every vessel's own messages (its system id,
    component 1) and the bridge's STATUSTEXT as each vessel's companion computer (component
    191): the fleet line in the guiding phase and each vessel's line with its active levels."""
    import socket
    import time

    from musv.bridges.mavlink.ground_station import GroundStation

    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(0.0)
    station = GroundStation(f"udpout:127.0.0.1:{listener.getsockname()[1]}", sysids=range(1, 6))
    s = short_scenario(tmp_path)
    sims = rover_sims(s, armed=True)
    session: list[_Session] = []
    conn = SimConnection(sims, lambda: session[0].now())
    link = _Link(address="sim", connection=conn, vessels=list(range(5)))
    session.append(_Session(Bridge(s, s.live), [link],
                            speedup=20.0, wait=30.0, max_time=1e9, out=tmp_path, arm=False, guided=False,
                            save_every=1e9, events=(tmp_path / "events.log").open("w", buffering=1),
                            station=station))
    run = session[0]
    # Until 40 s of session time (2 s of wall clock) of guidance.
    run.run(lambda: run.bridge.started_at is not None and run.bridge.session_time >= 40.0)
    station.close()
    time.sleep(0.2)
    parser = mavlink.MAVLink(None)
    received = []
    while True:
        try:
            data = listener.recv(65536)
        except BlockingIOError:
            break
        received += parser.parse_buffer(bytearray(data)) or []
    listener.close()
    beats = {(m.get_srcSystem(), m.get_srcComponent()) for m in received if m.get_type() == "HEARTBEAT"}
    assert beats == {(i, 1) for i in range(1, 6)}
    kinds = {m.get_type() for m in received if m.get_srcComponent() == 1}
    assert {"LOCAL_POSITION_NED", "ATTITUDE", "GLOBAL_POSITION_INT"} <= kinds
    chunks: dict[tuple, list] = {}
    for m in received:
        if m.get_type() == "STATUSTEXT":
            # A long text comes in chunks of one id (MAVLink 2); id 0 is a text of one chunk.
            key = (m.get_srcSystem(), m.get_srcComponent(), m.id or object())
            chunks.setdefault(key, []).append((m.chunk_seq, m.text))
    texts = [(sysid, comp, "".join(t for _, t in sorted(parts)))
             for (sysid, comp, _), parts in chunks.items()]
    assert texts and all(c == 191 for _, c, _ in texts)
    assert {sysid for sysid, _, _ in texts} == {1, 2, 3, 4, 5}
    assert any(t.startswith("musv guiding: 5/5 GUIDED, none lost") for _, _, t in texts)
    assert any(sysid == 1 and "USV1 GUIDED armed: target_reaching formation" in t for sysid, _, t in texts)


def _exit_records(sims: list[VesselSim], marks: list[int]):  # noqa: ANN202
    return [list(sim.commands)[m:] for sim, m in zip(sims, marks, strict=True)]


def test_on_exit_every_stop_arrives_in_guided_and_hold_follows(tmp_path: Path) -> None:
    run, sims = _sailing_session(tmp_path)
    marks = [len(sim.commands) for sim in sims]
    run.stop_all()
    for sim, records in zip(sims, _exit_records(sims, marks), strict=True):
        assert records, "no stop arrived"
        # Every stop applied: none refused as "not in GUIDED" (they all came before HOLD).
        assert all(r.accepted and r.speed_applied == 0.0 for r in records), [r.reason for r in records]
        (hold,) = [t for t, text in sim.events if text == "mode HOLD"]
        assert hold >= records[-1].t
        assert sim.mode == rover.RoverMode.HOLD
    text = (tmp_path / "events.log").read_text()
    assert "every vessel confirmed it" in text and "acknowledged by every vessel in GUIDED" in text
    assert "not in GUIDED" not in text


def test_on_exit_a_vessel_the_operator_took_over_is_named(tmp_path: Path) -> None:
    run, sims = _sailing_session(tmp_path)
    sims[2].handle(mavlink.MAVLink_set_mode_message(3, rover.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                    rover.RoverMode.MANUAL), run.now())
    run.stop_all()
    assert sims[2].commands[-1].reason == "not in GUIDED (mode MANUAL)"
    assert sims[2].mode == rover.RoverMode.MANUAL  # not switched to HOLD: the operator's choice
    assert all(sim.mode == rover.RoverMode.HOLD for k, sim in enumerate(sims) if k != 2)
    text = (tmp_path / "events.log").read_text()
    assert "not in GUIDED, so not taken: USV3" in text and "left in the operator's mode: USV3" in text


def test_on_exit_a_lost_first_round_is_repeated_and_a_silent_vessel_is_named(tmp_path: Path) -> None:
    """USV 2 hears nothing more; USV 4 loses the first round (two stops and the request). The
    others are unaffected, USV 4 is stopped by the next round, USV 2 is given up on after
    stale_after, and HOLD is only requested after the stops."""
    state = {"exit": False, "lost": 0}

    def drop(i: int, outgoing: bool) -> bool:
        if not state["exit"]:
            return False
        if i == 1:
            return True
        if i == 3 and outgoing and state["lost"] < 3:
            state["lost"] += 1
            return True
        return False

    run, sims = _sailing_session(tmp_path, drop)
    marks = [len(sim.commands) for sim in sims]
    state["exit"] = True
    run.stop_all()
    records = _exit_records(sims, marks)
    assert records[1] == [] and sims[1].mode == rover.RoverMode.GUIDED
    assert state["lost"] == 3  # USV 4's first round was lost whole: its stops came from a later one
    for i in (0, 2, 3, 4):
        assert records[i] and all(r.accepted and r.speed_applied == 0.0 for r in records[i])
        (hold,) = [t for t, text in sims[i].events if text == "mode HOLD"]
        # HOLD after its stops, and without waiting out the silent vessel's bound.
        assert records[i][-1].t <= hold < records[i][-1].t + run.bridge.config.stale_after
    text = (tmp_path / "events.log").read_text()
    assert "no confirmation from USV2" in text and "not acknowledged by USV2" in text


def test_live_table_is_read_and_validated(tmp_path: Path) -> None:
    ok = _scenario_text(tmp_path, '[live]\nconnections = ["udpin:0.0.0.0:14550", "/dev/ttyUSB0,57600"]\n'
                        'sysids = [3, 4]\nrate_hz = 4\ncommand = "attitude"\nposition = "global"\n'
                        'origin_lat_deg = 47.0\norigin_lon_deg = 8.0\nstale_after_s = 2.0\n'
                        'lost_after_missed = 8\nground_station = "udpout:127.0.0.1:14550"\n'
                        'ais_port = 10110\nais_slots = 4\nais_max_age_s = 30\n')
    live = load_scenario(ok).live
    assert (live.ais_port, live.ais_slots, live.ais_max_age) == (10110, 4, 30.0)
    assert live.lost_after_missed == 8 and live.ground_station == "udpout:127.0.0.1:14550"
    assert live.connections == ("udpin:0.0.0.0:14550", "/dev/ttyUSB0,57600")
    assert live.sysids == (3, 4) and live.rate_hz == 4.0 and live.command == "attitude"
    assert live.origin == (47.0, 8.0, 0.0) and live.stale_after == 2.0 and live.fresh_samples == 3
    bad = {
        'connections = ["udpin:0.0.0.0:14550"]': "live.connections: expected 2 MAVLink addresses",
        'connections = ["udpin:0.0.0.0:14550", "udpin:host:0"]': "live.connections[1]: expected a port",
        'connections = ["udpin:0.0.0.0:14550", "bluetooth"]': "live.connections[1]: expected udpin",
        "sysids = [1, 1]": "live.sysids: expected a different",
        'position = "global"': "live.position",
        'comand = "velocity"': "did you mean 'command'",
        "rate_hz = 0": "live.rate_hz",
        "lost_after_missed = -1": "live.lost_after_missed: expected an integer >= 0",
        "ground_station = 14550": "live.ground_station",
        "ais_port = 10110": "live.ais_port: AIS positions are geodetic",
        "ais_port = 70000": "live.ais_port: expected an integer 0-65535",
        "ais_slots = 0": "live.ais_slots: expected an integer 1-64",
    }
    for line, message in bad.items():
        with pytest.raises(ScenarioError, match=message.replace("[", r"\[").replace("]", r"\]")):
            parse_scenario({"mission": {"target_m": [100.0, 0.0]},
                            "vessel": [{"position_m": [0.0, -10.0]}, {"position_m": [0.0, 10.0]}],
                            "live": __import__("tomllib").loads(line)})


@pytest.mark.parametrize(("args", "message"), [
    ([], "--connect: no vessel addresses"),
    (["--connect", "udpin:127.0.0.1:14550"], "--connect: 1 address(es) for 2 vessels (USV1, USV2)"),
    (["--connect", "udpin:127.0.0.1:14550", "--connect", "udpin:127.0.0.1:x"], "--connect #2 (USV2)"),
    (["--connect", "udpin:127.0.0.1:14550", "--connect", "udpin:127.0.0.1:14551", "--sysids", "1"],
     "--sysids: expected 2 different"),
    (["--connect", "udpin:127.0.0.1:14550", "--connect", "udpin:127.0.0.1:14551", "--rate", "0"],
     "rate: expected a rate"),
    (["--connect", "udpin:127.0.0.1:14550", "--connect", "udpin:127.0.0.1:14551", "--position", "global"],
     "needs the frame's origin"),
    (["--connect", "udpin:127.0.0.1:14550", "--connect", "udpin:203.0.113.300:14551"], "cannot open"),
    (["--connect", "udpin:127.0.0.1:14550", "--connect", "udpin:127.0.0.1:14551",
      "--lost-after-missed", "-1"], "lost-after-missed: expected an integer >= 0"),
    (["--connect", "udpin:127.0.0.1:14550", "--connect", "udpin:127.0.0.1:14551",
      "--ground-station", "udpout:127.0.0.1:x"], "--ground-station: expected a port"),
    (["--connect", "udpin:127.0.0.1:14550", "--connect", "udpin:127.0.0.1:14551", "--ais-port", "10110"],
     "ais-port: AIS positions are geodetic and need the frame's origin"),
    (["--connect", "udpin:127.0.0.1:14550", "--connect", "udpin:127.0.0.1:14551", "--origin", "47,8",
      "--ais-slots", "0"], "ais-slots: expected an integer 1-64"),
])
def test_command_line_mistakes_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture, args: list,
                                            message: str) -> None:
    path = _scenario_text(tmp_path, "")
    assert main(["live", str(path), "--out", str(tmp_path / "out"), "--wait", "1", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("musv: error: live: ") and message in err and "\n" not in err


def test_missing_pymavlink_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "pymavlink", None)
    path = _scenario_text(tmp_path, "")
    assert main(["live", str(path), "--connect", "udpin:127.0.0.1:1", "--connect", "udpin:127.0.0.1:2"]) == 2
    assert capsys.readouterr().err.strip() == "musv: error: live: needs pymavlink: pip install 'musv[live]'"


def test_a_vessel_that_never_answers_is_named(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from live_support import free_udp_port

    path = _scenario_text(tmp_path, "")
    ports = [free_udp_port(), free_udp_port()]
    code = main(["live", str(path), "--out", str(tmp_path / "out"), "--wait", "0.5",
                 *[a for p in ports for a in ("--connect", f"udpin:127.0.0.1:{p}")]])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "USV1 (system 1): no heartbeat, position, heading" in err and "\n" not in err
