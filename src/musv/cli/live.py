"""``musv live SCENARIO``: run a scenario's guidance on boats that speak MAVLink as ArduPilot Rover does.

Light to import (the ``musv`` parser imports it): only the standard library at
the top; the bridge (:mod:`musv.bridges.mavlink.session`), NumPy, the engine and
pymavlink are imported inside :func:`run`. See ``docs/live.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
from pathlib import Path
from typing import Any


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of ``musv live``.

    Args:
        parser: the subcommand's parser (filled in place).
    """
    parser.description = (
        "Run a scenario's NSB/ANSB guidance on live vessels over MAVLink (ArduPilot Rover boats, or "
        "musv vessel-sim for a dry run): read each vessel's position, heading and speed, plan at "
        "--rate, send each one its velocity (or heading and thrust) in GUIDED mode, avoid "
        "vessels whose telemetry goes stale, stop every vessel on exit, and log the session as "
        "musv run logs a simulation. Nothing is armed or switched to GUIDED without --arm / "
        "--guided. Before opening any link it compiles everything the session runs; --warm-up does "
        "only that and exits (an install-time step). See docs/live.md.")
    parser.add_argument("scenario", help="scenario file (TOML); its [live] table gives defaults")
    link = parser.add_argument_group("vessels")
    link.add_argument("--connect", action="append", metavar="URL",
                      help="one MAVLink address per vessel, in [[vessel]] order, repeated "
                           "(udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, /dev/ttyUSB0,BAUD); "
                           "default: [live] connections")
    link.add_argument("--sysids", metavar="A,B,...",
                      help="each vessel's MAVLink system id (default: [live] sysids, else 1, 2, ...)")
    link.add_argument("--position", choices=("local", "global"),
                      help="read LOCAL_POSITION_NED (every vessel's EKF origin the same) or "
                           "GLOBAL_POSITION_INT projected about --origin (default: [live] position, "
                           "else local)")
    link.add_argument("--origin", metavar="LAT,LON[,ALT]",
                      help="geodetic origin of the scenario frame, x north, y east [deg, deg, m]")
    cmd = parser.add_argument_group("commands")
    cmd.add_argument("--command", choices=("velocity", "attitude"),
                     help="SET_POSITION_TARGET_LOCAL_NED velocity only (a stop: zero velocity and "
                          "yaw), or SET_ATTITUDE_TARGET heading and thrust; both are sailed ahead by "
                          "Rover on every heading (default: [live] command, else velocity)")
    cmd.add_argument("--thrust-map", choices=("rover", "nomoto"),
                     help="attitude commands: thrust = speed / cruise speed (ArduPilot Rover), or "
                          "the voltage share of the speed (musv vessel-sim) (default rover)")
    cmd.add_argument("--cruise-speed", type=float, metavar="MPS",
                     help="speed at thrust 1 for --thrust-map rover, Rover's WP_SPEED [m/s] "
                          "(default: each vessel's v_max)")
    cmd.add_argument("--rate", type=float, metavar="HZ",
                     help="guidance and command rate [Hz] (default: [live] rate_hz, else 2)")
    cmd.add_argument("--arm", action="store_true",
                     help="arm every vessel that is disarmed (never done without this flag)")
    cmd.add_argument("--guided", action="store_true",
                     help="switch every vessel to GUIDED at the start and, once it has confirmed "
                          "its stop (or --stale-after has passed), to HOLD on exit, unless its "
                          "operator took it out of GUIDED (never done without this flag)")
    safety = parser.add_argument_group("staleness")
    safety.add_argument("--stale-after", type=float, metavar="S",
                        help="a vessel with no position for this long is lost [s]: the longest "
                             "silence allowed (default 3)")
    safety.add_argument("--lost-after-missed", type=int, metavar="N",
                        help="a vessel is lost sooner, once N of its own position periods pass "
                             "without one (its measured rate); 0: --stale-after only (default 8)")
    safety.add_argument("--stale-horizon", type=float, metavar="S",
                        help="a lost vessel's radius grows with its last speed for at most this "
                             "long [s] (default 5)")
    safety.add_argument("--fresh-samples", type=int, metavar="N",
                        help="positions a lost vessel must send before it rejoins (default 3)")
    gcs = parser.add_argument_group("ground station")
    gcs.add_argument("--ground-station", metavar="URL",
                     help="forward every vessel's telemetry to this MAVLink address (e.g. "
                          "udpout:127.0.0.1:14550 for QGroundControl or MAVProxy) and send the "
                          "bridge's status there as STATUSTEXT (default: [live] ground_station)")
    traffic = parser.add_argument_group("traffic (AIS)")
    traffic.add_argument("--ais-port", type=int, metavar="PORT",
                         help="read NMEA !AIVDM sentences on this UDP port (10110 is usual) and avoid "
                              "the ships heard, in the frame of --origin (default: [live] ais_port)")
    traffic.add_argument("--ais-slots", type=int, metavar="N",
                         help="how many ships are avoided at once, the nearest (default: [live] "
                              "ais_slots, 8)")
    run_group = parser.add_argument_group("session")
    run_group.add_argument("--speedup", type=float, default=1.0, metavar="K",
                           help="session seconds per wall-clock second, for a dry run against "
                                "musv vessel-sim --speedup K (default 1; real boats: 1)")
    run_group.add_argument("--wait", type=float, metavar="S",
                           help="wait this long for every vessel's heartbeat and position [s, wall "
                                "clock] (default: [live] wait_s, else 30)")
    run_group.add_argument("--max-time", type=float, metavar="S",
                           help="end the session after this long [s] (default: the scenario's "
                                "max_time_s)")
    run_group.add_argument("--out", help="output folder (default results/<name>-live/)")
    run_group.add_argument("--save-every", type=float, default=10.0, metavar="S",
                           help="rewrite the partial session log this often [s, wall clock] "
                                "(default 10)")
    run_group.add_argument("--report", action="store_true",
                           help="also write the figures and report.html at the end, as musv run")
    run_group.add_argument("--warm-up", action="store_true",
                           help="compile everything a session of this scenario runs (offline, "
                                "with the other options' settings), print how long it took and exit "
                                "without opening any link; --connect is optional (an install-time "
                                "step: musv live SCENARIO --warm-up)")


