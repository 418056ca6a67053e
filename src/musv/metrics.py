"""Numbers a user compares runs by, computed from a :class:`~musv.log.SimLog`.

Distances between logged samples are taken on the straight segment each vessel
sails during a step (the kinematic model moves in straight lines), so a
closest approach that happens between two samples is not missed.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from musv.encounters import assess_encounters
from musv.geometry import FloatArray, segment_min_distance
from musv.log import SimLog
from musv.obstacles import spec_moves
from musv.safety.orca import INFEASIBLE_SAFEST

#: A planned speed above ``v_max`` by more than this counts as a bound violation [m/s].
SPEED_TOL = 1e-9
#: The formation has formed once the RMS over the vessels of their formation
#: errors is this small [m] (about a tenth of a side of the paper's 20 m pentagon).
FORMED_RMS_M = 2.0
#: Transit starts when the formation has formed, or at the latest this long after the start [s].
SETTLING_TIME_S = 120.0
#: Transit ends, and the approach begins, when the fleet's centre first comes
#: this close to the final target [m] (beyond the ANSB regulation radius r_c = 40 m).
APPROACH_DISTANCE_M = 50.0
#: Whether a boat can follow its commands: a heading command that jumps by more
#: than this between two samples [deg], a rudder that swings from beyond
#: +RUDDER_REVERSAL_DEG to beyond -RUDDER_REVERSAL_DEG or back [deg].
HEADING_JUMP_DEG = 30.0
RUDDER_REVERSAL_DEG = 5.0
#: Activations of one avoidance level less than this apart belong to one encounter [s]
#: (:func:`switches_per_encounter`).
ENCOUNTER_GAP_S = 30.0
#: The watchdog: a vessel that has not arrived is held at ``t`` when over the
#: last HOLD_WINDOW_S it moved less than HOLD_MOVE_M net and came closer to its
#: goal by less than HOLD_PROGRESS of the distance.
HOLD_WINDOW_S = 60.0
HOLD_MOVE_M = 2.0
HOLD_PROGRESS = 0.01



@dataclass(frozen=True)
class Metrics:
    """Summary of one run. Times [s], distances [m], speeds [m/s]; NaN where undefined.

    Attributes:
        sailing_time_s: time at which the last vessel reached its goal.
        arrival_times_s: per vessel, first time at its goal.
        max_expected_speed_mps: largest planned speed of any vessel.
        usv1_max_expected_speed_mps: largest planned speed of vessel 1 (the
            paper's speed figures show USV 1).
        max_unbounded_speed_mps: largest fused speed before the speed bound.
        speed_bound_violations: samples where a planned speed exceeds its v_max.
        min_inter_vessel_distance_m: closest approach of any two vessels, with
            its time and pair (1-based vessel numbers).
        min_obstacle_clearance_m: closest approach to an obstacle's boundary
            (negative inside), with its time, vessel and obstacle (1-based).
        saturated_time_s: time during which some vessel's fused plan would
            have exceeded its v_max without the speed bound.
        formation_rms_error_m: RMS over time and vessels of the distance to
            the desired formation point ``c + delta_f,d``.
        formation_iae_m_s: integral over time of the fleet-mean formation error.
        formation_itae_m_s2: the same weighted by time (penalises late errors).
        final_formation_error_m: the largest such distance at the end.
        time_to_form_s: the first time the formation has formed (the RMS over
            the vessels of their formation errors at most :data:`FORMED_RMS_M`).
        transit_start_s, transit_end_s: the transit (:func:`transit`): from
            the formation formed, or :data:`SETTLING_TIME_S` at the latest,
            until the centre comes within :data:`APPROACH_DISTANCE_M` of the
            target (or the end of the run).
        formation_transit_rms_m: RMS over the transit and the vessels of the
            formation error; along and across: of its components along the
            fleet's course over ground (the centre's velocity) and across it.
        path_length_m: per vessel.
        peak_heading_rate_dps: per vessel, the largest turn rate [deg/s]: the
            yaw rate for a vessel model, the rate of change of the planned
            heading for the kinematic model.
        rudder_effort_deg2_s: per vessel, integral of the squared rudder angle
            (Nomoto model; empty for the kinematic model).
        voltage_effort_v2_s: per vessel, integral of the squared propeller voltage.
        avoidance_switches: per vessel, how often an avoidance level switched
            on or off between samples (empty without the levels in the log).
        avoidance_encounters: per vessel, its encounters: one avoidance level's
            activations run together (:func:`switches_per_encounter`).
        max_switches_per_encounter: per vessel, the most on/off switches of
            one of its encounters (2: on once, off once; 0 without any).
        heading_jumps: per vessel, heading commands (:func:`heading_jumps`) that
            jumped by more than :data:`HEADING_JUMP_DEG` from the sample before.
        rudder_reversals_per_100s: per vessel, rudder swings from beyond
            +-:data:`RUDDER_REVERSAL_DEG` to beyond the other side, per 100 s
            of the run (Nomoto model; empty without rudder commands).
        time_held_s: per vessel, the time the watchdog found it held short of
            its goal (:func:`holds`).
        holds: each hold: the vessel (1-based), its name, since and until
            when [s], and where (``x_m``, ``y_m``).
        short_of_goal: for a run that ended before every vessel arrived,
            each vessel that had not (:func:`short_of_goal`): where it was,
            how far from its goal, and whether it was held there; empty for
            a run that arrived.
        safety_filter_infeasible_steps: vessel-steps (samples of the log)
            sailed on a plan for which the safety filter found no safe
            velocity and took the safest one (``log.filter_status``); None
            when the filter was off.
        traffic_encounters: each (ship, vessel) pair of a run with ships in
            traffic (:func:`musv.encounters.assess_encounters`): its COLREG
            class when the risk of collision began, the vessel's action, the
            closest approach and the breaches; empty without traffic.
    """

    scenario: str
    method: str
    completed: bool
    interrupted: bool
    steps: int
    sailing_time_s: float
    arrival_times_s: list[float]
    max_expected_speed_mps: float
    usv1_max_expected_speed_mps: float
    max_unbounded_speed_mps: float
    speed_bound_violations: int
    min_inter_vessel_distance_m: float
    min_inter_vessel_time_s: float
    min_inter_vessel_pair: list[int]
    min_obstacle_clearance_m: float
    min_obstacle_clearance_time_s: float
    min_obstacle_clearance_vessel: int
    min_obstacle_clearance_obstacle: int
    saturated_time_s: float
    formation_rms_error_m: float
    formation_iae_m_s: float
    formation_itae_m_s2: float
    final_formation_error_m: float
    time_to_form_s: float
    transit_start_s: float
    transit_end_s: float
    formation_transit_rms_m: float
    formation_transit_along_rms_m: float
    formation_transit_across_rms_m: float
    path_length_m: list[float]
    peak_heading_rate_dps: list[float]
    rudder_effort_deg2_s: list[float]
    voltage_effort_v2_s: list[float]
    avoidance_switches: list[int]
    avoidance_encounters: list[int]
    max_switches_per_encounter: list[int]
    heading_jumps: list[int]
    rudder_reversals_per_100s: list[float]
    time_held_s: list[float]
    holds: list[dict]
    short_of_goal: list[dict]
    safety_filter_infeasible_steps: int | None = None
    traffic_encounters: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        """Plain dict with NaN written as ``None`` (valid JSON)."""
        return json_safe(asdict(self))

    def save(self, path: str | Path) -> None:
        """Write as JSON."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")


