"""Reproduction of the paper's kinematic experiments (section IV.A-C, Table 3).

Each scenario file under ``scenarios/paper/`` holds one condition and, in its
``[reference]`` table, what the paper reports for it. :func:`reproduce` runs
every condition with NSB and with ANSB, writes each run's log, metrics and
figures as soon as it finishes (an interrupted reproduction keeps what was
done, with ``summary.json`` up to date), and finally Table 3 beside the paper's.
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable
from importlib import resources
from pathlib import Path

from musv.metrics import Metrics, compute_metrics, json_safe
from musv.plots import plot_paths, plot_speed, save
from musv.scenario import Scenario, load_scenario
from musv.simulate import simulate

#: Methods in the order of Table 3's columns.
METHOD_ORDER = ("nsb", "ansb")
#: Formation snapshots in the paper's path figures: every 200 (NSB) or 20 (ANSB) iterations.
SNAPSHOT_EVERY = {"nsb": 200, "ansb": 20}


def bundled_scenarios(group: str = "paper") -> Path:
    """Directory of the scenario files shipped with musv (``scenarios/<group>``)."""
    try:
        packaged = resources.files("musv.scenarios") / group  # wheel installs
        if packaged.is_dir():
            return Path(str(packaged))
    except ModuleNotFoundError:
        pass
    return Path(__file__).resolve().parents[2] / "scenarios" / group  # source checkout


def paper_scenarios(directory: str | Path | None = None) -> list[Scenario]:
    """The paper's conditions, ordered by ``reference.condition``."""
    folder = Path(directory) if directory is not None else bundled_scenarios()
    files = sorted(folder.glob("*.toml"))
    if not files:
        raise FileNotFoundError(f"no scenario files in {folder}")
    scenarios = [load_scenario(f) for f in files]
    return sorted(scenarios, key=lambda s: s.reference.get("condition", 0.0))


def summary_row(scenario: Scenario, m: Metrics) -> dict:
    """One entry of ``summary.json["kinematic"]``: our numbers beside the paper's."""
    ref = scenario.reference
    method = m.method
    return {
        "condition": int(ref.get("condition", 0)),
        "scenario": scenario.name,
        "method": method.upper(),
        "target_m": list(scenario.target),
        "max_expected_speed_mps": m.max_expected_speed_mps,
        "usv1_max_expected_speed_mps": m.usv1_max_expected_speed_mps,
        "sailing_time_s": m.sailing_time_s,
        "paper_max_expected_speed_mps": ref.get(f"{method}_max_expected_speed_mps"),
        "paper_sailing_time_s": ref.get(f"{method}_sailing_time_s"),
        "min_obstacle_clearance_m": m.min_obstacle_clearance_m,
        "min_inter_vessel_distance_m": m.min_inter_vessel_distance_m,
        "formation_rms_error_m": m.formation_rms_error_m,
        "speed_bound_violations": m.speed_bound_violations,
        "completed": m.completed,
    }


def _write_summary(out: Path, rows: list[dict], complete: bool) -> None:
    data = {"complete": complete, "kinematic": rows}
    text = json.dumps(json_safe(data), indent=2) + "\n"
    tmp = out / "summary.json.tmp"
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(out / "summary.json")  # atomic: a reader never sees half a file


def table3(rows: list[dict]) -> tuple[list[str], list[list[str]]]:
    """Table 3's layout: one line per condition, NSB then ANSB, ours beside the paper's."""
    header = ["Condition", "Target (m)"]
    for method in METHOD_ORDER:
        up = method.upper()
        header += [f"{up} max expected speed (m/s)", f"{up} paper", f"{up} sailing time (s)",
                   f"{up} paper "]
    by_condition: dict[int, dict[str, dict]] = {}
    for r in rows:
        by_condition.setdefault(r["condition"], {})[r["method"].lower()] = r
    lines = []
    for cond in sorted(by_condition):
        entry = by_condition[cond]
        any_row = next(iter(entry.values()))
        tx, ty = any_row["target_m"]
        line = [str(cond), f"({tx:g}, {ty:g})"]
        for method in METHOD_ORDER:
            r = entry.get(method)
            if r is None:
                line += ["", "", "", ""]
                continue
            line += [_fmt(r["max_expected_speed_mps"], 2), _fmt(r["paper_max_expected_speed_mps"], 2),
                     _fmt(r["sailing_time_s"], 0), _fmt(r["paper_sailing_time_s"], 0)]
        lines.append(line)
    return header, lines


