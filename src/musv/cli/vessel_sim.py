"""``musv vessel-sim``: one Dolphin-I vessel behind a MAVLink endpoint, as ArduPilot Rover in GUIDED mode.

Light to import (the ``musv`` parser imports it to build its subcommands):
only the standard library at the top; NumPy, the engine and pymavlink are
imported inside :func:`run`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
from pathlib import Path
from typing import Any, TextIO

from musv.exceptions import MusvError

#: Where the vessel listens by default: a UDP port on loopback that no
#: ground station claims by default (they listen on 14550).
DEFAULT_CONNECTION = "udpin:127.0.0.1:14560"
#: Default origin: ArduPilot SITL's default home (CMAC, Canberra), so that
#: ground stations show the vessel where their SITL users expect it.
DEFAULT_ORIGIN = "-35.363261,149.165230,584"


class VesselSimError(MusvError, ValueError):
    """An option of ``musv vessel-sim`` is out of range."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``musv vessel-sim``.

    Args:
        parser: the subcommand's parser (filled in place).
    """
    parser.description = (
        "Simulate one Dolphin-I vessel (eq. 6 under the PID autopilot of eq. 18) behind a MAVLink "
        "endpoint that behaves as ArduPilot Rover: a surface boat that arms, changes mode and, in "
        "GUIDED, follows SET_POSITION_TARGET_LOCAL_NED velocity/yaw/turn-rate and SET_ATTITUDE_TARGET "
        "heading/thrust targets by Rover's rules (astern when vx < 0 comes with a yaw), stopping "
        "when none arrives for the guided timeout. Runs until "
        "Ctrl-C or SIGTERM. All times are simulated seconds (docs/live.md).")
    link = parser.add_argument_group("link")
    link.add_argument("--connection", default=DEFAULT_CONNECTION, metavar="URL",
                      help=f"pymavlink connection string (default {DEFAULT_CONNECTION}: listen on "
                           "UDP and answer the last sender)")
    link.add_argument("--sysid", type=int, default=1, help="MAVLink system id, 1-255 (default 1)")
    link.add_argument("--log", metavar="FILE",
                      help="write every received command (as received and as applied), every "
                           "control cycle and every event as JSON lines")
    vessel = parser.add_argument_group("vessel")
    vessel.add_argument("--origin", default=DEFAULT_ORIGIN, metavar="LAT,LON[,ALT]",
                        help="geodetic origin of the shared local frame (x north, y east) "
                             f"[deg, deg, m] (default {DEFAULT_ORIGIN})")
    vessel.add_argument("--start", default="0,0", metavar="NORTH,EAST",
                        help="initial position in the local frame [m] (default 0,0)")
    vessel.add_argument("--heading", type=float, default=0.0, metavar="DEG",
                        help="initial heading, from north toward east [deg] (default 0)")
    vessel.add_argument("--initial-mode", choices=("MANUAL", "HOLD", "GUIDED"), default="MANUAL",
                        help="mode at boot (default MANUAL, as ArduPilot Rover's INITIAL_MODE)")
    vessel.add_argument("--guided-timeout", type=float, default=3.0, metavar="S",
                        help="stop after this long without a new guided target [s] (default 3, "
                             "as ArduPilot Rover)")
    vessel.add_argument("--dt", type=float, default=0.1, metavar="S",
                        help="control and integration step [s] (default 0.1, the paper's)")
    timing = parser.add_argument_group("time and telemetry")
    timing.add_argument("--speedup", type=float, default=1.0, metavar="K",
                        help="simulated seconds per wall-clock second (default 1: real time)")
    timing.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after this much simulated time [s] (default: run until stopped)")
    timing.add_argument("--rate-heartbeat", type=float, default=1.0, metavar="HZ",
                        help="HEARTBEAT rate [Hz] (default 1)")
    timing.add_argument("--rate-position", type=float, default=10.0, metavar="HZ",
                        help="GLOBAL_POSITION_INT and LOCAL_POSITION_NED rate [Hz] (default 10)")
    timing.add_argument("--rate-attitude", type=float, default=10.0, metavar="HZ",
                        help="ATTITUDE rate [Hz] (default 10)")
    timing.add_argument("--rate-hud", type=float, default=4.0, metavar="HZ",
                        help="VFR_HUD rate [Hz] (default 4)")
    faults = parser.add_argument_group("faults")
    faults.add_argument("--loss", type=float, default=0.0, metavar="P",
                        help="drop each outgoing and incoming packet with probability P (default 0)")
    faults.add_argument("--latency", type=float, default=0.0, metavar="S",
                        help="delay every outgoing packet by S [s] (default 0)")
    faults.add_argument("--dead-after", type=float, default=None, metavar="S",
                        help="the link carries nothing either way after S [s] (default: never)")
    faults.add_argument("--position-noise", type=float, default=0.0, metavar="M",
                        help="Gaussian noise, standard deviation M [m] per axis, on every "
                             "reported position (default 0)")
    faults.add_argument("--seed", type=int, default=0, help="seed of loss and noise (default 0)")


def run(args: argparse.Namespace) -> int:
    """Run the vessel until Ctrl-C, SIGTERM or ``--duration``.

    Returns:
        0 after a clean stop; 2 when pymavlink is missing. Options out of
        range raise :class:`VesselSimError`, which ``musv``'s ``main`` prints
        as one line.
    """
    # ArduPilot speaks MAVLink 2; pymavlink picks the wire version from this
    # variable when the dialect is loaded, so it must be set before the import.
    os.environ.setdefault("MAVLINK20", "1")
    try:
        from pymavlink import mavutil
    except ImportError:
        print("musv: error: vessel-sim needs pymavlink: pip install 'musv[live]'", file=sys.stderr)
        return 2
    from musv.bridges.mavlink.faults import FaultConfig, FaultInjector
    from musv.bridges.mavlink.geo import GeoOrigin
    from musv.bridges.mavlink.rover import RoverMode
    from musv.bridges.mavlink.vessel_sim import TelemetryRates, VesselSim, VesselSimConfig, serve

    try:
        north, east = _pair(args.start, "start")
        config = VesselSimConfig(
            sysid=args.sysid, origin=GeoOrigin.parse(args.origin), start_north_m=north,
            start_east_m=east, start_heading=math.radians(args.heading), dt=args.dt,
            guided_timeout_s=args.guided_timeout, initial_mode=RoverMode[args.initial_mode],
            rates=TelemetryRates(heartbeat_hz=args.rate_heartbeat,
                                 global_position_hz=args.rate_position,
                                 local_position_hz=args.rate_position,
                                 attitude_hz=args.rate_attitude, vfr_hud_hz=args.rate_hud))
        faults = FaultInjector(FaultConfig(
            loss=args.loss, latency_s=args.latency, dead_after_s=args.dead_after,
            position_noise_m=args.position_noise, seed=args.seed))
        if not (math.isfinite(args.speedup) and args.speedup > 0):
            raise ValueError(f"speedup: expected a finite value > 0, got {args.speedup}")
        if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
            raise ValueError(f"duration: expected a finite value > 0 [s], got {args.duration}")
    except ValueError as exc:
        raise VesselSimError(f"vessel-sim: {exc}") from None

    log: TextIO | None = Path(args.log).open("w", buffering=1) if args.log else None

    def sink(kind: str, fields: dict[str, Any]) -> None:
        if log is not None:
            log.write(json.dumps({"kind": kind, **fields}) + "\n")

    noise = faults.position_noise if args.position_noise > 0 else None
    sim = VesselSim(config, noise=noise, sink=sink if log is not None else None)
    try:
        connection = mavutil.mavlink_connection(
            args.connection, source_system=config.sysid, source_component=config.compid,
            dialect="ardupilotmega", robust_parsing=True)
    except Exception as exc:  # noqa: BLE001 - pymavlink raises whatever the transport raises
        if log is not None:
            log.close()
        raise VesselSimError(f"vessel-sim: cannot open {args.connection}: {exc}") from None

    stop = {"requested": False}

    def request_stop(signum: int, frame: object) -> None:
        stop["requested"] = True

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    print(f"musv vessel-sim: sysid {config.sysid}, Dolphin-I (top speed {sim.max_speed:.3f} m/s), "
          f"on {args.connection}, origin {config.origin.lat_deg:.7f},{config.origin.lon_deg:.7f}, "
          f"mode {config.initial_mode.name}, speedup {args.speedup:g}", flush=True)
    try:
        serve(sim, connection, faults, speedup=args.speedup,
              should_stop=lambda: stop["requested"] or (
                  args.duration is not None and sim.t >= args.duration))
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        connection.close()
        if log is not None:
            log.close()
    c = faults.counters
    print(f"musv vessel-sim: stopped at t = {sim.t:.1f} s; packets sent {c.sent}, received "
          f"{c.received}, lost out {c.dropped_out}, lost in {c.dropped_in}, dead link {c.dead}; "
          f"{sum(1 for r in sim.commands if r.accepted)} of {len(sim.commands)} targets accepted",
          flush=True)
    return 0


def _pair(text: str, name: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        a, b = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"{name}: expected two numbers A,B, got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"{name}: expected finite numbers, got {text!r}")
    return a, b
