"""Study: a fleet meets one ship, in each of DNV's encounter classes, on both vessel models.

A pentagon of five USVs (15 m, ANSB, the barycentre reading, ``v_max``
1 m/s, vessel safe distance 5 m) sails from (0, 0) to (500, 0) m. One ship
(16 m by 5 m: a hull circle of 8.4 m; a safe domain of 40 m) meets it
where the fleet's centre is at t = 200 s, (200, 0) m, give or take 10 m:

* ``head-on``, ``crossing-give-way`` (the ship from starboard),
  ``crossing-stand-on`` (from port) and ``overtaking-stand-on`` (the ship
  overtakes the fleet): the ship at 1-5 m/s (overtaking: 1.5-5 m/s, faster
  than the fleet);
* ``overtaking-give-way`` (the fleet overtakes the ship): the ship at
  0.25-0.75 of the fleet's speed, DNV's band for it.

The ship's course is drawn at random and kept when the encounter it makes
with the fleet's centre two minutes before the meeting (the risk horizon of
``musv.encounters``) is of the class sought, by ``musv.traffic.classify``
(DNV's ``determine_colreg``): the generator's own way of placing ships.

Each run is simulated (``musv.simulate.simulate``) and assessed
(``musv.encounters.assess_encounters``). Per class and model it prints the
runs that arrived, the runs in which every vessel stayed outside the ship's
safe domain and those in which one reached its hull, the vessel encounters
(vessels at risk) whose assessed class is the one sought, and those whose
action is the COLREGs': a turn to starboard giving way head-on or crossing
(rules 14, 15), keeping out of the domain when overtaking (rule 13), no
turn to port standing on in a crossing (rule 17(c); the ship never gives
way, so the vessel must act in the end, 17(b)), the course held when being
overtaken (rule 17(a)(i)); and the runs in which every vessel
at risk turned to the same side; how many of the vessels at risk took each
action; with the filter, the vessel-steps it found infeasible.

Run: ``python benchmarks/encounters.py [--runs N] [--nominal-runs N] [--seed S]
[--safety-filter [musv|pyrvo|cbf-qp]]`` (defaults 100 and 20 per class;
``--safety-filter`` switches on ``[guidance.safety_filter]`` at its defaults,
which keeps a vessel out of a ship's safe domain, docs/safety.md; ``pyrvo``
or ``cbf-qp``, a comparison method, kinematic runs only). Not a speed benchmark: every figure is a
property of the runs; the wall time is printed for orientation only.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from musv.encounters import EDGE, assess_encounters
from musv.metrics import compute_metrics
from musv.scenario import Scenario, parse_scenario
from musv.simulate import simulate
from musv.traffic import Encounter, classify, relative_bearings

MEET_TIME_S = 200.0
MEET_X_M = 200.0
FLEET_SPEED = 1.0
HORIZON_S = 120.0
LENGTH_M, BEAM_M, DOMAIN_M = 16.0, 5.0, 40.0

CLASSES = (Encounter.HEAD_ON, Encounter.CROSSING_GIVE_WAY, Encounter.CROSSING_STAND_ON,
           Encounter.OVERTAKING_STAND_ON, Encounter.OVERTAKING_GIVE_WAY)


def ship_speeds(kind: Encounter) -> tuple[float, float]:
    """[m/s] the band the ship's speed is drawn from."""
    if kind is Encounter.OVERTAKING_GIVE_WAY:
        return 0.25 * FLEET_SPEED, 0.75 * FLEET_SPEED
    if kind is Encounter.OVERTAKING_STAND_ON:
        return 1.5 * FLEET_SPEED, 5.0
    return 1.0, 5.0


def draw_ship(kind: Encounter, rng: np.random.Generator) -> dict:
    """A ``[[traffic]]`` table whose encounter with the fleet's centre is of class ``kind``."""
    while True:
        speed = float(rng.uniform(*ship_speeds(kind)))
        course = float(rng.uniform(-math.pi, math.pi))
        radius, angle = 10.0 * math.sqrt(rng.random()), rng.uniform(0.0, 2.0 * math.pi)
        meet = np.array([MEET_X_M + radius * math.cos(angle), radius * math.sin(angle)])
        velocity = speed * np.array([math.cos(course), math.sin(course)])
        onset = MEET_TIME_S - HORIZON_S
        own = np.array([MEET_X_M - HORIZON_S * FLEET_SPEED, 0.0])
        ship = meet - HORIZON_S * velocity
        if classify(*relative_bearings(own, 0.0, ship, course)) is kind:
            start = meet - MEET_TIME_S * velocity
            assert onset > 0.0
            return {"name": "ship", "length_m": LENGTH_M, "beam_m": BEAM_M, "safe_domain_m": DOMAIN_M,
                    "position_m": [float(start[0]), float(start[1])],
                    "course_deg": math.degrees(course), "speed_mps": speed}


