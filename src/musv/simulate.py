"""Closed-loop fleet simulation: guidance -> commands -> low-level control -> vessel model.

Two vessel models sit behind one loop (:mod:`musv.dynamics`):

``"kinematic"`` (section IV.A-C)
    a point that sails its planned velocity, ``p <- p + v dt``: the heading
    and speed of the plan are its command. Integrated with one Euler step,
    which is exact for a velocity held over the step.
``"nomoto"`` (section IV.D)
    the Dolphin-I model of eq. 6 under the PID heading and speed autopilot of
    eq. 18, integrated with RK4 at the control cycle (0.1 s in the paper).

A current and a wind drift (``[environment]``) act on the vessels' motion,
never on the guidance (:mod:`musv.disturbances`).

Every step: the vessels' measured outputs are what the guidance reads; the
guidance plans (every ``guidance_every`` steps, holding the plan between);
the command is formed and saturated; the model is integrated over ``dt``. The
run ends when every vessel has reached its goal or at ``max_time``.

The steps run in compiled code, :func:`musv.sim.loop.run_fleet`, the loop the
batch runner (:func:`musv.sim.runs.run_batch`) runs too; this module sets the
run up, runs it in chunks (for the progress callback, and so that Ctrl-C
keeps every step done), and gathers the log.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Callable

import numpy as np

from musv.exceptions import MusvWarning
from musv.guidance import Guidance
from musv.log import SimLog
from musv.scenario.schema import Scenario
from musv.sim.loop import FIRST_LEFT_OUT, LEFT_OUT, Record, Status, run_fleet
from musv.sim.setup import prepare, vessel_model
from musv.traffic import traffic_records

__all__ = ["LEVELS_LOGGED_UP_TO", "ProgressFn", "simulate", "vessel_model"]

#: ``progress(time_s, max_time_s)``, called after every chunk of steps when given
#: (about four times a second; see :data:`CHUNK_SECONDS`).
ProgressFn = Callable[[float, float], None]

#: Largest fleet x stack levels (L = 2 + M + N) per step whose every level the log keeps
#: (task velocities, contributions, activity): about 0.7 MB a step at the limit. A
#: larger fleet's log has no level columns (see :func:`simulate`).
LEVELS_LOGGED_UP_TO = 20_000

#: The compiled loop runs in chunks of steps, between which ``progress`` is called
#: and Ctrl-C is taken: the first of FIRST_CHUNK steps, each next one twice as long
#: while a chunk takes less than CHUNK_SECONDS of wall time, none holding more
#: than CHUNK_ENTRIES log entries (floats; about 64 MB).
FIRST_CHUNK = 64
CHUNK_SECONDS = 0.25
CHUNK_ENTRIES = 8_000_000

#: The log's columns, each from the loop's record of the same meaning.
_RECORDED = {"time": "time", "positions": "positions", "velocity": "velocity",
             "unbounded_velocity": "unbounded", "heading": "heading", "task_velocity": "task",
             "contribution": "contrib", "active": "active", "arrived": "arrived",
             "actual_heading": "actual_heading", "actual_speed": "actual_speed", "yaw_rate": "yaw_rate",
             "command": "command", "heading_reference": "reference", "obstacle_distance": "obstacle_distance",
             "obstacle_centres": "obstacle_centres", "leg": "leg", "formation_offsets": "formation",
             "filter_status": "filter_status"}


def simulate(scenario: Scenario, *, progress: ProgressFn | None = None) -> SimLog:
    """Run ``scenario`` with its guidance method and vessel model; return the log.

    Pure apart from the optional ``progress`` callback. A ``KeyboardInterrupt``
    during the run ends it early: the log returned holds every completed step
    and has ``interrupted=True``.

    The log keeps every stack level of every vessel (``task_velocity``,
    ``contribution``, ``active``) while the fleet has at most
    :data:`LEVELS_LOGGED_UP_TO` vessels x levels; a larger fleet's log has no
    level columns and empty ``labels`` (with a ``MusvWarning``): those arrays
    grow with the square of the fleet, 34 MB a step for 1000 vessels.

    With ``[guidance.safety_filter] method = "pyrvo"`` or ``"cbf-qp"`` (and
    the filter enabled) the run is :func:`musv.sim.baseline.simulate_baseline`'s:
    the kinematic model, the comparison filter after the guidance.
    """
    sim = scenario.simulation
    f = scenario.guidance.safety_filter
    if f.enabled and f.kind != "musv":
        # A comparison filter (pyrvo, CBF-QP) runs in Python, outside the compiled loop.
        from musv.sim.baseline import simulate_baseline

        return simulate_baseline(scenario, progress=progress)
    guidance = Guidance.from_scenario(scenario)
    levels = scenario.n_vessels * len(guidance.labels) <= LEVELS_LOGGED_UP_TO
    if not levels:
        warnings.warn(f"{scenario.name}: {scenario.n_vessels} vessels x {len(guidance.labels)} stack "
                      f"levels is more than the log keeps per step ({LEVELS_LOGGED_UP_TO}); the log "
                      "has no per-level columns (task velocities, contributions, active levels)",
                      MusvWarning, stacklevel=2)
    loop = prepare([scenario], [guidance], levels=levels)
    dt = sim.dt
    goals = scenario.goals()
    n_steps = loop.course.max_steps + 1
    n, m = scenario.n_vessels, len(scenario.obstacles)
    # Chunks of steps: from FIRST_CHUNK steps, doubled while a chunk takes less than
    # CHUNK_SECONDS, up to CHUNK_ENTRIES log entries.
    largest = max(1, CHUNK_ENTRIES // (n * (19 + m + 5 * loop.levels) + 2 * m + 4))
    chunk = min(FIRST_CHUNK, largest)
    # The log's chunks, each (its first step, its columns), appended whole (one list
    # append, so that a Ctrl-C leaves either all of a chunk's columns or none).
    parts: list[tuple[int, dict[str, np.ndarray]]] = []
    sailing = loop.sailing
    leg = 0
    interrupted = False
    record = loop.record(chunk, leg)
    first = 0
    try:
        while True:
            record.rows[0] = 0
            first = int(sailing.step[0])
            start = time.perf_counter()
            run_fleet(0, min(first + chunk, n_steps), loop.planner, loop.vessels, loop.course, sailing,
                      loop.summary, record)
            parts.append((first, _rows(record)))
            status = int(sailing.status[0])
            if progress is not None:
                progress(min(float(sailing.step[0]) * dt, sim.max_time), sim.max_time)
            if status == Status.LEG_DONE:
                leg += 1
                loop.leg(leg)
                record = record._replace(leg_number=leg)
            elif status != Status.RUNNING:
                break
            if time.perf_counter() - start < CHUNK_SECONDS / 2 and chunk < largest:
                chunk = min(2 * chunk, largest)
                record = loop.record(chunk, leg)
    except KeyboardInterrupt:
        interrupted = True
        if not parts or parts[-1][0] != first:  # the chunk the loop was in when Ctrl-C came
            parts.append((first, _rows(record)))
    if loop.summary.ints[0, LEFT_OUT] > 0:
        flagged = np.flatnonzero(sailing.flagged[0])
        warnings.warn(
            f"{scenario.name}: at t = {loop.summary.floats[0, FIRST_LEFT_OUT]:.1f} s vessel(s) "
            f"{', '.join(str(i + 1) for i in flagged)} had more obstacles or vessels inside their safe "
            "distances than the guidance keeps at once (16 each); the rest were left out", MusvWarning,
            stacklevel=2)
    empty = _rows(loop.record(0, 0))
    arrays = {key: np.concatenate([columns[key] for _, columns in parts]) if parts else empty[key]
              for key in _RECORDED}
    n = len(arrays["time"])
    leg_offsets = np.stack([scenario.leg_scenario(k).slot_offsets() for k in range(scenario.n_legs)])
    # The slots the formation was measured against: the guidance's own where it set
    # them (a frame turning with its path), else the leg's.
    unset = np.isnan(arrays["formation_offsets"])
    arrays["formation_offsets"][unset] = leg_offsets[arrays["leg"]][unset]
    filter_status: np.ndarray | None = arrays.pop("filter_status")
    if not scenario.guidance.safety_filter.enabled:
        filter_status = None  # the filter was off: the log keeps no status
    return SimLog(
        scenario=scenario.name,
        method=scenario.guidance.method,
        model=sim.model,
        vessel_names=tuple(v.name for v in scenario.vessels),
        labels=guidance.labels if levels else (),
        command_names=loop.command_names,
        goals=goals,
        waypoints=scenario.waypoints(),
        leg_offsets=leg_offsets,
        target=np.asarray(scenario.target, dtype=float),
        obstacle_specs=tuple(dataclasses.asdict(o) for o in scenario.obstacles),
        v_max=scenario.v_max(),
        slot_offsets=scenario.slot_offsets(),
        dt=dt,
        completed=bool(arrays["arrived"][-1].all()) if n else False,
        interrupted=interrupted,
        path_points=None if scenario.path is None else scenario.path.table().points.copy(),
        filter_status=filter_status,
        traffic=traffic_records(scenario),
        **arrays,
    )


def _rows(record: Record) -> dict[str, np.ndarray]:
    """The log columns of the rows the loop wrote, copied (the record is reused for the next chunk)."""
    rows = int(record.rows[0])
    return {key: getattr(record, name)[:rows].copy() for key, name in _RECORDED.items()}