def json_safe(value: Any) -> Any:
    """``value`` with NaN as ``None`` and NumPy scalars as Python numbers, for JSON."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, float | np.floating):
        return None if math.isnan(value) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    return value


def formation_error_vectors(log: SimLog) -> FloatArray:
    """(T, N, 2) [m] each vessel's desired formation point ``c + delta_f,d`` less its position."""
    centre = log.positions.mean(axis=1, keepdims=True)
    offsets = log.leg_offsets[log.leg]  # (T, N, 2): the formation of the leg being sailed
    if log.formation_offsets is not None:
        # Where the guidance set the slots itself (a frame turning with its path), those.
        offsets = np.where(np.isnan(log.formation_offsets), offsets, log.formation_offsets)
    return centre + offsets - log.positions


def formation_errors(log: SimLog) -> FloatArray:
    """(T, N) [m] each vessel's distance to its desired formation point (eq. 17)."""
    return np.linalg.norm(formation_error_vectors(log), axis=-1)


def time_to_form(log: SimLog) -> float:
    """[s] The first time the formation has formed (NaN if never).

    Formed: the RMS over the vessels of their formation errors at most :data:`FORMED_RMS_M`.
    """
    return _formed_at(log, formation_errors(log))


def _formed_at(log: SimLog, errors: FloatArray) -> float:
    """:func:`time_to_form` from the (T, N) formation errors."""
    rms = np.sqrt(np.mean(errors ** 2, axis=1))
    formed = np.flatnonzero(rms <= FORMED_RMS_M)
    return float(log.time[formed[0]]) if formed.size else math.nan


