"""``musv.bridges.mavlink``: the vessel simulator's core, without sockets.

The vehicle (:class:`VesselSim`) is driven with decoded pymavlink messages and
explicit simulated times; the faults and the projection are tested on their own.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
mavlink = pytest.importorskip("pymavlink.dialects.v20.ardupilotmega")

from musv.bridges.mavlink import rover  # noqa: E402
from musv.bridges.mavlink.faults import FaultConfig, FaultInjector  # noqa: E402
from musv.bridges.mavlink.geo import EARTH_RADIUS_M, GeoOrigin  # noqa: E402
from musv.bridges.mavlink.rover import RoverMode  # noqa: E402
from musv.bridges.mavlink.vessel_sim import TelemetryRates, VesselSim, VesselSimConfig  # noqa: E402
from musv.dynamics import NomotoParams  # noqa: E402

GCS = (255, 190)


def _from_gcs(msg):  # noqa: ANN001, ANN202
    """Give a message the source ids a packet from a ground station would carry."""
    msg._header = mavlink.MAVLink_header(msg.get_msgId(), srcSystem=GCS[0], srcComponent=GCS[1])
    return msg


def command(cmd: int, *params: float, target: int = 1):  # noqa: ANN201
    p = [*params, *[0.0] * (7 - len(params))]
    return _from_gcs(mavlink.MAVLink_command_long_message(target, 1, cmd, 0, *p))


def arm(value: float = 1.0, target: int = 1):  # noqa: ANN201
    return command(rover.MAV_CMD_COMPONENT_ARM_DISARM, value, target=target)


def set_mode(mode: int):  # noqa: ANN201
    return command(rover.MAV_CMD_DO_SET_MODE, rover.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)


def velocity(vn: float, ve: float, yaw: float | None = None, *, frame: int = rover.MAV_FRAME_LOCAL_NED,
             mask: int | None = None, yaw_rate: float = 0.0):  # noqa: ANN201
    if mask is None:
        mask = rover.TYPE_MASK_VELOCITY if yaw is None else rover.TYPE_MASK_VELOCITY_YAW
    return _from_gcs(mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, mask, 0, 0, 0, vn, ve, 0, 0, 0, 0, 0.0 if yaw is None else yaw, yaw_rate))


#: Velocity and yaw rate (position, acceleration and yaw ignored).
MASK_VELOCITY_RATE = (rover.POSITION_TARGET_TYPEMASK_POS_IGNORE | rover.POSITION_TARGET_TYPEMASK_ACC_IGNORE
                      | rover.POSITION_TARGET_TYPEMASK_YAW_IGNORE)
#: Yaw only (position, velocity, acceleration and yaw rate ignored).
MASK_YAW = (rover.POSITION_TARGET_TYPEMASK_POS_IGNORE | rover.POSITION_TARGET_TYPEMASK_VEL_IGNORE
            | rover.POSITION_TARGET_TYPEMASK_ACC_IGNORE | rover.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


def attitude(yaw: float, thrust: float, mask: int = rover.TYPE_MASK_ATTITUDE_THRUST):  # noqa: ANN201
    q = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    return _from_gcs(mavlink.MAVLink_set_attitude_target_message(0, 1, 1, mask, q, 0, 0, 0, thrust))


def guided_sim(**config) -> VesselSim:  # noqa: ANN003
    sim = VesselSim(VesselSimConfig(**config))
    for msg in (arm(), set_mode(RoverMode.GUIDED)):
        (ack,) = sim.handle(msg, 0.0)
        assert ack.result == rover.MAV_RESULT_ACCEPTED
    return sim


def sail(sim: VesselSim, msg, until: float, every: float = 0.5) -> None:  # noqa: ANN001
    """Send ``msg`` every ``every`` seconds until ``until`` [s], advancing the vessel."""
    t = sim.t
    while t < until - 1e-9:
        sim.handle(msg, t)
        t = min(t + every, until)
        sim.advance_to(t)


# ---------------------------------------------------------------- projection

def test_projection_round_trip_and_scale() -> None:
    origin = GeoOrigin(-35.363261, 149.165230)
    rng = np.random.default_rng(1)
    for north, east in rng.uniform(-3000, 3000, size=(50, 2)):
        lat, lon = origin.to_geodetic(north, east)
        back = origin.to_local(lat, lon)
        assert back == pytest.approx((north, east), abs=1e-6)
    lat, lon = origin.to_geodetic(1000.0, 0.0)
    assert lat - origin.lat_deg == pytest.approx(math.degrees(1000.0 / EARTH_RADIUS_M))
    assert lon == pytest.approx(origin.lon_deg)
    # East is scaled by cos(latitude): a degree of longitude is shorter away from the equator.
    _, lon = origin.to_geodetic(0.0, 1000.0)
    assert (lon - origin.lon_deg) * math.cos(math.radians(origin.lat_deg)) == pytest.approx(
        math.degrees(1000.0 / EARTH_RADIUS_M))


def test_projection_across_the_antimeridian() -> None:
    origin = GeoOrigin(10.0, 179.9999)
    lat, lon = origin.to_geodetic(0.0, 100.0)
    assert -180.0 <= lon < -179.99
    assert origin.to_local(lat, lon) == pytest.approx((0.0, 100.0), abs=1e-6)


@pytest.mark.parametrize("text", ["1", "a,b", "91,0", "0,200", "1,2,3,4", "nan,0"])
def test_origin_rejects_malformed_text(text: str) -> None:
    with pytest.raises(ValueError, match="origin"):
        GeoOrigin.parse(text)


# ---------------------------------------------------------------- heartbeat, modes, arming

def test_boots_as_a_disarmed_surface_boat_in_manual() -> None:
    hb = VesselSim().heartbeat()
    assert hb.type == mavlink.MAV_TYPE_SURFACE_BOAT
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == RoverMode.MANUAL
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == mavlink.MAV_STATE_STANDBY


def test_arm_and_guided_show_in_the_heartbeat_and_acks() -> None:
    sim = VesselSim()
    (ack,) = sim.handle(arm(), 0.0)
    assert (ack.command, ack.result) == (rover.MAV_CMD_COMPONENT_ARM_DISARM, rover.MAV_RESULT_ACCEPTED)
    assert (ack.target_system, ack.target_component) == GCS
    (ack,) = sim.handle(set_mode(RoverMode.GUIDED), 0.1)
    assert (ack.command, ack.result) == (rover.MAV_CMD_DO_SET_MODE, rover.MAV_RESULT_ACCEPTED)
    hb = sim.heartbeat()
    assert hb.custom_mode == RoverMode.GUIDED
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    assert hb.system_status == mavlink.MAV_STATE_ACTIVE
    (ack,) = sim.handle(arm(0.0), 0.2)
    assert ack.result == rover.MAV_RESULT_ACCEPTED and not sim.armed


def test_set_mode_message_is_acknowledged_as_ardupilot_does() -> None:
    sim = VesselSim()
    msg = _from_gcs(mavlink.MAVLink_set_mode_message(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                     RoverMode.HOLD))
    (ack,) = sim.handle(msg, 0.0)
    assert (ack.command, ack.result) == (rover.MSG_ID_SET_MODE, rover.MAV_RESULT_ACCEPTED)
    assert sim.mode == RoverMode.HOLD


@pytest.mark.parametrize(("mode", "result"), [(RoverMode.AUTO, rover.MAV_RESULT_UNSUPPORTED),
                                              (2, rover.MAV_RESULT_DENIED),
                                              (99, rover.MAV_RESULT_DENIED)])
def test_modes_it_does_not_simulate_are_refused(mode: int, result: int) -> None:
    sim = VesselSim()
    (ack,) = sim.handle(set_mode(mode), 0.0)
    assert ack.result == result
    assert sim.mode == RoverMode.MANUAL


def test_messages_for_another_system_and_unknown_commands() -> None:
    sim = VesselSim(VesselSimConfig(sysid=3))
    assert sim.handle(arm(target=1), 0.0) == []
    assert not sim.armed
    (ack,) = sim.handle(arm(target=3), 0.0)
    assert sim.armed and ack.result == rover.MAV_RESULT_ACCEPTED
    (ack,) = sim.handle(command(mavlink.MAV_CMD_NAV_TAKEOFF, target=3), 0.0)
    assert ack.result == rover.MAV_RESULT_UNSUPPORTED
    (ack,) = sim.handle(arm(0.5, target=3), 0.0)
    assert ack.result == rover.MAV_RESULT_UNSUPPORTED and sim.armed


# ---------------------------------------------------------------- guided targets

def test_targets_act_only_when_armed_and_guided() -> None:
    sim = VesselSim()
    sim.handle(velocity(0.5, 0.0), 0.0)
    sim.handle(arm(), 0.0)
    sim.handle(velocity(0.5, 0.0), 0.0)
    sim.handle(arm(0.0), 0.0)
    sim.handle(set_mode(RoverMode.GUIDED), 0.0)
    sim.handle(velocity(0.5, 0.0), 0.0)
    reasons = [r.reason for r in sim.commands]
    assert reasons == ["not in GUIDED (mode MANUAL)", "not in GUIDED (mode MANUAL)", "disarmed"]
    assert not any(r.accepted for r in sim.commands)
    sim.advance_to(5.0)
    assert math.hypot(*sim.position) < 0.05  # only the 4 mm/s the speed map gives at 0 V


def test_velocity_and_yaw_target_moves_the_boat_that_way() -> None:
    sim = guided_sim(start_heading=math.pi / 2)
    sail(sim, velocity(0.0, 0.8, yaw=math.pi / 2), until=20.0)
    north, east = sim.position
    assert east == pytest.approx(0.8 * 20.0, rel=0.05)
    assert abs(north) < 0.1
    assert sim.speed == pytest.approx(0.8, abs=1e-3)
    assert sim.heading == pytest.approx(math.pi / 2, abs=1e-3)


def test_velocity_only_target_steers_along_the_velocity() -> None:
    sim = guided_sim()
    sail(sim, velocity(-0.5, 0.0), until=60.0)  # astern: a turn through 180 deg
    assert abs(abs(sim.heading) - math.pi) < math.radians(2.0)
    assert sim.position[0] < -10.0
    (record, *_) = sim.commands
    assert record.heading_requested == pytest.approx(math.pi)
    assert record.speed_requested == pytest.approx(0.5)


def test_body_frame_velocity_is_relative_to_the_bow() -> None:
    sim = guided_sim(start_heading=math.pi / 2)
    sim.handle(velocity(0.5, 0.0, frame=rover.MAV_FRAME_BODY_NED), 0.0)
    assert sim.commands[-1].heading_applied == pytest.approx(math.pi / 2)


def test_attitude_target_heading_from_quaternion_thrust_over_voltage_range() -> None:
    sim = guided_sim()
    p = NomotoParams()
    sim.handle(attitude(math.radians(-120.0), 1.0), 0.0)
    rec = sim.commands[-1]
    assert rec.accepted
    assert rec.heading_applied == pytest.approx(math.radians(-120.0))
    assert rec.speed_applied == pytest.approx(float(p.max_speed))
    sim.handle(attitude(0.0, 0.5), 0.1)
    half = p.voltage_min + 0.5 * (p.voltage_max - p.voltage_min)
    assert sim.commands[-1].speed_applied == pytest.approx(p.k1 * half**2 + p.k2 * half + p.k3)
    sim.handle(attitude(0.0, -1.0), 0.2)
    # Rover: thrust x cruise speed, so negative thrust is astern at full speed.
    assert sim.commands[-1].speed_applied == pytest.approx(-float(p.max_speed))
    sim.handle(attitude(0.0, 0.5, mask=rover.TYPE_MASK_ATTITUDE_THRUST
                        | rover.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE), 0.3)
    assert not sim.commands[-1].accepted


def _displacement(sim: VesselSim, msg, t0: float, t1: float) -> np.ndarray:  # noqa: ANN001
    """Sail ``msg`` to ``t0``, then the (north, east) the vessel makes good from ``t0`` to ``t1``."""
    sail(sim, msg, until=t0)
    start = np.array(sim.position)
    sail(sim, msg, until=t1)
    return np.array(sim.position) - start


HEADINGS_DEG = [0.0, 45.0, 89.0, 91.0, 135.0, 180.0, -135.0, -91.0, -45.0]


@pytest.mark.parametrize("heading_deg", HEADINGS_DEG)
def test_velocity_with_yaw_goes_astern_whenever_vx_is_negative_as_rover_reads_it(heading_deg: float) -> None:
    """The bridge's old form (vx, vy along the heading, yaw = heading): Rover's speed_dir = -1
    for vx < 0, so the bow holds the heading and the boat goes the other way."""
    h, v = math.radians(heading_deg), 0.6
    sim = guided_sim(start_heading=h)
    moved = _displacement(sim, velocity(v * math.cos(h), v * math.sin(h), yaw=h), 10.0, 30.0)
    sense = -1.0 if math.cos(h) < 0.0 else 1.0  # Rover: vx < 0 with a yaw is astern
    assert sim.commands[-1].speed_applied == pytest.approx(sense * v, abs=1e-6)
    assert abs(math.remainder(sim.heading - h, 2 * math.pi)) < 1e-3  # the bow on the yaw
    assert sim.speed == pytest.approx(sense * v, abs=0.01)
    # 20 s at v along the bow, or against it: 12 m, to the autopilot's 1 % of speed.
    assert moved == pytest.approx(sense * v * 20.0 * np.array([math.cos(h), math.sin(h)]), abs=0.15)
    assert all((a.speed < 0.0) == (sense < 0.0) for a in list(sim.actuators)[-100:])


@pytest.mark.parametrize("heading_deg", HEADINGS_DEG)
def test_velocity_only_always_goes_ahead_along_the_velocity(heading_deg: float) -> None:
    h, v = math.radians(heading_deg), 0.6
    sim = guided_sim(start_heading=h)
    moved = _displacement(sim, velocity(v * math.cos(h), v * math.sin(h)), 10.0, 30.0)
    assert sim.commands[-1].speed_applied == pytest.approx(v, abs=1e-6)
    assert sim.commands[-1].heading_applied == pytest.approx(math.remainder(h, 2 * math.pi), abs=1e-6)
    assert min(a.speed for a in sim.actuators) >= 0.0
    assert moved == pytest.approx(v * 20.0 * np.array([math.cos(h), math.sin(h)]), abs=0.15)


def test_body_frames_add_the_current_heading_and_negative_vx_with_yaw_is_astern() -> None:
    h0 = math.radians(30.0)
    for frame in (rover.MAV_FRAME_BODY_NED, rover.MAV_FRAME_BODY_OFFSET_NED):
        sim = guided_sim(start_heading=h0)
        sim.handle(velocity(0.5, 0.0, yaw=0.2, frame=frame), 0.0)
        rec = sim.commands[-1]
        assert rec.heading_applied == pytest.approx(h0 + 0.2) and rec.speed_applied == pytest.approx(0.5)
        sim.handle(velocity(-0.5, 0.0, yaw=0.0, frame=frame), 0.1)  # vx < 0 with a yaw: astern
        rec = sim.commands[-1]
        assert rec.heading_applied == pytest.approx(h0) and rec.speed_applied == pytest.approx(-0.5)
        sim.handle(velocity(-0.5, 0.0, frame=frame), 0.2)  # velocity only: turn round, ahead
        rec = sim.commands[-1]
        assert rec.heading_applied == pytest.approx(math.remainder(h0 + math.pi, 2 * math.pi))
        assert rec.speed_applied == pytest.approx(0.5)


def test_velocity_and_yaw_rate_turn_at_the_rate_and_negative_vx_is_astern() -> None:
    rate, v = 0.05, 0.5
    sim = guided_sim()
    sail(sim, velocity(v, 0.0, mask=MASK_VELOCITY_RATE, yaw_rate=rate), until=60.0)
    refs = [a.heading_ref for a in sim.actuators]
    steps = np.remainder(np.diff(refs) + math.pi, 2 * math.pi) - math.pi
    assert steps == pytest.approx(rate * sim.config.dt)  # the reference turns at the rate
    late = [a for a in sim.actuators if a.t >= 40.0]
    turned = np.unwrap([a.heading for a in late])
    assert (turned[-1] - turned[0]) / (late[-1].t - late[0].t) == pytest.approx(rate, rel=0.02)
    assert sim.speed == pytest.approx(v, abs=0.01)
    sim.handle(velocity(-v, 0.0, mask=MASK_VELOCITY_RATE, yaw_rate=rate), sim.t)
    assert sim.commands[-1].speed_applied == pytest.approx(-v)


def test_yaw_only_zero_velocity_and_ambiguous_masks_follow_rover() -> None:
    sim = guided_sim(start_heading=1.0)
    sim.handle(velocity(0.7, 0.0, yaw=-2.0, mask=MASK_YAW), 0.0)
    rec = sim.commands[-1]
    assert (rec.heading_applied, rec.speed_applied) == (pytest.approx(-2.0), 0.0)
    # Rover steers to atan2(vy, vx) even for a zero velocity: north.
    sim.handle(velocity(0.0, 0.0), 0.1)
    assert sim.commands[-1].heading_applied == 0.0 and sim.commands[-1].speed_applied == 0.0
    # A zero velocity with a yaw is not astern (vx = 0 is not negative).
    sim.handle(velocity(0.0, 0.0, yaw=2.5), 0.2)
    assert sim.commands[-1].heading_applied == pytest.approx(2.5) and sim.commands[-1].speed_applied == 0.0
    # Velocity with both yaw and yaw rate: no branch of Rover's takes it.
    sim.handle(velocity(0.5, 0.0, yaw=0.0, mask=rover.POSITION_TARGET_TYPEMASK_POS_IGNORE
                        | rover.POSITION_TARGET_TYPEMASK_ACC_IGNORE), 0.3)
    assert not sim.commands[-1].accepted and "both" in sim.commands[-1].reason


def test_a_target_whose_acceleration_is_not_ignored_is_refused_as_rover_does() -> None:
    sim = guided_sim()
    acc = rover.POSITION_TARGET_TYPEMASK_ACC_IGNORE
    sim.handle(velocity(0.5, 0.0, yaw=0.0, mask=rover.TYPE_MASK_VELOCITY_YAW & ~acc), 0.0)
    assert not sim.commands[-1].accepted and "ACC_IGNORE" in sim.commands[-1].reason
    # Rover's test is "any x/y bit set" (Rover/defines.h): one of them is enough to ignore it,
    # and the z bit does not count.
    for cleared in (0b001000000, 0b100000000):
        sim.handle(velocity(0.5, 0.0, yaw=0.0, mask=rover.TYPE_MASK_VELOCITY_YAW & ~cleared), 0.1)
        assert sim.commands[-1].accepted, sim.commands[-1].reason
    sim.handle(velocity(0.5, 0.0, yaw=0.0, mask=rover.TYPE_MASK_VELOCITY_YAW & ~0b111), 0.2)
    assert not sim.commands[-1].accepted and "position" in sim.commands[-1].reason


def test_attitude_target_with_body_yaw_rate_turns_at_the_rate() -> None:
    sim = guided_sim()
    msg = attitude(1.0, 0.5, mask=0b011)  # roll and pitch rates ignored, yaw rate used
    msg.body_yaw_rate = -0.04
    sim.handle(msg, 0.0)
    rec = sim.commands[-1]
    assert rec.accepted and rec.turn_rate_requested == pytest.approx(-0.04)
    assert rec.heading_applied == pytest.approx(0.0)  # the quaternion is not read; the turn starts here


def test_request_message_answers_and_sends_it_as_ardupilot_does() -> None:
    sim = guided_sim()
    ack, hb = sim.handle(command(rover.MAV_CMD_REQUEST_MESSAGE, rover.MSG_ID_HEARTBEAT), 0.0)
    assert (ack.command, ack.result) == (rover.MAV_CMD_REQUEST_MESSAGE, rover.MAV_RESULT_ACCEPTED)
    assert hb.get_type() == "HEARTBEAT" and hb.custom_mode == RoverMode.GUIDED
    (ack,) = sim.handle(command(rover.MAV_CMD_REQUEST_MESSAGE, 9999), 0.0)
    assert ack.result == rover.MAV_RESULT_FAILED


def test_every_command_is_clamped_to_the_vessels_limits() -> None:
    sim = guided_sim()
    p = NomotoParams()
    rng = np.random.default_rng(7)
    t = 0.0
    for _ in range(200):
        if rng.random() < 0.5:
            msg = velocity(*rng.normal(0.0, 3.0, size=2), yaw=rng.uniform(-10, 10))
        else:
            msg = attitude(rng.uniform(-10, 10), rng.uniform(-3.0, 3.0))
        sim.handle(msg, t)
        t += 0.3
        sim.advance_to(t)
    accepted = [r for r in sim.commands if r.accepted]
    assert len(accepted) == 200
    assert max(r.speed_requested or 0.0 for r in accepted) > p.max_speed  # some asked for too much
    for r in accepted:
        assert -p.max_speed <= r.speed_applied <= p.max_speed  # negative: astern, as Rover reads it
        assert -math.pi < r.heading_applied <= math.pi
    for a in sim.actuators:
        assert abs(a.rudder) <= p.rudder_limit + 1e-12
        assert p.voltage_min <= a.voltage <= p.voltage_max
        assert abs(a.speed) <= p.max_speed + 1e-12


@pytest.mark.parametrize("timeout", [1.5, 3.0])
def test_guided_timeout_stops_the_boat(timeout: float) -> None:
    sim = guided_sim(guided_timeout_s=timeout)
    sail(sim, velocity(0.8, 0.0, yaw=0.0), until=10.0, every=0.5)
    last = 9.5
    sim.advance_to(last + timeout - 0.2)
    assert sim.speed == pytest.approx(0.8, abs=0.01) and sim.guided_active
    sim.advance_to(last + timeout + 0.5)
    assert not sim.guided_active
    assert any("guided timeout" in text for _, text in sim.events)
    assert sim.speed < 0.01
    north = sim.position[0]
    sim.advance_to(last + timeout + 10.5)
    assert sim.position[0] - north < 0.05  # it holds: 4 mm/s at 0 V at most
    # A new target resumes guidance.
    sail(sim, velocity(0.5, 0.0, yaw=0.0), until=sim.t + 5.0)
    assert sim.speed == pytest.approx(0.5, abs=0.01)


def test_malformed_input_never_raises() -> None:
    sim = guided_sim()
    nan = float("nan")
    bad = [
        velocity(nan, 0.0),
        velocity(0.5, 0.0, yaw=float("inf")),
        velocity(0.5, 0.0, mask=0),  # position target: not what this simulator takes
        velocity(0.5, 0.0, frame=mavlink.MAV_FRAME_GLOBAL_INT),
        _from_gcs(mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 7, [0, 0, 0, 0], 0, 0, 0, 0.5)),
        _from_gcs(mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 7, [nan, 0, 0, 0], 0, 0, 0, 0.5)),
        command(rover.MAV_CMD_COMPONENT_ARM_DISARM, nan),
        command(rover.MAV_CMD_DO_SET_MODE, 1, nan),
        command(rover.MAV_CMD_SET_MESSAGE_INTERVAL, nan, 1e6),
        mavlink.MAVLink_bad_data(b"\xfd\x00garbage", "bad CRC"),
        object(),
        None,
    ]
    for msg in bad:
        sim.handle(msg, 1.0)
    assert sim.armed and sim.mode == RoverMode.GUIDED and not sim.guided_active
    assert sum(1 for r in sim.commands if not r.accepted) == 6
    sim.advance_to(2.0)


# ---------------------------------------------------------------- telemetry

def test_telemetry_rates_and_content() -> None:
    origin = GeoOrigin(-35.0, 149.0, 12.0)
    sim = VesselSim(VesselSimConfig(origin=origin, start_north_m=10.0, start_east_m=-20.0,
                                    start_heading=math.radians(30.0)))
    counts: dict[str, int] = {}
    last = {}
    t = 0.0
    while t < 10.0 - 1e-9:
        sim.advance_to(t)
        for m in sim.outgoing(t):
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
            last[m.get_type()] = m
        t += 0.05
    assert counts == {"HEARTBEAT": 10, "GLOBAL_POSITION_INT": 100, "LOCAL_POSITION_NED": 100,
                      "ATTITUDE": 100, "VFR_HUD": 40}
    g = last["GLOBAL_POSITION_INT"]
    north, east = origin.to_local(g.lat * 1e-7, g.lon * 1e-7)
    assert (north, east) == pytest.approx(sim.position, abs=0.02)
    assert g.alt == 12000 and g.hdg == 3000
    local = last["LOCAL_POSITION_NED"]
    assert (local.x, local.y) == pytest.approx(sim.position, abs=0.01)
    assert last["ATTITUDE"].yaw == pytest.approx(math.radians(30.0))
    assert last["VFR_HUD"].heading == 30 and last["VFR_HUD"].throttle == 0


def test_rates_are_configurable_and_set_message_interval_changes_them() -> None:
    sim = VesselSim(VesselSimConfig(rates=TelemetryRates(attitude_hz=0.0, vfr_hud_hz=1.0)))
    (ack,) = sim.handle(command(rover.MAV_CMD_SET_MESSAGE_INTERVAL, rover.MSG_ID_LOCAL_POSITION_NED,
                                500_000), 0.0)
    assert ack.result == rover.MAV_RESULT_ACCEPTED
    counts: dict[str, int] = {}
    for k in range(200):
        for m in sim.outgoing(k * 0.05):
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    assert "ATTITUDE" not in counts
    assert counts["VFR_HUD"] == 10 and counts["LOCAL_POSITION_NED"] == 20


# ---------------------------------------------------------------- faults

def test_loss_is_seeded_and_near_its_probability() -> None:
    def fates(seed: int) -> list[bool]:
        f = FaultInjector(FaultConfig(loss=0.3, seed=seed))
        return [f.accept_incoming(0.0) for _ in range(5000)]

    assert fates(4) == fates(4) and fates(4) != fates(5)
    assert 1.0 - np.mean(fates(4)) == pytest.approx(0.3, abs=0.03)


def test_latency_delays_and_dead_link_silences() -> None:
    f = FaultInjector(FaultConfig(latency_s=0.5, dead_after_s=10.0))
    f.submit(b"a", 1.0)
    f.submit(b"b", 1.2)
    assert f.due(1.4) == []
    assert f.due(1.5) == [b"a"]
    assert f.next_due() == pytest.approx(1.7)
    assert f.due(2.0) == [b"b"]
    f.submit(b"c", 9.8)  # due at 10.3, after the link died
    assert f.due(11.0) == []
    f.submit(b"d", 10.0)
    assert f.next_due() is None
    assert not f.accept_incoming(10.0) and f.accept_incoming(9.9)


def test_position_noise_is_gaussian_on_reported_positions_only() -> None:
    f = FaultInjector(FaultConfig(position_noise_m=2.0, seed=3))
    sim = VesselSim(noise=f.position_noise)
    xs = []
    for k in range(2000):
        for m in sim.outgoing(k * 0.1):
            if m.get_type() == "LOCAL_POSITION_NED":
                xs.append((m.x, m.y))
    a = np.array(xs)
    assert a.std(axis=0) == pytest.approx([2.0, 2.0], rel=0.1)
    assert sim.position == (0.0, 0.0)


@pytest.mark.parametrize("kwargs", [{"loss": 1.5}, {"latency_s": -1.0}, {"dead_after_s": float("nan")},
                                    {"position_noise_m": -0.1}])
def test_fault_config_rejects_impossible_values(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        FaultConfig(**kwargs)