def scenario(ship: dict, model: str, safety_filter: str | None) -> Scenario:
    """The fleet's mission with ``ship`` in traffic, on ``model``, with the safety filter of that method."""
    sim = ({"model": "nomoto", "dt_s": 0.1, "max_time_s": 1500.0, "speed_reference": "projected"}
           if model == "nomoto" else {"model": "kinematic", "dt_s": 1.0, "max_time_s": 1500.0})
    return parse_scenario({
        "scenario": {"name": "encounter"},
        "simulation": sim,
        "mission": {"target_m": [500.0, 0.0]},
        "formation": {"shape": "polygon", "size_m": 15.0},
        "guidance": {"method": "ansb", "task_set": "barycentre",
                     "target_reaching": {"regulation_radius_m": 70.0},
                     "collision_avoidance": {"vessel_safe_distance_m": 5.0},
                     "safety_filter": {"enabled": safety_filter is not None,
                                       "method": safety_filter or "musv"}},
        "fleet": {"v_max_mps": FLEET_SPEED},
        "vessel": [{"position_m": [0.0, y]} for y in (-12.0, -6.0, 0.0, 6.0, 12.0)],
        "traffic": [ship],
    })


def conduct_right(kind: str, action: str, clear: bool) -> bool:
    """Whether ``action`` is what the COLREGs ask of the vessel in an encounter of class ``kind``.

    ``clear``: the vessel kept out of the ship's safe domain.
    """
    if kind in ("head-on", "crossing-give-way"):
        return action == "starboard"  # rules 14, 15
    if kind == "overtaking-give-way":
        return clear  # rule 13: keep out of the way of the vessel overtaken, by any action
    if kind == "crossing-stand-on":
        # Rule 17(a)(i) holds course; a ship sailed here never gives way, so the vessel must
        # act in the end (17(b)), and then not to port for a ship on its port side (17(c)).
        return action != "port"
    return action == "held course"  # overtaken: rule 17(a)(i)


def share(part: int, whole: int) -> str:
    """``part`` as a percentage of ``whole``."""
    return f"{100.0 * part / whole:.0f} %" if whole else "-"


def study(model: str, n_runs: int, rng: np.random.Generator, safety_filter: str | None) -> None:
    """One line per class."""
    for kind in CLASSES:
        t0 = time.perf_counter()
        arrived = clear = contact = same_side = infeasible = infeasible_runs = 0
        actions: dict[str, int] = {}
        at_risk = class_right = action_right = 0
        closest = math.inf
        for k in range(n_runs):
            print(f"\r  {model} {kind.label}: run {k + 1} of {n_runs}", end="", file=sys.stderr, flush=True)
            log = simulate(scenario(draw_ship(kind, rng), model, safety_filter))
            records = assess_encounters(log)
            metrics = compute_metrics(log)
            arrived += bool(metrics.completed)
            steps = metrics.safety_filter_infeasible_steps or 0
            infeasible += steps
            infeasible_runs += steps > 0
            nearest = min(r["closest_m"] for r in records)
            closest = min(closest, nearest)
            clear += nearest >= DOMAIN_M - EDGE
            contact += any(r["contact"] for r in records)
            met = [r for r in records if r["onset_s"] is not None]
            at_risk += len(met)
            class_right += sum(r["class"] == kind.label for r in met)
            action_right += sum(conduct_right(kind.label, r["action"],
                                              r["closest_m"] >= DOMAIN_M - EDGE) for r in met)
            for r in met:
                actions[r["action"]] = actions.get(r["action"], 0) + 1
            sides = {r["action"] for r in met if r["action"] in ("starboard", "port")}
            same_side += len(sides) <= 1
        print("\r" + " " * 60 + "\r", end="", file=sys.stderr)
        print(f"{model:9s} {kind.label:20s} {n_runs} runs: arrived {share(arrived, n_runs)}; "
              f"outside the domain {share(clear, n_runs)}, hull reached in {contact} "
              f"(closest {closest:.1f} m); {at_risk} vessels at risk: class right "
              f"{share(class_right, at_risk)}, conduct right {share(action_right, at_risk)}; "
              f"one side in {share(same_side, n_runs)}; actions "
              + ", ".join(f"{a} {c}" for a, c in sorted(actions.items()))
              + (f"; infeasible vessel-steps {infeasible} in {infeasible_runs} runs" if safety_filter else "")
              + (f"; filter {safety_filter}" if safety_filter else "")
              + "  "
              f"[{time.perf_counter() - t0:.0f} s wall]", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=100, help="kinematic runs per class (0: skip)")
    parser.add_argument("--nominal-runs", type=int, default=20, help="Dolphin-I runs per class (0: skip)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--safety-filter", nargs="?", const="musv", choices=("musv", "pyrvo", "cbf-qp"),
                        help="switch on [guidance.safety_filter] (its defaults) in every run, musv's own "
                             "or a comparison method (pyrvo, cbf-qp: kinematic runs only)")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    print(f"ship {LENGTH_M:g} m x {BEAM_M:g} m, safe domain {DOMAIN_M:g} m; "
          f"fleet of 5 at {FLEET_SPEED:g} m/s, meeting at ({MEET_X_M:g}, 0) m, t = {MEET_TIME_S:g} s")
    if args.runs:
        study("kinematic", args.runs, rng, args.safety_filter)
    if args.nominal_runs and args.safety_filter in (None, "musv"):
        study("nomoto", args.nominal_runs, rng, args.safety_filter)


if __name__ == "__main__":
    main()