def settings(args: argparse.Namespace, scenario: Any) -> Any:
    """The bridge's settings: the scenario's ``[live]`` table with the options' changes.

    The command line wins over the scenario's ``[live]`` table, which wins
    over the defaults.

    Returns:
        A :class:`~musv.scenario.schema.LiveSpec` with one address and one
        system id per vessel, checked (:func:`musv.bridges.mavlink.live.check_live`);
        with ``--warm-up`` and no address given, no address.
    """
    from musv.bridges.mavlink.address import address_problem
    from musv.bridges.mavlink.geo import GeoOrigin
    from musv.bridges.mavlink.live import check_live
    from musv.bridges.mavlink.session import LiveCliError

    spec = scenario.live
    n = scenario.n_vessels
    names = ", ".join(v.name for v in scenario.vessels)
    addresses = list(args.connect) if args.connect else list(spec.connections)
    # --warm-up opens no link: the addresses may be left out (those given are checked).
    if not addresses and not getattr(args, "warm_up", False):
        raise LiveCliError(f"live: --connect: no vessel addresses; give --connect URL once per vessel "
                           f"({n}: {names}) or [live] connections in the scenario")
    if addresses and len(addresses) != n:
        raise LiveCliError(f"live: --connect: {len(addresses)} address(es) for {n} vessels ({names}); "
                           "give one per [[vessel]], in order")
    for k, text in enumerate(addresses):
        problem = address_problem(text)
        if problem:
            raise LiveCliError(f"live: --connect #{k + 1} ({scenario.vessels[k].name}): {problem}")
    if args.sysids:
        try:
            sysids = tuple(int(s) for s in args.sysids.split(","))
        except ValueError:
            raise LiveCliError(f"live: --sysids: expected integers A,B,..., got {args.sysids!r}") from None
    else:
        sysids = spec.sysids or tuple(range(1, n + 1))
    if len(sysids) != n or len(set(sysids)) != n or not all(1 <= s <= 255 for s in sysids):
        raise LiveCliError(f"live: --sysids: expected {n} different system ids 1-255, one per vessel, "
                           f"got {list(sysids)}")
    origin = spec.origin
    if args.origin:
        try:
            o = GeoOrigin.parse(args.origin)
        except ValueError as exc:
            raise LiveCliError(f"live: --origin: {exc}") from None
        origin = (o.lat_deg, o.lon_deg, o.alt_m)

    def pick(option: Any, table: Any) -> Any:
        return table if option is None else option

    changed = dataclasses.replace(
        spec, connections=tuple(addresses), sysids=sysids, origin=origin,
        rate_hz=pick(args.rate, spec.rate_hz), stale_after=pick(args.stale_after, spec.stale_after),
        stale_horizon=pick(args.stale_horizon, spec.stale_horizon),
        fresh_samples=pick(args.fresh_samples, spec.fresh_samples),
        lost_after_missed=pick(args.lost_after_missed, spec.lost_after_missed),
        ground_station=pick(args.ground_station, spec.ground_station),
        ais_port=pick(args.ais_port, spec.ais_port), ais_slots=pick(args.ais_slots, spec.ais_slots),
        command=pick(args.command, spec.command), position=pick(args.position, spec.position),
        thrust_map=pick(args.thrust_map, spec.thrust_map),
        cruise_speed=pick(args.cruise_speed, spec.cruise_speed), wait=pick(args.wait, spec.wait))
    if changed.ground_station is not None:
        problem = address_problem(changed.ground_station)
        if problem:
            raise LiveCliError(f"live: --ground-station: {problem}")
    if not (math.isfinite(changed.wait) and changed.wait > 0):
        raise LiveCliError(f"live: --wait: expected a finite value > 0 [s], got {changed.wait}")
    return check_live(changed)


