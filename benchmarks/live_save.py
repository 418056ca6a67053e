"""Benchmark: what saving the session log costs ``musv live``'s control loop.

``musv live`` rewrites its session log (``log.npz``, ``log.csv``) every
``--save-every`` seconds while the vessels sail. This builds a
:class:`~musv.bridges.mavlink.live.Bridge` on a scenario's fleet, fed
synthetic telemetry (every vessel at rest at its start position), runs
``--steps`` guidance steps (the rows of the first 1000 repeated, so that an
hour at 10 Hz takes seconds), and prints, on that record:

* what the control loop itself pays at a save: taking the log as of now
  (:meth:`Bridge.session_log_later`), and, for comparison, stacking every
  row as the bridge did before (``np.stack`` of each recorded array);
* building the log and writing it (:func:`musv.output.run_folder.save_log`),
  which the loop leaves to a thread;
* the longest the loop's thread waits for the interpreter while that thread
  runs (a loop of 1 ms sleeps, its worst gap): what the log's writing
  still takes from the control loop.

    python benchmarks/live_save.py
    python benchmarks/live_save.py --steps 100000 --scenario scenarios/paper/nominal/ansb-10m.toml
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402
from user_paths import machine_lines  # noqa: E402

from musv.bridges.mavlink import rover  # noqa: E402
from musv.bridges.mavlink.live import Bridge  # noqa: E402
from musv.output.run_folder import save_log  # noqa: E402
from musv.scenario import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def telemetry(bridge: Bridge, now: float, boot_ms: int) -> None:
    """A heartbeat, a position and an attitude from every vessel, at rest where it starts."""
    for i, v in enumerate(bridge.scenario.vessels):
        mav = mavlink.MAVLink(None, srcSystem=bridge.telemetry[i].sysid, srcComponent=1)
        for msg in (
            mavlink.MAVLink_heartbeat_message(rover.MAV_TYPE_SURFACE_BOAT,
                                              rover.MAV_AUTOPILOT_ARDUPILOTMEGA, 0x81,
                                              int(rover.RoverMode.GUIDED), 4, 3),
            mavlink.MAVLink_local_position_ned_message(boot_ms, v.position[0], v.position[1], 0.0,
                                                       0.0, 0.0, 0.0),
            mavlink.MAVLink_attitude_message(boot_ms, 0.0, 0.0, v.heading, 0.0, 0.0, 0.0),
        ):
            wire = mavlink.MAVLink(None)
            bridge.handle(wire.parse_char(bytearray(msg.pack(mav))), now)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(ROOT / "scenarios/paper/condition1.toml"))
    parser.add_argument("--steps", type=int, default=36_000,
                        help="guidance steps in the record (default: an hour at 10 Hz)")
    args = parser.parse_args()
    print("musv live: the cost of saving the session log", *machine_lines(), sep="\n")
    bridge = Bridge(load_scenario(args.scenario))
    period = bridge.period
    telemetry(bridge, 0.0, 1000)
    bridge.start(0.0)
    first = min(1000, args.steps)
    for k in range(first):
        telemetry(bridge, k * period, 1000 + int(k * period * 1000))
        bridge.tick(k * period)
    rows = bridge._rec.snapshot().arrays()  # noqa: SLF001 - the benchmark repeats the recorded rows
    for k in range(first, args.steps):
        bridge._rec.append({key: v[k % first] for key, v in rows.items()})  # noqa: SLF001
    print(f"{bridge.n_steps} steps of {bridge.scenario.n_vessels} vessels, "
          f"{len(bridge._full.labels)} levels")  # noqa: SLF001
    everything = bridge._rec.snapshot().arrays()  # noqa: SLF001
    listed = {key: list(v) for key, v in everything.items()}
    t = time.perf_counter()
    for v in listed.values():
        np.stack(v)
    print(f"  stacking every row at a save (the former way, on the loop): {time.perf_counter() - t:.3f} s")
    t = time.perf_counter()
    build = bridge.session_log_later(interrupted=True)
    print(f"  taking the log as of now (on the loop):                     {time.perf_counter() - t:.4f} s")
    out = Path(tempfile.mkdtemp())
    t = time.perf_counter()
    save_log(build(), out / "a")
    print(f"  building and writing it (on the saving thread):            {time.perf_counter() - t:.3f} s")
    saver = threading.Thread(target=lambda: save_log(build(), out / "b"))
    worst, last = 0.0, time.perf_counter()
    saver.start()
    while saver.is_alive():
        time.sleep(0.001)
        now = time.perf_counter()
        worst, last = max(worst, now - last), now
    print(f"  longest wait of the loop while the thread writes:          {worst:.3f} s "
          f"(guidance period {period:g} s)")


if __name__ == "__main__":
    main()
