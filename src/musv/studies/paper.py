"""Reproduction of the paper's experiments: kinematic (IV.A-C, Table 3) and nominal-model (IV.D).

Each scenario file under ``scenarios/paper/`` holds one kinematic condition
and, in its ``[reference]`` table, what the paper reports for it; it is run
with NSB and with ANSB. Each file under ``scenarios/paper/nominal/`` is one
nominal-model case (Dolphin-I under PID control) run with its own method.
Every run is made under both readings of the formation tasks
(:data:`READINGS`): the paper's per-vessel target reaching and formation, as
the files give them, and the fleet's barycentre and formation shape
(``[guidance] task_set = "barycentre"``, :mod:`musv.tasks.barycentre`).
:func:`reproduce` runs them on a small process pool and writes each run's log,
metrics and figures as soon as it finishes; ``summary.json`` is rewritten after
every run, so an interrupted reproduction keeps what was done. At the end it
writes Table 3 beside the paper's and the nominal-model table.
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

import numpy as np

from musv.log import SimLog
from musv.metrics import Metrics, json_safe
from musv.output.figures import plot_rudders, plot_speeds
from musv.output.plots import SNAPSHOT_EVERY, plot_paths, plot_separation, plot_speed, save
from musv.output.run_folder import write_run_folder
from musv.scenario import Scenario, load_scenario
from musv.simulate import simulate

#: Methods in the order of Table 3's columns.
METHOD_ORDER = ("nsb", "ansb")
#: The readings of the formation tasks every experiment is run under (``[guidance] task_set``);
#: the paper's scenario files give the first.
READINGS = ("per-vessel", "barycentre")


def bundled_scenarios(group: str = "paper") -> Path:
    """Directory of the scenario files shipped with musv (``scenarios/<group>``)."""
    try:
        packaged = resources.files("musv.scenarios") / group  # wheel installs
        if packaged.is_dir():
            return Path(str(packaged))
    except ModuleNotFoundError:
        pass
    return Path(__file__).resolve().parents[3] / "scenarios" / group  # source checkout


def _load_all(folder: Path) -> list[Scenario]:
    files = sorted(folder.glob("*.toml"))
    if not files:
        raise FileNotFoundError(f"no scenario files in {folder}")
    return [load_scenario(f) for f in files]


def paper_scenarios(directory: str | Path | None = None) -> list[Scenario]:
    """The paper's kinematic conditions, ordered by ``reference.condition``."""
    folder = Path(directory) if directory is not None else bundled_scenarios()
    return sorted(_load_all(folder), key=lambda s: s.reference.get("condition", 0.0))


def nominal_scenarios(directory: str | Path | None = None) -> list[Scenario]:
    """The paper's nominal-model cases, ordered by the paper's figure numbers."""
    folder = Path(directory) if directory is not None else bundled_scenarios() / "nominal"
    return sorted(_load_all(folder), key=lambda s: s.reference.get("path_figure", 0.0))


@dataclass(frozen=True)
class Experiment:
    """One run of the reproduction.

    Attributes:
        group: ``"kinematic"`` (Table 3) or ``"nominal"`` (IV.D).
        scenario: the scenario, with the method and the reading to run already set.
        label: folder and file-name stem, e.g. ``condition1-nsb`` (the paper's
            reading) or ``condition1-nsb-barycentre``.
    """

    group: str
    scenario: Scenario
    label: str

    @property
    def reading(self) -> str:
        """The reading of the formation tasks (:data:`READINGS`)."""
        return self.scenario.guidance.task_set


def read_as(scenario: Scenario, reading: str) -> tuple[Scenario, str]:
    """``scenario`` under ``reading``, and the suffix of its label (none for the paper's)."""
    if scenario.guidance.task_set != reading:
        scenario = replace(scenario, guidance=replace(scenario.guidance, task_set=reading))
    return scenario, "" if reading == READINGS[0] else f"-{reading}"


GROUPS = ("kinematic", "nominal")


def experiments(scenarios_dir: str | Path | None = None,
                groups: tuple[str, ...] = GROUPS) -> list[Experiment]:
    """Every run of the reproduction in ``groups``, in the order they are reported."""
    runs = []
    for reading in READINGS:
        for s in paper_scenarios(scenarios_dir) if "kinematic" in groups else ():
            cond = int(s.reference.get("condition", 0))
            for m in METHOD_ORDER:
                scenario, suffix = read_as(s.with_method(m), reading)
                runs.append(Experiment("kinematic", scenario, f"condition{cond}-{m}{suffix}"))
    nominal_dir = None if scenarios_dir is None else Path(scenarios_dir) / "nominal"
    if "nominal" in groups and (nominal_dir is None or nominal_dir.is_dir()):
        for reading in READINGS:
            for s in nominal_scenarios(nominal_dir):
                safe = s.reference.get("safe_distance_m", 0)
                scenario, suffix = read_as(s, reading)
                label = f"nominal-{s.guidance.method}-{safe:g}m{suffix}"
                runs.append(Experiment("nominal", scenario, label))
    return runs