def _fmt(value: float | None, digits: int) -> str:
    if value is None or value != value:
        return "n/a"
    return f"{value:.{digits}f}"


def write_table3(out: Path, rows: list[dict]) -> str:
    """Write ``table3.md`` and ``table3.csv``; return the markdown."""
    header, lines = table3(rows)
    with open(out / "table3.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow([h.strip() for h in header])
        w.writerows(lines)
    md = ["| " + " | ".join(h.strip() for h in header) + " |",
          "|" + "---|" * len(header)]
    md += ["| " + " | ".join(line) + " |" for line in lines]
    text = ("Table 3 (kinematic runs): ours beside the paper's. Max expected speed is the largest "
            "planned speed of any vessel; sailing time is when the last vessel reached its goal.\n\n"
            + "\n".join(md) + "\n")
    (out / "table3.md").write_text(text, encoding="utf-8")
    return text


def run_experiment(scenario: Scenario, out: Path) -> Metrics:
    """Run one condition with its method; write log, metrics and the two figures."""
    log = simulate(scenario)
    m = compute_metrics(log)
    method = scenario.guidance.method
    cond = int(scenario.reference.get("condition", 0))
    run_dir = out / f"condition{cond}-{method}"
    log.save(run_dir)
    m.save(run_dir / "metrics.json")
    ref = scenario.reference
    path_fig = int(ref.get(f"{method}_path_figure", 0))
    speed_fig = int(ref.get(f"{method}_speed_figure", 0))
    name = f"condition {cond}, {method.upper()}"
    save(plot_paths(log, formation_every=SNAPSHOT_EVERY[method],
                    title=f"Planned paths, {name} (cf. paper Fig. {path_fig})"),
         str(out / f"fig{path_fig:02d}-paths-condition{cond}-{method}.png"))
    save(plot_speed(log, title=f"Expected speed of USV 1, {name} (cf. paper Fig. {speed_fig})"),
         str(out / f"fig{speed_fig:02d}-speed-usv1-condition{cond}-{method}.png"))
    return m


def reproduce(
    out: str | Path = "results/paper",
    scenarios_dir: str | Path | None = None,
    report: Callable[[str], None] = print,
) -> list[dict]:
    """Run every paper condition with NSB and ANSB; write results to ``out``.

    Returns the rows of ``summary.json["kinematic"]``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scenarios = paper_scenarios(scenarios_dir)
    jobs = [(s.with_method(m), m) for s in scenarios for m in METHOD_ORDER]
    rows: list[dict] = []
    _write_summary(out, rows, complete=False)
    start = time.perf_counter()
    for k, (scenario, method) in enumerate(jobs, 1):
        cond = int(scenario.reference.get("condition", 0))
        t0 = time.perf_counter()
        report(f"[{k}/{len(jobs)}] condition {cond} {method.upper()}: running ...")
        m = run_experiment(scenario, out)
        rows.append(summary_row(scenario, m))
        _write_summary(out, rows, complete=k == len(jobs))
        report(f"[{k}/{len(jobs)}] condition {cond} {method.upper()}: sailing time "
               f"{_fmt(m.sailing_time_s, 0)} s, max expected speed {m.max_expected_speed_mps:.2f} m/s, "
               f"closest vessels {m.min_inter_vessel_distance_m:.2f} m "
               f"({time.perf_counter() - t0:.1f} s)")
    report(write_table3(out, rows))
    report(f"results in {out}/ ({time.perf_counter() - start:.1f} s)")
    return rows