def run(args: argparse.Namespace) -> int:
    """Run one live session until every vessel has arrived, ``--max-time``, Ctrl-C or SIGTERM.

    With ``--warm-up``, only compile what a session runs
    (:func:`musv.bridges.mavlink.warm_up.warm_up`), opening no link.

    Returns:
        0 when the session ended (arrived or at the time limit) or the warm-up
        is done, 130 when it was interrupted. A user's mistake raises a :class:`~musv.exceptions.MusvError`,
        which ``musv``'s ``main`` prints as one line.
    """
    # ArduPilot speaks MAVLink 2; pymavlink picks the wire version from this
    # variable when the dialect is loaded, so it must be set before the import.
    os.environ.setdefault("MAVLINK20", "1")
    from musv.bridges.mavlink.session import LiveCliError

    try:
        import pymavlink  # noqa: F401
    except ImportError:
        raise LiveCliError("live: needs pymavlink: pip install 'musv[live]'") from None
    from musv.bridges.mavlink.session import run_session
    from musv.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    config = settings(args, scenario)
    speedup = args.speedup
    if not (math.isfinite(speedup) and speedup > 0):
        raise LiveCliError(f"live: --speedup: expected a finite value > 0, got {speedup}")
    max_time = args.max_time if args.max_time is not None else scenario.simulation.max_time
    for name, value in (("--max-time", max_time), ("--save-every", args.save_every)):
        if not (math.isfinite(value) and value > 0):
            raise LiveCliError(f"live: {name}: expected a finite value > 0 [s], got {value}")
    if args.warm_up:
        from musv.bridges.mavlink.warm_up import warm_up

        seconds = warm_up(scenario, config)
        print(f"musv live: {scenario.name}: compiled everything the session runs in {seconds:.1f} s "
              "(no link opened)", flush=True)
        return 0
    out = Path(args.out) if args.out else Path("results") / f"{scenario.name}-live"
    outcome = run_session(scenario, config, speedup=speedup, max_time=max_time, out=out,
                          arm=args.arm, guided=args.guided, save_every=args.save_every)
    if outcome.log is not None:
        _summary(outcome, out, scenario, args)
    return 130 if outcome.interrupted else 0


def _summary(outcome: Any, out: Path, scenario: Any, args: argparse.Namespace) -> None:
    """The session's metrics (and, with ``--report``, its figures and report), and what they say."""
    from musv.encounters import encounter_text
    from musv.output.run_folder import ALL_FIGURES, write_run_folder

    log = outcome.log

    def summary(m: Any) -> None:
        state = "interrupted" if log.interrupted else ("arrived" if outcome.arrived else "time limit")
        print(f"{scenario.name} live ({scenario.guidance.method.upper()}): {state} after "
              f"{log.time[-1]:.0f} s; {log.n_steps} guidance steps, {outcome.packets_sent} packets "
              f"sent, {outcome.messages_ignored} messages ignored")
        print(f"  sailing time          {m.sailing_time_s:.0f} s")
        print(f"  closest vessels       {m.min_inter_vessel_distance_m:.2f} m")
        print(f"  obstacle clearance    {m.min_obstacle_clearance_m:.2f} m")
        print(f"  formation RMS error   {m.formation_rms_error_m:.2f} m")
        for e in m.traffic_encounters:  # the ships heard on AIS, as musv run gives [[traffic]]'s
            if e["onset_s"] is not None or e["breaches"]:
                print(f"  traffic               {encounter_text(e)}")

    # The session has written its log already (and rewrote it as it went).
    write_run_folder(log, scenario, out, log_saved=True, figures=ALL_FIGURES if args.report else (),
                     animation=False, report=args.report, on_record=summary, say=print,
                     command=f"musv live {args.scenario} --out {out}")
    print(f"session in {out}/", flush=True)