def summary_row(scenario: Scenario, m: Metrics) -> dict:
    """One entry of ``summary.json["kinematic"]``: our numbers beside the paper's."""
    ref = scenario.reference
    method = m.method
    return {
        "condition": int(ref.get("condition", 0)),
        "scenario": scenario.name,
        "reading": scenario.guidance.task_set,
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
        **formation_columns(m),
        "speed_bound_violations": m.speed_bound_violations,
        "completed": m.completed,
    }


def formation_columns(m: Metrics) -> dict:
    """The formation in transit (:func:`musv.metrics.transit`): its error and the time to form."""
    return {"formation_transit_rms_m": m.formation_transit_rms_m,
            "formation_transit_along_rms_m": m.formation_transit_along_rms_m,
            "formation_transit_across_rms_m": m.formation_transit_across_rms_m,
            "time_to_form_s": m.time_to_form_s}


def nominal_row(scenario: Scenario, m: Metrics, log: SimLog) -> dict:
    """One entry of ``summary.json["nominal"]``."""
    ref = scenario.reference
    return {
        "scenario": scenario.name,
        "reading": scenario.guidance.task_set,
        "safe_distance_m": ref.get("safe_distance_m"),
        "method": m.method.upper(),
        "inter_vessel_rule": scenario.guidance.params["collision_avoidance"].inter_vessel_rule,
        "voyage_time_s": m.sailing_time_s,
        "max_expected_speed_mps": m.max_expected_speed_mps,
        "max_actual_speed_mps": float(log.actual_speed.max()),
        "speed_tracking_rms_mps": speed_tracking_rms(log),
        "min_inter_vessel_distance_m": m.min_inter_vessel_distance_m,
        "min_inter_vessel_pair": m.min_inter_vessel_pair,
        "min_inter_vessel_time_s": m.min_inter_vessel_time_s,
        "initial_min_inter_vessel_distance_m": initial_min_distance(log),
        "min_obstacle_clearance_m": m.min_obstacle_clearance_m,
        "formation_rms_error_m": m.formation_rms_error_m,
        **formation_columns(m),
        "v_max_mps": float(log.v_max.max()),
        "speed_bound_violations": m.speed_bound_violations,
        "completed": m.completed,
        "paper_statement": ref.get("statement"),
    }


def speed_tracking_rms(log: SimLog) -> float:
    """[m/s] RMS over time and vessels of actual minus expected (planned) speed."""
    return float(np.sqrt(np.mean((log.actual_speed - log.speed) ** 2)))


def initial_min_distance(log: SimLog) -> float:
    """[m] the closest two vessels are at the start."""
    p = log.positions[0]
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    d[np.diag_indices(len(p))] = np.inf
    return float(d.min())


def _write_summary(out: Path, kinematic: list[dict], nominal: list[dict], complete: bool) -> None:
    data = {"complete": complete, "kinematic": kinematic, "nominal": nominal}
    tmp = out / "summary.json.tmp"
    tmp.write_text(json.dumps(json_safe(data), indent=2) + "\n", encoding="utf-8")
    tmp.replace(out / "summary.json")  # atomic: a reader never sees half a file


def table3(rows: list[dict]) -> tuple[list[str], list[list[str]]]:
    """Table 3's layout: one line per condition and reading, NSB then ANSB, ours beside the paper's.

    Each of our cells carries its deviation from the paper's; the last
    columns are the formation's RMS error in transit under each method.
    """
    header = ["Condition", "Reading", "Target (m)"]
    for method in METHOD_ORDER:
        up = method.upper()
        header += [f"{up} max expected speed (m/s)", f"{up} paper", f"{up} sailing time (s)",
                   f"{up} paper"]
    header += [f"{m.upper()} formation RMS in transit (m)" for m in METHOD_ORDER]
    by_line: dict[tuple[int, int], dict[str, dict]] = {}
    for r in rows:
        reading = READINGS.index(r.get("reading", READINGS[0]))
        by_line.setdefault((r["condition"], reading), {})[r["method"].lower()] = r
    lines = []
    for cond, reading in sorted(by_line):
        entry = by_line[(cond, reading)]
        tx, ty = next(iter(entry.values()))["target_m"]
        line = [str(cond), READINGS[reading], f"({tx:g}, {ty:g})"]
        for method in METHOD_ORDER:
            r = entry.get(method)
            if r is None:
                line += ["", "", "", ""]
                continue
            line += [_with_deviation(r["max_expected_speed_mps"], r["paper_max_expected_speed_mps"], 2),
                     _fmt(r["paper_max_expected_speed_mps"], 2),
                     _with_deviation(r["sailing_time_s"], r["paper_sailing_time_s"], 0),
                     _fmt(r["paper_sailing_time_s"], 0)]
        line += [_fmt(entry[m].get("formation_transit_rms_m") if m in entry else None, 1)
                 for m in METHOD_ORDER]
        lines.append(line)
    return header, lines


