"""Each encounter of a logged run with a ship in traffic: its COLREG class, the action, the breaches.

:func:`assess_encounters` reads a :class:`musv.log.SimLog` whose scenario
had ``[[traffic]]`` ships (:mod:`musv.traffic` holds the ships, the closest
point of approach and the classification); ``metrics.json`` carries its
records as ``traffic_encounters``, the report and ``musv run`` print them
with :func:`encounter_text`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from musv.geometry import FloatArray, segment_min_distance
from musv.log import SimLog
from musv.traffic import (
    Encounter,
    EncounterCriteria,
    classify,
    closest_point_of_approach,
    relative_bearings,
    vessel_action,
)


def _velocities(positions: FloatArray, time: FloatArray) -> FloatArray:
    """(T, ..., 2) [m/s] the velocity sailed from each sample to the next (the last repeated)."""
    if len(time) < 2:
        return np.zeros_like(positions)
    v = np.diff(positions, axis=0) / np.diff(time).reshape((-1,) + (1,) * (positions.ndim - 1))
    return np.concatenate([v, v[-1:]], axis=0)


#: [m] a vessel closer than the domain by less than this is on its edge, not in it: the safety
#: filter holds a vessel on the edge, which rounding (and a hull's lag) puts either side; a
#: centimetre is below any boat's position fix.
EDGE = 0.01


def assess_encounters(log: SimLog, criteria: EncounterCriteria | None = None) -> list[dict[str, Any]]:
    """Each (ship, vessel) pair of a run: its class, the action taken, the closest approach, the breaches.

    The risk of collision begins (rule 7) at the first logged sample at which
    the ship's DCPA to the vessel, from both velocities over ground then, is
    inside the ship's safe domain with a TCPA neither past nor beyond
    ``criteria.risk_horizon``. The class is taken there, from the vessel's
    heading and the ship's course. The action is the vessel's
    (:func:`musv.traffic.vessel_action`) until its closest approach: a turn
    to ``starboard`` or ``port``, ``slowed`` (or stopped, or backed), or
    ``held course``. A pair never at risk has the class ``no-risk``, and no
    action. The closest approach (to the ship's centre) is taken at the
    samples and on the straight segments between.

    Breaches: the safe domain entered (by more than :data:`EDGE`), or the
    hull's circle (``contact``); a turn to port by a vessel giving way
    head-on (rule 14) or crossing (rule 15, which has it pass astern of the
    ship), or standing on in a crossing with the ship to port (rule 17(c)).
    """
    criteria = criteria or EncounterCriteria()
    out: list[dict[str, Any]] = []
    if not getattr(log, "traffic", ()) or log.n_steps == 0:
        return out
    time = log.time
    own_velocity = _velocities(log.positions, time)  # (T, N, 2)
    for ship in log.traffic:
        q = int(ship["obstacle"])
        centres = log.obstacle_centres[:, q]  # (T, 2)
        ship_velocity = _velocities(centres, time)
        domain, hull = float(ship["domain"]), float(ship["hull_radius"])
        for i, name in enumerate(log.vessel_names):
            rel = centres - log.positions[:, i]
            dcpa, tcpa = closest_point_of_approach(rel, ship_velocity - own_velocity[:, i])
            seg, _ = segment_min_distance(rel[:-1], rel[1:]) if log.n_steps > 1 else (np.hypot(*rel.T), None)
            # Where the ship's centre is not known (an AIS ship before its first report and
            # after its last, musv.bridges.ship_slots.heard_traffic) there is no approach.
            seg = np.where(np.isnan(seg), np.inf, seg)
            closest_step = int(np.argmin(seg))
            closest = float(seg[closest_step])
            at_risk = np.flatnonzero((dcpa < domain) & (tcpa >= 0.0) & (tcpa <= criteria.risk_horizon))
            record: dict[str, Any] = {
                "ship": ship["name"], "vessel": i + 1, "vessel_name": name, "domain_m": domain,
                "closest_m": closest, "closest_time_s": float(time[closest_step]),
                "entered_domain": closest < domain - EDGE, "contact": closest < hull,
            }
            breaches = []
            if closest < hull:
                breaches.append(f"contact: {closest:.2f} m from the ship's centre, inside its hull's "
                                f"{hull:.2f} m circle")
            elif closest < domain - EDGE:
                breaches.append(f"entered the safe domain: {closest:.3f} m of {domain:.3f} m")
            if at_risk.size == 0:
                record.update({"class": Encounter.NO_RISK.label, "onset_s": None, "action": None,
                               "turn_deg": None})
            else:
                k = int(at_risk[0])
                heading = float(log.actual_heading[k, i])
                ship_heading = math.atan2(ship_velocity[k, 1], ship_velocity[k, 0])
                beta, alpha = relative_bearings(log.positions[k, i], heading, centres[k], ship_heading)
                kind = classify(beta, alpha, criteria)
                end = max(closest_step, k)
                action, turn = vessel_action(log.actual_heading[k:end + 1, i], log.actual_speed[k:end + 1, i])
                record.update({
                    "class": kind.label, "onset_s": float(time[k]),
                    "range_at_onset_m": float(np.hypot(*rel[k])),
                    "dcpa_at_onset_m": float(dcpa[k]), "tcpa_at_onset_s": float(tcpa[k]),
                    "bearing_deg": math.degrees(beta), "aspect_deg": math.degrees(alpha),
                    "action": action, "turn_deg": math.degrees(turn),
                })
                if action == "port" and kind in (Encounter.HEAD_ON, Encounter.CROSSING_GIVE_WAY):
                    rule = "14" if kind is Encounter.HEAD_ON else "15"
                    breaches.append(f"turned to port giving way {kind.label} (rule {rule})")
                if action == "port" and kind is Encounter.CROSSING_STAND_ON:
                    breaches.append("turned to port for a ship on its port side (rule 17(c))")
            record["breaches"] = breaches
            out.append(record)
    return out


def encounter_text(record: dict[str, Any]) -> str:
    """One line for the console and the report: who met whom, how, and what went wrong."""
    head = f"{record['vessel_name']} and {record['ship']}: {record['class']}"
    if record["onset_s"] is not None:
        head += (f" from t = {record['onset_s']:.0f} s, {record['action']}"
                 + (f" ({record['turn_deg']:+.0f}°)" if record["action"] in ("starboard", "port") else ""))
    head += f"; closest {record['closest_m']:.1f} m at t = {record['closest_time_s']:.0f} s"
    return head + "".join(f"; {b}" for b in record["breaches"])
