"""Study: the formation under the two readings of its tasks, on the paper's missions.

Runs the paper's kinematic conditions 1-3 (NSB and ANSB), its four
nominal-model cases and the gallery (``scenarios/examples/``) under the
per-vessel reading (the paper's scenario files as they are) and the
barycentre reading (``[guidance] task_set = "barycentre"``), the nominal cases
also with the crossing-free slot assignment (``[formation] assignment =
"optimal"``), and prints for each run what a
formation controller is judged by: the sailing time, the formation's RMS error
in transit and its components along and across the course
(:func:`musv.metrics.transit`), the time to form, the peak planned speed and
the closest approach of two vessels.

Run: ``python benchmarks/formation_readings.py``. Not a speed benchmark: every
figure is a property of the runs, the same on every machine;
docs/paper-reproduction.md quotes them.
"""

from __future__ import annotations

from dataclasses import replace

from musv.metrics import compute_metrics
from musv.scenario import Scenario, load_scenario
from musv.simulate import simulate
from musv.studies.paper import bundled_scenarios, nominal_scenarios, paper_scenarios, read_as

READINGS = ("per-vessel", "barycentre")


def runs() -> list[tuple[str, Scenario]]:
    """``(label, scenario)`` of every run of the study, in the order printed."""
    out = []
    for s in paper_scenarios():
        cond = int(s.reference["condition"])
        for method in ("nsb", "ansb"):
            for reading in READINGS:
                out.append((f"condition {cond} {method.upper()}", read_as(s.with_method(method), reading)[0]))
    for s in nominal_scenarios():
        label = f"nominal {s.guidance.method.upper()} {s.reference['safe_distance_m']:g} m"
        for reading in READINGS:
            out.append((label, read_as(s, reading)[0]))
        optimal = replace(s, formation=replace(s.formation, assignment="optimal"))
        out.append((label + ", optimal slots", read_as(optimal, "barycentre")[0]))
    for path in sorted(bundled_scenarios("examples").glob("*.toml")):
        s = load_scenario(path)
        for reading in READINGS:
            out.append((f"gallery {path.stem}", read_as(s, reading)[0]))
    return out


def main() -> None:
    """Print one line per run."""
    header = ("run", "reading", "sailing (s)", "transit RMS (m)", "along (m)", "across (m)", "formed at (s)",
              "peak speed (m/s)", "closest USVs (m)", "safe distance (m)")
    print(" | ".join(header))
    for label, scenario in runs():
        m = compute_metrics(simulate(scenario))
        values = (m.sailing_time_s, m.formation_transit_rms_m, m.formation_transit_along_rms_m,
                  m.formation_transit_across_rms_m, m.time_to_form_s, m.max_expected_speed_mps,
                  m.min_inter_vessel_distance_m)
        digits = (0, 2, 2, 2, 1, 2, 2)
        cells = [f"{v:.{d}f}" for v, d in zip(values, digits, strict=True)]
        safe = scenario.guidance.params["collision_avoidance"].vessel_safe_distance_m
        print(" | ".join([label, scenario.guidance.task_set, *cells, f"{safe:g}"]), flush=True)


if __name__ == "__main__":
    main()