def transit(log: SimLog) -> tuple[float, float]:
    """``(start, end)`` [s] of the transit, in which a formation is meant to be held.

    It starts when the formation has formed (:func:`time_to_form`), or at
    :data:`SETTLING_TIME_S` if that is sooner (or it never forms), and ends when
    the approach to the target begins: the first time the fleet's centre is
    within :data:`APPROACH_DISTANCE_M` of the final target (else the end of
    the run); for a run that starts that near its target (a loop back to
    its start), the first time it comes back within it after being farther.
    Empty (``end <= start``) for a run that never leaves its target's
    neighbourhood.
    """
    return _transit(log, time_to_form(log))


def _transit(log: SimLog, formed: float) -> tuple[float, float]:
    """:func:`transit` from the time the formation formed."""
    start = min(SETTLING_TIME_S, formed) if math.isfinite(formed) else SETTLING_TIME_S
    centre = log.positions.mean(axis=1)
    near = np.linalg.norm(centre - log.target, axis=-1) <= APPROACH_DISTANCE_M
    # A fleet that starts near its target (a loop back to its start) approaches
    # it once it has been away.
    away = np.flatnonzero(~near)
    come = np.flatnonzero(near[away[0]:]) + away[0] if away.size else np.flatnonzero(near)
    end = float(log.time[come[0]]) if come.size else float(log.time[-1])
    return float(start), end


def course_frame(log: SimLog) -> FloatArray:
    """(T, 2) the unit vector of the fleet's course over ground: the centre's velocity.

    Where the centre is (nearly) still, the bearing from it to the target.
    """
    centre = log.positions.mean(axis=1)
    velocity = np.zeros_like(centre)
    if len(log.time) > 1:
        # Each sample's velocity: the mean of the segments that meet there. A live
        # session's log may hold two samples at one instant: such a segment counts 0.
        dt = np.diff(log.time)
        seg = np.diff(centre, axis=0) / np.where(dt > 0, dt, np.inf)[:, None]
        velocity[0], velocity[-1] = seg[0], seg[-1]
        velocity[1:-1] = 0.5 * (seg[:-1] + seg[1:])
    speed = np.linalg.norm(velocity, axis=-1, keepdims=True)
    to_target = log.target - centre
    fallback = to_target / np.maximum(np.linalg.norm(to_target, axis=-1, keepdims=True), 1e-12)
    return np.where(speed > 1e-6, velocity / np.maximum(speed, 1e-12), fallback)


def transit_formation_errors(log: SimLog) -> tuple[float, float, float]:
    """RMS [m] over the transit (:func:`transit`) and the vessels of the formation error.

    Returns:
        ``(whole, along, across)``: of the error, and of its components along
        and across the course (:func:`course_frame`); NaN for an empty transit.
    """
    vectors = formation_error_vectors(log)
    start, end = _transit(log, _formed_at(log, np.linalg.norm(vectors, axis=-1)))
    return _transit_rms(log, vectors, start, end)


