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

Then the paths (``[mission.path]``, line-of-sight guidance of the centre with
the formation frame turning with the tangent): round the ellipse of
``scenarios/examples/ellipse-loop.toml`` (a = 70 m, b = 40 m, three vessels,
NSB, formation gain 0.05 1/s) the time to form, the time constant of the
formation error's decay (fitted to ln RMS while the fleet forms; 1 / 0.05 =
20 s expected), the RMS and the largest error from formed to arrival, and the
steady error a bend would leave without the feed-forward of the slots'
motion (``kappa_max U |delta| / lambda_f``, computed, not run); along the
rounded lanes of ``scenarios/examples/survey-path.toml`` (ANSB, Dolphin-I
and kinematic) the figures of the table above.

Run: ``python benchmarks/formation_readings.py``. Not a speed benchmark: every
figure is a property of the runs, the same on every machine;
docs/paper-reproduction.md quotes them.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from musv.metrics import compute_metrics, formation_errors, time_to_form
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
        # A path is followed by the fleet's centre: the barycentre reading only.
        for reading in READINGS if s.path is None else ("barycentre",):
            out.append((f"gallery {path.stem}", read_as(s, reading)[0]))
    survey = load_scenario(bundled_scenarios("examples") / "survey-path.toml")
    out.append(("survey-path, kinematic 1 s", replace(survey, simulation=replace(survey.simulation,
                                                                                 model="kinematic", dt=1.0))))
    return out


def ellipse() -> None:
    """The ellipse criterion of issue 15: the decay, and the error all the way round."""
    s = load_scenario(bundled_scenarios("examples") / "ellipse-loop.toml")
    log = simulate(s)
    m = compute_metrics(log)
    rms = np.sqrt(np.mean(formation_errors(log) ** 2, axis=1))
    formed = time_to_form(log)
    window = (rms <= rms[0]) & (rms >= 0.02 * rms[0]) & (log.time <= 200.0)
    window &= np.cumprod(window) > 0
    tau = -1.0 / np.polyfit(log.time[window], np.log(rms[window]), 1)[0]
    after = (log.time >= formed) & (log.time <= m.sailing_time_s)
    lam = s.guidance.params["formation"].gain_per_s
    assert s.path is not None
    a, b = s.path.semi_axes
    speed = s.path.speed if s.path.speed is not None else float(s.v_max().min())
    radius = float(np.linalg.norm(s.formation_body(), axis=1).max())
    print(f"\nellipse-loop (a = {a:g} m, b = {b:g} m, {s.n_vessels} vessels, NSB, lambda_f = {lam:g} 1/s):")
    print(f"  formed at {formed:.1f} s; error decay time constant {tau:.2f} s (1 / lambda_f = {1 / lam:g} s, "
          f"{100 * (tau * lam - 1):+.1f} %)")
    lap = math.sqrt(np.mean(rms[after] ** 2))
    settled = after & (log.time >= formed + 5.0 / lam)
    print(f"  formed to arrival ({m.sailing_time_s:.1f} s): RMS {lap:.3f} m, "
          f"largest {rms[after].max():.3f} m; five time constants on, largest {rms[settled].max():.3f} m")
    print(f"  without the feed-forward, the tightest bend would leave "
          f"kappa_max U |delta| / lambda_f = {max(a, b) / min(a, b) ** 2 * speed * radius / lam:.1f} m")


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
    ellipse()


if __name__ == "__main__":
    main()