def _with_deviation(value: float | None, paper: float | None, digits: int) -> str:
    """``value`` and, when the paper gives one, its deviation from it: ``"1.33 (-12 %)"``."""
    text = _fmt(value, digits)
    if value is None or value != value or not paper:
        return text
    return f"{text} ({100.0 * (value / paper - 1.0):+.0f} %)"


def _fmt(value: float | None, digits: int) -> str:
    if value is None or value != value:
        return "n/a"
    return f"{value:.{digits}f}"


def _markdown(header: list[str], lines: list[list[str]]) -> str:
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(md + ["| " + " | ".join(line) + " |" for line in lines]) + "\n"


def write_table3(out: Path, rows: list[dict]) -> str:
    """Write ``table3.md`` and ``table3.csv``; return the markdown."""
    header, lines = table3(rows)
    with open(out / "table3.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(lines)
    text = ("Table 3 (kinematic runs): ours, with the deviation from the paper's, beside the paper's, "
            "under each reading of the formation tasks (per-vessel: the paper's; barycentre: the "
            "fleet's barycentre and shape). Max expected speed is the largest planned speed of any "
            "vessel; sailing time is when the last vessel reached its goal; the formation's RMS error "
            "is over the transit (from formed, or 120 s at the latest, to 50 m from the target).\n\n"
            + _markdown(header, lines)
            + "\nWhy a cell differs from the paper's: docs/paper-reproduction.md, \"Which reading fits "
            "which column\" (the NSB peak speeds: the per-vessel reading keeps only the formation's "
            "across-course part), \"Which vessel's speed\" (any vessel's, not USV 1's), \"Arrival and "
            "sailing time\", \"r_c = 70 m\" and \"r_f = 10 m\" (values the paper does not give), "
            "\"Condition 3's obstacle\".\n")
    (out / "table3.md").write_text(text, encoding="utf-8")
    return text


def write_nominal_table(out: Path, rows: list[dict]) -> str:
    """Write ``nominal.md``: the IV.D cases, our numbers and the paper's statement."""
    header = ["Safe distance (m)", "Reading", "Method", "Rule", "Voyage time (s)", "Max expected (m/s)",
              "Max actual (m/s)", "Tracking RMS (m/s)", "Closest USVs (m)", "At start (m)",
              "Obstacle clearance (m)", "Formation RMS in transit (m)", "Paper"]
    lines = [[_fmt(r["safe_distance_m"], 0), r.get("reading", READINGS[0]), r["method"],
              r["inter_vessel_rule"],
              _fmt(r["voyage_time_s"], 0), _fmt(r["max_expected_speed_mps"], 3),
              _fmt(r["max_actual_speed_mps"], 3), _fmt(r["speed_tracking_rms_mps"], 3),
              _fmt(r["min_inter_vessel_distance_m"], 2),
              _fmt(r["initial_min_inter_vessel_distance_m"], 2),
              _fmt(r["min_obstacle_clearance_m"], 2), _fmt(r.get("formation_transit_rms_m"), 1),
              r["paper_statement"] or ""] for r in rows]
    text = ("Nominal-model runs (IV.D): five Dolphin-I USVs under PID heading and speed "
            "control.\n\n" + _markdown(header, lines))
    (out / "nominal.md").write_text(text, encoding="utf-8")
    return text


def run_experiment(exp: Experiment, out: Path) -> tuple[dict, Metrics]:
    """Run one experiment; write its log, metrics and figures; return its summary row."""
    scenario = exp.scenario
    log = simulate(scenario)
    # The run's own folder holds its record; the paper's figures go beside the folders.
    m = write_run_folder(log, scenario, out / exp.label, figures=(), animation=False,
                         report=False).metrics
    method = scenario.guidance.method
    ref = scenario.reference
    path_fig = int(ref.get("path_figure", ref.get(f"{method}_path_figure", 0)))
    speed_fig = int(ref.get("speed_figure", ref.get(f"{method}_speed_figure", 0)))
    if exp.group == "kinematic":
        name = f"condition {int(ref.get('condition', 0))}, {method.upper()}"
        every = SNAPSHOT_EVERY[method]
        snapshots = f"formation every {every} iterations"
        row = summary_row(scenario, m)
    else:
        safe = ref.get("safe_distance_m", 0)
        name = f"nominal model, {method.upper()}, {safe:g} m between USVs"
        every_s = float(ref.get("snapshot_every_s", SNAPSHOT_EVERY[method]))
        every = max(1, round(every_s / log.dt))
        snapshots = f"formation every {every_s:g} s"
        row = nominal_row(scenario, m, log)
    if exp.reading != READINGS[0]:
        name += f", {exp.reading} reading"
    if exp.group == "nominal":
        save(plot_separation(log, safe_distance=float(safe),
                             title=f"Distance to the nearest USV, {name}"),
             str(out / f"separation-{exp.label}.png"))
    save(plot_paths(log, formation_every=every, view="paper",
                    title=f"Paths, {name}; {snapshots} (cf. paper Fig. {path_fig})"),
         str(out / f"fig{path_fig:02d}-paths-{exp.label}.png"))
    # The paper's speed figures show USV 1 only; every vessel's speed (and, under
    # the vessel model, rudder) is drawn beside them.
    save(plot_speed(log, title=f"Speed of USV 1 as in the paper's Fig. {speed_fig}, {name} "
                               f"(every USV: speeds-{exp.label}.png)"),
         str(out / f"fig{speed_fig:02d}-speed-usv1-{exp.label}.png"))
    save(plot_speeds(log, title=f"Speed of every USV, {name}"), str(out / f"speeds-{exp.label}.png"))
    if "rudder" in log.command_names:
        save(plot_rudders(log, title=f"Rudder of every USV, {name} (+ to starboard)"),
             str(out / f"rudder-{exp.label}.png"))
    return row, m


def _job(args: tuple[Experiment, Path]) -> tuple[dict, Metrics, float]:
    t0 = time.perf_counter()
    row, m = run_experiment(*args)
    return row, m, time.perf_counter() - t0


def reproduce(
    out: str | Path = "results/paper",
    scenarios_dir: str | Path | None = None,
    report: Callable[[str], None] = print,
    workers: int = 2,
    groups: tuple[str, ...] = GROUPS,
) -> dict[str, list[dict]]:
    """Run every experiment of the paper and write the results to ``out``.

    Args:
        out: output folder.
        scenarios_dir: folder with the kinematic condition files (and a
            ``nominal/`` subfolder); the bundled ones by default.
        report: where progress lines go.
        workers: processes running experiments side by side (1: in this process).
        groups: which experiments: ``"kinematic"`` (Table 3), ``"nominal"`` (IV.D).

    Returns:
        ``{"kinematic": rows, "nominal": rows}`` as in ``summary.json``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = experiments(scenarios_dir, groups)
    results: dict[int, dict] = {}
    start = time.perf_counter()

    def record(index: int, row: dict, m: Metrics, elapsed: float) -> None:
        results[index] = row
        kin = [results[i] for i in sorted(results) if jobs[i].group == "kinematic"]
        nom = [results[i] for i in sorted(results) if jobs[i].group == "nominal"]
        _write_summary(out, kin, nom, complete=len(results) == len(jobs))
        report(f"[{len(results)}/{len(jobs)}] {jobs[index].label}: sailing time "
               f"{_fmt(m.sailing_time_s, 0)} s, max expected speed {m.max_expected_speed_mps:.2f} "
               f"m/s, closest USVs {m.min_inter_vessel_distance_m:.2f} m; run and figures took "
               f"{elapsed:.1f} s")

    _write_summary(out, [], [], complete=False)
    report(f"running {len(jobs)} experiments on {workers} process(es) ...")
    if workers <= 1:
        for i, exp in enumerate(jobs):
            record(i, *_job((exp, out)))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            # Longest first (NSB sails for thousands of seconds), so the pool stays busy.
            order = sorted(range(len(jobs)), key=lambda i: jobs[i].scenario.guidance.method != "nsb")
            futures = {pool.submit(_job, (jobs[i], out)): i for i in order}
            for future in as_completed(futures):
                record(futures[future], *future.result())
    kin = [results[i] for i in sorted(results) if jobs[i].group == "kinematic"]
    nom = [results[i] for i in sorted(results) if jobs[i].group == "nominal"]
    if kin:
        report(write_table3(out, kin))
    if nom:
        report(write_nominal_table(out, nom))
    report(f"results in {out}/ ({time.perf_counter() - start:.1f} s)")
    return {"kinematic": kin, "nominal": nom}