def _transit_rms(log: SimLog, vectors: FloatArray, start: float, end: float) -> tuple[float, float, float]:
    """:func:`transit_formation_errors` from the (T, N, 2) error vectors and the transit."""
    inside = (log.time >= start) & (log.time < end)
    if not inside.any():
        return math.nan, math.nan, math.nan
    e = vectors[inside]  # (T', N, 2)
    along_unit = course_frame(log)[inside][:, None, :]
    along = np.sum(e * along_unit, axis=-1)
    across = along_unit[..., 0] * e[..., 1] - along_unit[..., 1] * e[..., 0]
    rms = lambda x: float(np.sqrt(np.mean(x * x)))  # noqa: E731
    return rms(np.linalg.norm(e, axis=-1)), rms(along), rms(across)


def avoidance_levels(log: SimLog) -> np.ndarray:
    """(L,) which of the log's levels are collision avoidance's (``avoid_*``)."""
    return np.array([label.startswith("avoid_") for label in log.labels], dtype=bool)


def avoidance_switches(log: SimLog) -> list[int]:
    """Per vessel, how often one of its avoidance levels switched on or off between samples.

    Empty when the log keeps no levels (a large fleet's).
    """
    if log.active.ndim < 3 or log.active.shape[-1] == 0:
        return []
    active = log.active[:, :, avoidance_levels(log)]  # (T, N, A)
    return [int(x) for x in np.sum(active[1:] != active[:-1], axis=(0, 2))]


def switches_per_encounter(log: SimLog, gap_s: float = ENCOUNTER_GAP_S) -> list[list[int]]:
    """Per vessel, the on/off switches of each of its encounters, by their start.

    An encounter is what one avoidance level of one vessel does while it keeps
    coming back: its activations, run together as long as it is off for less
    than ``gap_s`` in between. Chatter at the edge of a safe circle switches
    it every step or few, all within one encounter; meeting the same obstacle
    or vessel again after sailing away is another. A clean encounter switches
    twice (on, then off); one under way at the start or the end of the log,
    once. Empty when the log keeps no levels (a large fleet's).
    """
    n = len(log.vessel_names)
    if log.active.ndim < 3 or log.active.shape[-1] == 0:
        return []
    active = log.active[:, :, avoidance_levels(log)]  # (T, N, A)
    out = []
    for i in range(n):
        found: list[tuple[float, int]] = []  # (start time, switches) of each encounter
        for a in range(active.shape[2]):
            on = active[:, i, a]
            current: list | None = [float(log.time[0]), 0] if on[0] else None
            off_at = -math.inf
            for k in np.flatnonzero(on[1:] != on[:-1]) + 1:
                t = float(log.time[k])
                if on[k] and (current is None or t - off_at > gap_s):
                    if current is not None:
                        found.append((current[0], current[1]))
                    current = [t, 0]
                assert current is not None  # an "off" follows an "on"
                current[1] += 1
                if not on[k]:
                    off_at = t
            if current is not None:
                found.append((current[0], current[1]))
        out.append([count for _, count in sorted(found)])
    return out


def heading_jumps(log: SimLog, threshold_deg: float = HEADING_JUMP_DEG) -> list[int]:
    """Per vessel, the heading commands that jumped by more than ``threshold_deg`` from the last sample.

    The command is what the autopilot was handed (``log.heading_reference``:
    eq. 7's heading after the drift compensation and any turn-rate limit), or
    eq. 7's heading itself in a log without it (a live session's).
    """
    heading = log.heading if log.heading_reference is None else log.heading_reference
    turn = np.abs(np.angle(np.exp(1j * np.diff(heading, axis=0))))
    return [int(x) for x in np.sum(turn > math.radians(threshold_deg), axis=0)]


def rudder_reversals(log: SimLog, threshold_deg: float = RUDDER_REVERSAL_DEG) -> list[int]:
    """Per vessel, how often the rudder went from beyond ``+threshold`` to beyond ``-threshold`` or back.

    Empty for a log without rudder commands (the kinematic model, a live session).
    """
    if "rudder" not in log.command_names:
        return []
    rudder = log.command[:, :, list(log.command_names).index("rudder")]
    limit = math.radians(threshold_deg)
    side = np.where(rudder > limit, 1, np.where(rudder < -limit, -1, 0))
    out = []
    for s in side.T:
        beyond = s[s != 0]  # the sides it was beyond the threshold on, in order
        out.append(int(np.sum(beyond[1:] != beyond[:-1])))
    return out


