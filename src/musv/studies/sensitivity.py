"""How the results move with each interpretation of what the paper leaves open.

``musv sensitivity`` reruns the paper's kinematic conditions with one
interpretation changed at a time (r_c, r_f, pentagon size, inter-vessel safe
distance, arrival tolerance, moving-vessel compensation, projection,
inter-vessel rule, condition 3's obstacle), and the nominal-model ANSB cases
with the speed reference changed, and writes ``sensitivity.md`` /
``sensitivity.csv`` (the "condition" column holds the safe distance for the
nominal-model rows).
The numbers in docs/paper-reproduction.md come from this command.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

from musv.metrics import compute_metrics
from musv.scenario import Scenario
from musv.simulate import simulate
from musv.studies.paper import METHOD_ORDER, nominal_scenarios, paper_scenarios


def _param(kind: str, **changes) -> Callable[[Scenario], Scenario]:
    def apply(s: Scenario) -> Scenario:
        params = dict(s.guidance.params)
        params[kind] = replace(params[kind], **changes)
        return replace(s, guidance=replace(s.guidance, params=params))
    return apply


def _size(size: float) -> Callable[[Scenario], Scenario]:
    return lambda s: replace(s, formation=replace(s.formation, size=size))


def _tolerance(tol: float) -> Callable[[Scenario], Scenario]:
    return lambda s: replace(s, simulation=replace(s.simulation, arrival_tolerance=tol))


def _projection(name: str) -> Callable[[Scenario], Scenario]:
    return lambda s: replace(s, guidance=replace(s.guidance, projection=name))


def _condition3_obstacle(centre: tuple[float, float]) -> Callable[[Scenario], Scenario]:
    def apply(s: Scenario) -> Scenario:
        if s.reference.get("condition") != 3:
            return s
        return replace(s, obstacles=tuple(replace(o, centre=centre) for o in s.obstacles))
    return apply


@dataclass(frozen=True)
class Variation:
    """One interpretation changed from the shipped scenario files."""

    label: str
    apply: Callable[[Scenario], Scenario]
    methods: tuple[str, ...] = METHOD_ORDER
    conditions: tuple[int, ...] = (1, 2, 3)


VARIATIONS: tuple[Variation, ...] = (
    Variation("as shipped", lambda s: s),
    *(Variation(f"r_c = {v:g} m", _param("target_reaching", regulation_radius_m=v), ("ansb",))
      for v in (40.0, 55.0, 85.0, 100.0)),
    *(Variation(f"r_f = {v:g} m", _param("formation", threshold_m=v), ("ansb",))
      for v in (5.0, 20.0)),
    *(Variation(f"pentagon circumradius = {v:g} m", _size(v)) for v in (15.0, 25.0)),
    *(Variation(f"vessel safe distance = {v:g} m",
                _param("collision_avoidance", vessel_safe_distance_m=v)) for v in (3.0, 8.0)),
    *(Variation(f"arrival tolerance = {v:g} m", _tolerance(v)) for v in (1.0, 5.0)),
    Variation("no moving-vessel compensation (literal eq. 12)",
              _param("collision_avoidance", compensate_vessel_motion=False)),
    Variation("augmented projection", _projection("augmented")),
    Variation("symmetric inter-vessel rule",
              _param("collision_avoidance", inter_vessel_rule="symmetric")),
    Variation("condition 3 obstacle at (300, 10) m", _condition3_obstacle((300.0, 10.0)),
              conditions=(3,)),
)

def _speed_reference(name: str) -> Callable[[Scenario], Scenario]:
    return lambda s: replace(s, simulation=replace(s.simulation, speed_reference=name))


#: Nominal-model (IV.D) ANSB cases rerun with one choice changed.
NOMINAL_VARIATIONS: tuple[tuple[str, Callable[[Scenario], Scenario]], ...] = (
    ("nominal model, as shipped", lambda s: s),
    ("nominal model, speed reference = planned speed (Fig. 5)", _speed_reference("planned")),
)

COLUMNS = ("sailing_time_s", "max_expected_speed_mps", "min_inter_vessel_distance_m",
           "min_obstacle_clearance_m", "formation_rms_error_m")


def _run(job: tuple[int, str, Scenario]) -> tuple[int, str, dict]:
    index, method, scenario = job
    m = compute_metrics(simulate(scenario.with_method(method))).to_dict()
    return index, method, {c: m[c] for c in COLUMNS}


def paper_sensitivity(out: str | Path = "results/sensitivity", workers: int = 2,
                      report: Callable[[str], None] = print) -> list[dict]:
    """Run every :data:`VARIATIONS` entry; write ``sensitivity.md`` and ``.csv``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    base = {int(s.reference["condition"]): s for s in paper_scenarios()}
    jobs, keys = [], []
    for v_index, var in enumerate(VARIATIONS):
        for cond in var.conditions:
            for method in var.methods:
                keys.append((v_index, cond, method))
                jobs.append((len(jobs), method, var.apply(base[cond])))
    labels = [VARIATIONS[v].label for v, _, _ in keys]
    for label, apply in NOMINAL_VARIATIONS:
        for s in nominal_scenarios():
            if s.guidance.method == "ansb":
                safe = s.reference.get("safe_distance_m", 0)
                keys.append((-1, f"{safe:g} m", "ansb"))
                labels.append(label)
                jobs.append((len(jobs), "ansb", apply(s)))
    rows: list[dict] = [{}] * len(jobs)
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for done, (index, _method, result) in enumerate(pool.map(_run, jobs), 1):
            _, cond, method = keys[index]
            rows[index] = {"variation": labels[index], "condition": cond,
                           "method": method.upper(), **result}
            if done % 10 == 0 or done == len(jobs):
                report(f"sensitivity: {done}/{len(jobs)} runs")
    with open(out / "sensitivity.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = ["| variation | cond. | method | sailing time (s) | max speed (m/s) | "
             "closest vessels (m) | obstacle clearance (m) | formation RMS (m) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        vals = [r[c] for c in COLUMNS]
        cells = [f"{vals[0]:.0f}" if vals[0] is not None else "not arrived"]
        cells += [f"{v:.2f}" if v is not None else "n/a" for v in vals[1:]]
        lines.append(f"| {r['variation']} | {r['condition']} | {r['method']} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    (out / "sensitivity.md").write_text(text, encoding="utf-8")
    report(text)
    return rows