def holds(log: SimLog) -> list[dict]:
    """Every time a vessel was held short of its goal, by the watchdog's rule (:data:`HOLD_WINDOW_S`).

    A vessel that has not arrived is held at a sample when, over the
    :data:`HOLD_WINDOW_S` before it, it moved less than :data:`HOLD_MOVE_M`
    net and came closer to its goal by less than :data:`HOLD_PROGRESS` of its
    distance: stopped, or shuttling on the spot (a vessel that sails round an
    obstacle, or creeps to its goal under NSB's small gain, is not held).

    Returns:
        One dict per hold, in time order: ``vessel`` (1-based), ``name``,
        ``since_s`` (the window's start at its first held sample), ``until_s``
        (its last held sample), ``x_m`` and ``y_m`` (where it was held: the
        mean position over the hold).
    """
    t, p = log.time, log.positions
    if log.n_steps < 2:
        return []
    back = np.searchsorted(t, t - HOLD_WINDOW_S, side="left")  # each sample's window start
    full = t - t[back] >= HOLD_WINDOW_S - 0.5 * log.dt  # a whole window behind it
    distance = np.linalg.norm(p - log.goals[None], axis=-1)  # (T, N)
    moved = np.linalg.norm(p - p[back], axis=-1)
    closer = distance[back] - distance
    held = (full[:, None] & ~log.arrived & (moved < HOLD_MOVE_M)
            & (closer < HOLD_PROGRESS * distance[back]))
    out = []
    for i in range(p.shape[1]):
        edges = np.diff(np.concatenate([[0], held[:, i].astype(np.int8), [0]]))
        spans: list[list[int]] = []  # [first sample, end sample) of each hold, its window included
        for first, end in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
            if spans and back[first] <= spans[-1][1] - 1:
                spans[-1][1] = int(end)  # held again within its own last window: the same hold
            else:
                spans.append([int(back[first]), int(end)])
        for lo, hi in spans:
            where = p[lo:hi, i].mean(axis=0)
            out.append({"vessel": i + 1, "name": log.vessel_names[i], "since_s": float(t[lo]),
                        "until_s": float(t[hi - 1]), "x_m": float(where[0]), "y_m": float(where[1])})
    return sorted(out, key=lambda h: (h["since_s"], h["vessel"]))


def short_of_goal(log: SimLog, held: list[dict] | None = None) -> list[dict]:
    """The vessels that had not arrived when the run ended, unless every vessel did.

    Args:
        log: the run.
        held: its holds (:func:`holds`; found again if not given).

    Returns:
        One dict per such vessel, by number: ``vessel`` (1-based), ``name``,
        ``x_m``, ``y_m`` (its last position), ``distance_m`` (to its goal),
        ``held`` (whether the watchdog found it held at the end) and
        ``held_since_s`` (since when, else ``None``).
    """
    if log.completed or log.n_steps == 0:
        return []
    held = holds(log) if held is None else held
    end = float(log.time[-1])
    out = []
    for i in np.flatnonzero(~log.arrived[-1]):
        at = log.positions[-1, i]
        last = [h for h in held if h["vessel"] == i + 1 and h["until_s"] >= end - log.dt]
        out.append({"vessel": int(i) + 1, "name": log.vessel_names[i], "x_m": float(at[0]),
                    "y_m": float(at[1]), "distance_m": float(np.linalg.norm(at - log.goals[i])),
                    "held": bool(last), "held_since_s": last[0]["since_s"] if last else None})
    return out


def short_text(entry: dict) -> str:
    """A vessel short of its goal (:func:`short_of_goal`) in words.

    "USV2 held near (120.0, 35.2) m since t = 300 s, 42.0 m short of its goal", or
    "USV3 still under way at (80.5, -3.1) m, 120.5 m short of its goal".
    """
    where = f"({entry['x_m']:.1f}, {entry['y_m']:.1f}) m"
    state = (f"held near {where} since t = {entry['held_since_s']:.0f} s" if entry["held"]
             else f"still under way at {where}")
    return f"{entry['name']} {state}, {entry['distance_m']:.1f} m short of its goal"


def hold_text(hold: dict) -> str:
    """One hold (:func:`holds`) in words: "USV1 held near (120.0, 35.2) m from t = 300 s to 900 s"."""
    return (f"{hold['name']} held near ({hold['x_m']:.1f}, {hold['y_m']:.1f}) m from t = "
            f"{hold['since_s']:.0f} s to {hold['until_s']:.0f} s")


def inter_vessel_distances(log: SimLog) -> FloatArray:
    """(T, N, N) [m] distances between vessels at the logged samples."""
    p = log.positions
    return np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=-1)


def _closest_pair(log: SimLog) -> tuple[float, float, list[int]]:
    p = log.positions
    n = p.shape[1]
    if n < 2:
        return math.nan, math.nan, []
    i, j = np.triu_indices(n, 1)
    rel = p[:, i] - p[:, j]  # (T, P, 2)
    if rel.shape[0] == 1:
        dist, tau = np.linalg.norm(rel, axis=-1), np.zeros(rel.shape[:2])
    else:
        dist, tau = segment_min_distance(rel[:-1], rel[1:])
    k, q = np.unravel_index(int(np.argmin(dist)), dist.shape)
    t = log.time[k] + tau[k, q] * log.dt
    return float(dist[k, q]), float(t), [int(i[q]) + 1, int(j[q]) + 1]


def _closest_obstacle(log: SimLog) -> tuple[float, float, int, int]:
    """Closest approach to any obstacle's boundary: value, time, vessel and obstacle (1-based).

    At the logged samples for every obstacle; for a fixed circle also on the
    straight segment sailed between samples, so a corner cut between two
    samples is not missed.
    """
    n_obs = len(log.obstacle_specs)
    if n_obs == 0:
        return math.nan, math.nan, 0, 0
    clearance = log.obstacle_distance.copy()  # (T, N, M)
    time = np.broadcast_to(log.time[:, None, None], clearance.shape).copy()
    p = log.positions
    for k, o in enumerate(log.obstacle_specs):
        fixed_circle = o["shape"] == "circle" and not spec_moves(o)
        if not fixed_circle or p.shape[0] < 2:
            continue
        rel = p - np.asarray(o["centre"], dtype=float)
        dist, tau = segment_min_distance(rel[:-1], rel[1:])
        seg = dist - o["radius"]
        better = seg < clearance[:-1, :, k]
        clearance[:-1, :, k] = np.where(better, seg, clearance[:-1, :, k])
        time[:-1, :, k] = np.where(better, log.time[:-1, None] + tau * log.dt, time[:-1, :, k])
    step, vessel, obstacle = (int(i) for i in np.unravel_index(int(np.argmin(clearance)), clearance.shape))
    return (float(clearance[step, vessel, obstacle]), float(time[step, vessel, obstacle]), vessel + 1,
            obstacle + 1)


def compute_metrics(log: SimLog) -> Metrics:
    """All :class:`Metrics` of ``log``."""
    speed = log.speed
    arrivals = log.arrival_times()
    sailing = float(np.max(arrivals)) if np.all(np.isfinite(arrivals)) else math.nan
    # The formation's errors once, for every figure made of them.
    vectors = formation_error_vectors(log)
    ferr = np.linalg.norm(vectors, axis=-1)
    formed = _formed_at(log, ferr)
    start, end = _transit(log, formed)
    in_transit, along, across = _transit_rms(log, vectors, start, end)
    dist, dist_t, pair = _closest_pair(log)
    clear, clear_t, clear_v, clear_o = _closest_obstacle(log)
    steps = np.linalg.norm(np.diff(log.positions, axis=0), axis=-1)
    unbounded = np.linalg.norm(log.unbounded_velocity, axis=-1)
    saturated = np.any(unbounded > log.v_max[None, :] + SPEED_TOL, axis=1)
    mean_error = ferr.mean(axis=1)
    held = holds(log)
    encounters = switches_per_encounter(log)
    duration = float(log.time[-1] - log.time[0]) if log.n_steps else 0.0
    if log.model == "kinematic":
        turn = np.abs(np.angle(np.exp(1j * np.diff(log.actual_heading, axis=0)))) / log.dt
        peak_rate = turn.max(axis=0) if turn.size else np.zeros(log.positions.shape[1])
        rudder, voltage = [], []
    else:
        peak_rate = np.abs(log.yaw_rate).max(axis=0)
        names = list(log.command_names)
        # A live session logs the heading and speed it sent, not the boats'
        # rudder and voltage: no effort figures then.
        rudder = list(np.sum(np.degrees(log.command[:, :, names.index("rudder")]) ** 2, axis=0)
                      * log.dt) if "rudder" in names else []
        voltage = list(np.sum(log.command[:, :, names.index("voltage")] ** 2, axis=0)
                       * log.dt) if "voltage" in names else []
    return Metrics(
        scenario=log.scenario,
        method=log.method,
        completed=log.completed,
        interrupted=log.interrupted,
        steps=log.n_steps,
        sailing_time_s=sailing,
        arrival_times_s=[float(a) for a in arrivals],
        max_expected_speed_mps=float(speed.max()),
        usv1_max_expected_speed_mps=float(speed[:, 0].max()),
        max_unbounded_speed_mps=float(np.linalg.norm(log.unbounded_velocity, axis=-1).max()),
        speed_bound_violations=int(np.sum(speed > log.v_max[None, :] + SPEED_TOL)),
        min_inter_vessel_distance_m=dist,
        min_inter_vessel_time_s=dist_t,
        min_inter_vessel_pair=pair,
        min_obstacle_clearance_m=clear,
        min_obstacle_clearance_time_s=clear_t,
        min_obstacle_clearance_vessel=clear_v,
        min_obstacle_clearance_obstacle=clear_o,
        saturated_time_s=float(saturated.sum() * log.dt),
        formation_rms_error_m=float(np.sqrt(np.mean(ferr * ferr))),
        formation_iae_m_s=float(mean_error.sum() * log.dt),
        formation_itae_m_s2=float(np.sum(log.time * mean_error) * log.dt),
        final_formation_error_m=float(ferr[-1].max()),
        time_to_form_s=formed,
        transit_start_s=start,
        transit_end_s=end,
        formation_transit_rms_m=in_transit,
        formation_transit_along_rms_m=along,
        formation_transit_across_rms_m=across,
        path_length_m=[float(x) for x in steps.sum(axis=0)],
        peak_heading_rate_dps=[float(np.degrees(r)) for r in peak_rate],
        rudder_effort_deg2_s=[float(x) for x in rudder],
        voltage_effort_v2_s=[float(x) for x in voltage],
        avoidance_switches=avoidance_switches(log),
        avoidance_encounters=[len(e) for e in encounters],
        max_switches_per_encounter=[max(e, default=0) for e in encounters],
        heading_jumps=heading_jumps(log),
        rudder_reversals_per_100s=[100.0 * r / max(duration, log.dt) for r in rudder_reversals(log)],
        time_held_s=[float(sum(h["until_s"] - h["since_s"] for h in held if h["vessel"] == i + 1))
                     for i in range(log.positions.shape[1])],
        holds=held,
        short_of_goal=short_of_goal(log, held),
        safety_filter_infeasible_steps=safety_filter_infeasible_steps(log),
        traffic_encounters=assess_encounters(log),
    )


def safety_filter_infeasible_steps(log: SimLog) -> int | None:
    """Vessel-steps on plans the safety filter could not make safe (the safest taken); None: filter off."""
    status = getattr(log, "filter_status", None)
    if status is None:
        return None
    return int(np.count_nonzero(status == INFEASIBLE_SAFEST))
