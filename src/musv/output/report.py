"""``report.html``: one self-contained page describing a run, to open in a browser or mail.

The page holds the scenario (vessels, obstacles, formation, guidance
parameters), the metrics, every figure and the animation, and the command
that reproduces the run. Images are embedded as base64 ``data:`` URIs and the
style sheet is inline, so the file needs nothing beside it: no network, no
JavaScript, no neighbouring files. Every piece of text from the scenario or
the log is escaped, so a scenario name with ``<`` or ``&`` cannot break the page.
"""

from __future__ import annotations

import base64
import dataclasses
import html
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from musv.encounters import encounter_text
from musv.log import SimLog
from musv.metrics import Metrics, hold_text, short_of_goal, short_text
from musv.output.figures import RunFigure
from musv.scenario import Scenario

#: File name of the report in a run folder.
REPORT_NAME = "report.html"

#: MIME type of each image suffix the report embeds.
MIME = {".png": "image/png", ".gif": "image/gif", ".svg": "image/svg+xml",
        ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}

#: Unit of a metric, from the suffix of its field name (the convention of :class:`Metrics`).
UNIT_SUFFIXES = (("_m_s2", "m·s²"), ("_m_s", "m·s"), ("_deg2_s", "deg²·s"), ("_v2_s", "V²·s"),
                 ("_mps", "m/s"), ("_dps", "deg/s"), ("_s", "s"), ("_m", "m"))

#: Scalar metrics shown in the metrics table: field -> label (the unit comes from the suffix).
METRIC_LABELS = {
    "sailing_time_s": "Sailing time (last vessel at its goal)",
    "max_expected_speed_mps": "Largest planned speed, any vessel",
    "usv1_max_expected_speed_mps": "Largest planned speed of vessel 1",
    "max_unbounded_speed_mps": "Largest fused speed before the speed bound",
    "speed_bound_violations": "Planned speeds above v_max",
    "saturated_time_s": "Time with some plan above v_max before the bound",
    "min_inter_vessel_distance_m": "Closest approach of two vessels",
    "min_obstacle_clearance_m": "Closest approach to an obstacle boundary",
    "formation_rms_error_m": "Formation error, RMS over time and vessels",
    "final_formation_error_m": "Largest formation error at the end",
    "formation_iae_m_s": "Formation error IAE (integral of the fleet mean)",
    "formation_itae_m_s2": "Formation error ITAE (time-weighted)",
    "time_to_form_s": "Time to form (formation error RMS at most 2 m)",
    "transit_start_s": "Transit starts (formed, or 120 s at the latest)",
    "transit_end_s": "Transit ends (the centre 50 m from the target)",
    "formation_transit_rms_m": "Formation error in transit, RMS",
    "formation_transit_along_rms_m": "Formation error in transit along the course, RMS",
    "formation_transit_across_rms_m": "Formation error in transit across the course, RMS",
    "steps": "Logged samples",
    "safety_filter_infeasible_steps": "Plans the safety filter could not make safe (vessel-steps)",
}

#: Per-vessel metrics (lists, one entry per vessel): field -> column label.
VESSEL_METRIC_LABELS = {
    "arrival_times_s": "arrival time",
    "path_length_m": "path length",
    "peak_heading_rate_dps": "peak turn rate",
    "rudder_effort_deg2_s": "rudder effort ∫δ²dt",
    "voltage_effort_v2_s": "voltage effort ∫u²dt",
    "avoidance_switches": "avoidance on/off switches",
    "avoidance_encounters": "avoidance encounters",
    "max_switches_per_encounter": "most switches in one encounter",
    "heading_jumps": "heading-command jumps > 30°",
    "rudder_reversals_per_100s": "rudder reversals beyond ±5° per 100 s",
    "time_held_s": "time held",
}

#: Metric fields described inside another row (the time and who of a closest approach).
_DETAIL_FIELDS = {"min_inter_vessel_time_s", "min_inter_vessel_pair", "min_obstacle_clearance_time_s",
                  "min_obstacle_clearance_vessel", "min_obstacle_clearance_obstacle",
                  "scenario", "method", "completed", "interrupted", "holds", "short_of_goal",
                  "traffic_encounters"}

_CSS = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1d232a;
       max-width: 1100px; margin: 0 auto; padding: 1.5em 1.2em 3em; background: #fff; }
h1 { font-size: 1.6em; margin: 0 0 .2em; }
h2 { font-size: 1.25em; margin: 1.8em 0 .5em; border-bottom: 1px solid #d6dbe0; padding-bottom: .2em; }
h3 { font-size: 1.05em; margin: 1.2em 0 .4em; }
.sub { color: #56606b; margin: 0 0 1em; }
.status { padding: .6em .9em; border-radius: 6px; margin: 1em 0; border: 1px solid; }
.status.ok { background: #eaf6ec; border-color: #9fd0a8; }
.status.warn { background: #fff6e0; border-color: #e8c66a; }
.status.stop { background: #fdeaea; border-color: #e39b9b; }
table { border-collapse: collapse; margin: .4em 0 1em; font-size: .93em; }
th, td { border: 1px solid #d6dbe0; padding: .28em .6em; text-align: left; vertical-align: top; }
thead th { background: #f1f4f7; }
tbody th { font-weight: normal; background: #fafbfc; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1.2em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #e3e7eb; }
figcaption { color: #56606b; font-size: .92em; margin-top: .3em; }
pre { background: #f5f7f9; padding: .7em .9em; overflow-x: auto; border-radius: 5px; }
code { font-family: ui-monospace, "SFMono-Regular", Menlo, Consolas, monospace; font-size: .92em; }
.grid { display: grid; grid-template-columns: repeat(auto-fit, minmax(330px, 1fr)); gap: 0 2em; }
footer { margin-top: 3em; color: #7a848e; font-size: .85em; }
"""


def _esc(value: object) -> str:
    return html.escape(str(value), quote=True)


def _num(value: Any, digits: int = 2) -> str:
    """A number for a table cell; ``n/a`` for a missing or NaN value."""
    if value is None:
        return "n/a"
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        if math.isnan(value):
            return "n/a"
        if math.isinf(value):
            return "∞" if value > 0 else "−∞"
        return f"{value:.{digits}f}"
    return str(value)


def _value(value: Any) -> str:
    """A parameter value as written in a scenario file (floats in short form)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return str(value)


def unit_of(field: str) -> str:
    """The unit of a :class:`Metrics` field from its name's suffix (``""`` when it has none)."""
    for suffix, unit in UNIT_SUFFIXES:
        if field.endswith(suffix):
            return unit
    return ""


def data_uri(path: str | Path) -> str:
    """The file as a base64 ``data:`` URI, its type from the suffix."""
    path = Path(path)
    mime = MIME.get(path.suffix.lower(), "application/octet-stream")
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def _table(header: Sequence[str], rows: Iterable[Sequence[str]], *, row_headers: bool = False,
           numeric: Sequence[bool] | None = None) -> str:
    """An HTML table; ``header`` and cells are already-escaped HTML."""
    out = ["<table>", "<thead><tr>" + "".join(f'<th scope="col">{h}</th>' for h in header)
           + "</tr></thead>", "<tbody>"]
    for row in rows:
        cells = []
        for j, cell in enumerate(row):
            if row_headers and j == 0:
                cells.append(f'<th scope="row">{cell}</th>')
            else:
                cls = ' class="num"' if numeric is not None and numeric[j] else ""
                cells.append(f"<td{cls}>{cell}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</tbody></table>")
    return "\n".join(out)


def _with_unit(label: str, unit: str) -> str:
    return _esc(f"{label} [{unit}]" if unit else label)


def _status(log: SimLog, scenario: Scenario) -> str:
    """The banner under the title: arrived, time limit, or interrupted."""
    end = float(log.time[-1]) if log.n_steps else 0.0
    n = len(log.vessel_names)
    arrived = int(log.arrived[-1].sum()) if log.n_steps else 0
    if log.interrupted:
        return (f'<p class="status stop"><strong>Interrupted</strong> by the user at t = {end:.0f} s '
                f"({log.n_steps} samples, {arrived} of {n} vessels arrived): the metrics, figures "
                "and animation below cover only the part of the run that was sailed.</p>")
    if log.completed:
        return (f'<p class="status ok"><strong>Arrived:</strong> every vessel reached its goal; '
                f"the run ended at t = {end:.0f} s.</p>")
    short = short_of_goal(log)
    why = (" Short of their goals: " + "; ".join(_esc(short_text(e)) for e in short) + ".") if short else ""
    return (f'<p class="status warn"><strong>Time limit:</strong> the run stopped at '
            f"t = {end:.0f} s (max_time_s = {scenario.simulation.max_time:g} s) with {arrived} of "
            f"{n} vessels at their goals.{why}</p>")


def _scenario_section(scenario: Scenario, log: SimLog) -> str:
    sim, g, f = scenario.simulation, scenario.guidance, scenario.formation
    rows: list[tuple[str, str]] = [
        ("Scenario", scenario.name),
        ("Description", scenario.description or "(none)"),
        ("File", scenario.source or "(built in code)"),
        ("Guidance method", f"{g.method.upper()}"
         + (" (adaptive gains, speed bound)" if g.method == "ansb" else " (constant gains)")),
        ("Priority, highest first", " > ".join(g.stack)),
        ("Formation tasks", "the fleet's barycentre and shape (task_set = \"barycentre\")"
         if g.task_set == "barycentre" else "per vessel, as in the paper"),
        ("Projection", g.projection),
        ("Speed bound |v| ≤ v_max", "on" if g.bounded else "off"),
        ("Vessel model", sim.model + (" (eq. 6 under the PID autopilot of eq. 18)"
                                      if sim.model == "nomoto" else " (sails the plan exactly)")),
        ("Time step", f"{sim.dt:g} s" + (f", guidance every {sim.guidance_every} steps"
                                         if sim.guidance_every != 1 else "")),
        ("Time limit", f"{sim.max_time:g} s"),
        ("Arrival tolerance", f"{sim.arrival_tolerance:g} m"),
        ("Target", f"({scenario.target[0]:g}, {scenario.target[1]:g}) m"
         + (f", after {len(scenario.legs)} waypoint leg(s) (below)" if scenario.legs else "")),
        ("Formation", f"{f.shape}, size {f.size:g} m, slots {f.assignment}, orientation "
         + (f"{math.degrees(f.orientation):g} deg" if f.orientation is not None
            else f"along the course ({math.degrees(scenario.formation_orientation()):.1f} deg)")),
    ]
    env = scenario.environment
    if env.active:
        rows += [("Current", f"({env.current[0]:g}, {env.current[1]:g}) m/s"
                  + (f", {len(env.regions)} region(s) with their own" if env.regions else "")),
                 ("Wind drift", f"({env.wind_drift[0]:g}, {env.wind_drift[1]:g}) m/s"),
                 ("Drift compensation", "on" if sim.drift_compensation else "off")]
    if sim.model != "kinematic":
        rows += [("Heading PID (Kp, Ki, Kd)", _value(sim.heading_pid)),
                 ("Speed PID (Kp, Ki, Kd)", _value(sim.speed_pid)),
                 ("Speed reference", sim.speed_reference)]
    f = scenario.guidance.safety_filter
    if f.enabled:
        name = {"musv": "musv's (ORCA half-planes, compiled)",
                "pyrvo": "RVO2's ORCA through pyrvo (comparison)",
                "cbf-qp": "CBF-QP barrier certificate, Clarabel (comparison)"}.get(f.kind, f.kind)
        rows.append(("Safety filter", f"{name}; separation {f.separation:g} m, horizon {f.horizon:g} s"))
    if sim.heading_rate_limit != "off":
        rates = ", ".join(f"{math.degrees(r):.2f}" for r in scenario.heading_rates())
        rows.append(("Heading-reference turn-rate limit", f"{sim.heading_rate_limit}: {rates} deg/s"))
    parts = ["<h2>Scenario</h2>",
             _table(["Setting", "Value"], [(_esc(k), _esc(v)) for k, v in rows], row_headers=True)]

    goals = scenario.goals()
    nomoto = sim.model == "nomoto"
    header = ["Vessel", "start x [m]", "start y [m]", "start heading [deg]", "v_max [m/s]",
              "goal x [m]", "goal y [m]"] + (["K [1/s]", "T [s]"] if nomoto else [])
    vessel_rows = []
    for v, goal in zip(scenario.vessels, goals, strict=True):
        row = [_esc(v.name), _num(v.position[0], 1), _num(v.position[1], 1),
               _num(math.degrees(v.heading), 1), _num(v.v_max, 3), _num(goal[0], 1), _num(goal[1], 1)]
        if nomoto:
            row += [_num(v.nomoto.K, 3), _num(v.nomoto.T, 3)]
        vessel_rows.append(row)
    parts += ["<h3>Vessels</h3>",
              _table([_esc(h) for h in header], vessel_rows, row_headers=True,
                     numeric=[False] + [True] * (len(header) - 1))]

    if scenario.legs:
        leg_rows = [[str(k), f"{leg.waypoint[0]:g}", f"{leg.waypoint[1]:g}", f"{leg.arrival_radius:g}",
                     _esc(f"{leg.formation.shape}, size {leg.formation.size:g} m"
                          if leg.formation else "the mission's")]
                    for k, leg in enumerate(scenario.legs, start=1)]
        leg_rows.append([str(len(scenario.legs) + 1), f"{scenario.target[0]:g}",
                         f"{scenario.target[1]:g}", "(every vessel at its slot)", "the mission's"])
        parts += ["<h3>Mission legs</h3>",
                  _table(["leg", "waypoint x [m]", "waypoint y [m]", "arrival radius [m]",
                          "formation"], leg_rows, numeric=[True, True, True, True, False])]

    parts.append("<h3>Obstacles</h3>")
    if scenario.obstacles:
        obs_rows = []
        for k, o in enumerate(scenario.obstacles, start=1):
            if o.shape == "polygon":
                where, size = f"vertices {_value(o.vertices)}", "—"
            else:
                where, size = f"centre ({o.centre[0]:g}, {o.centre[1]:g})", f"{o.radius:g}"
            if o.track:
                motion = f"track of {len(o.track)} waypoints, t = {o.track[0][0]:g}-{o.track[-1][0]:g} s"
            elif o.moving:
                motion = f"velocity ({o.velocity[0]:g}, {o.velocity[1]:g}) m/s"
            else:
                motion = "fixed"
            obs_rows.append([str(k), _esc(o.shape), _esc(where), size, f"{o.influence_radius:g}",
                             _esc(motion)])
        parts.append(_table(["#", "shape", "where [m]", "radius [m]", "influence margin r_in [m]",
                             "motion"], obs_rows,
                            numeric=[True, False, False, True, True, False]))
    else:
        parts.append("<p>None.</p>")

    param_rows = []
    for kind in g.priority:
        params = g.params.get(kind)
        if params is None or not dataclasses.is_dataclass(params):
            continue
        for fld in dataclasses.fields(params):
            param_rows.append([_esc(kind), f"<code>{_esc(fld.name)}</code>",
                               _esc(_value(getattr(params, fld.name)))])
    param_rows.append(["(all)", "<code>heading_hold_speed_mps</code>", _esc(_value(g.heading_hold_speed))])
    parts += ["<h3>Guidance parameters</h3>",
              "<p>As in the scenario file's <code>[guidance.&lt;kind&gt;]</code> tables "
              "(defaults filled in); the key's suffix is its unit.</p>",
              _table(["behaviour", "key", "value"], param_rows)]
    return "\n".join(parts)


def _metrics_section(metrics: Metrics, log: SimLog) -> str:
    m = dataclasses.asdict(metrics)
    rows = []
    listed = [f for f in METRIC_LABELS if f in m]
    # Metrics added to Metrics later still appear, with a label made from the field name.
    extra = [f for f, v in m.items() if f not in METRIC_LABELS and f not in _DETAIL_FIELDS
             and f not in VESSEL_METRIC_LABELS and not isinstance(v, list | tuple | dict)]
    for fld in listed + extra:
        if fld == "safety_filter_infeasible_steps" and m[fld] is None:
            continue  # the filter was off
        label = METRIC_LABELS.get(fld) or fld.replace("_", " ").capitalize()
        unit = unit_of(fld)
        value = m[fld]
        digits = 0 if fld == "sailing_time_s" else (3 if unit == "m/s" else 2)
        text = _esc(_num(value, digits))
        if fld == "min_inter_vessel_distance_m" and m.get("min_inter_vessel_pair"):
            i, j = m["min_inter_vessel_pair"]
            text += _esc(f" ({log.vessel_names[i - 1]}–{log.vessel_names[j - 1]} at t = "
                         f"{_num(m.get('min_inter_vessel_time_s'), 1)} s)")
        if fld == "min_obstacle_clearance_m" and m.get("min_obstacle_clearance_vessel"):
            v, o = m["min_obstacle_clearance_vessel"], m["min_obstacle_clearance_obstacle"]
            text += _esc(f" ({log.vessel_names[v - 1]}, obstacle {o}, at t = "
                         f"{_num(m.get('min_obstacle_clearance_time_s'), 1)} s)")
        rows.append([_with_unit(label, unit), text])
    parts = ["<h2>Metrics</h2>",
             "<p>From <code>metrics.json</code>; distances between samples are taken on the "
             "straight segment sailed in each step. “n/a”: not defined for this run "
             "(e.g. a sailing time when some vessel never arrived).</p>",
             _table(["Metric [unit]", "Value"], rows, row_headers=True, numeric=[False, True])]

    n = len(log.vessel_names)
    cols = [f for f in VESSEL_METRIC_LABELS if isinstance(m.get(f), list) and len(m[f]) == n]
    if cols:
        header = ["Vessel"] + [_with_unit(VESSEL_METRIC_LABELS[f], unit_of(f)) for f in cols]
        vrows = [[_esc(name)] + [_esc(_num(m[f][i], 1)) for f in cols]
                 for i, name in enumerate(log.vessel_names)]
        parts += ["<h3>Per vessel</h3>",
                  _table(header, vrows, row_headers=True, numeric=[False] + [True] * len(cols))]
    if metrics.holds:
        parts += ["<h3>Vessels held</h3>",
                  "<p>The watchdog's finds: a vessel short of its goal that over a minute moved less "
                  "than 2 m and came no closer to its goal (stopped, or shuttling on the spot).</p>",
                  "<ul>" + "".join(f"<li>{_esc(hold_text(h))}</li>" for h in metrics.holds) + "</ul>"]
    if metrics.traffic_encounters:
        parts += ["<h3>Ships in traffic</h3>",
                  "<p>Each ship and vessel: the COLREG class when the risk of collision began "
                  "(the ship's closest point of approach inside its safe domain), the vessel's "
                  "action, the closest approach, and any breach (docs/traffic.md).</p>",
                  "<ul>" + "".join(f"<li>{_esc(encounter_text(e))}</li>"
                                   for e in metrics.traffic_encounters) + "</ul>"]
    return "\n".join(parts)


def _figures_section(figures: Sequence[RunFigure], animation: Path | None,
                     mp4: Path | None) -> str:
    parts = ["<h2>Figures</h2>"]
    for fig in figures:
        other = ", ".join(p.name for s, p in fig.files.items() if s != "png")
        caption = _esc(fig.title) + (f" <span>({_esc(fig.png.name)}; also {_esc(other)})</span>"
                                     if other else f" <span>({_esc(fig.png.name)})</span>")
        parts.append(f'<figure id="fig-{_esc(fig.stem)}"><img src="{data_uri(fig.png)}" '
                     f'alt="{_esc(fig.title)}"><figcaption>{caption}</figcaption></figure>')
    parts.append("<h2>Animation</h2>")
    if animation is None:
        parts.append("<p>No animation was made for this run (<code>--no-animation</code>).</p>")
    else:
        also = f"; also {_esc(mp4.name)}" if mp4 is not None else ""
        parts.append(f'<figure id="animation"><img src="{data_uri(animation)}" '
                     f'alt="Animation of the run"><figcaption>The fleet sailing: tracks so far, '
                     f"positions and the formation outline (dotted), evenly spaced in time "
                     f"({_esc(animation.name)}{also}).</figcaption></figure>")
    return "\n".join(parts)


def render_report(log: SimLog, metrics: Metrics, scenario: Scenario, figures: Sequence[RunFigure],
                  *, animation: str | Path | None = None, mp4: str | Path | None = None,
                  command: str | None = None, files: Sequence[str] = ()) -> str:
    """The report as one HTML string (pure apart from reading the image files).

    Args:
        log: the run's log.
        metrics: its metrics.
        scenario: the scenario that was run (with the method actually used).
        figures: the figures to embed, in order (their PNG files are read).
        animation: the GIF to embed, if one was made.
        mp4: the MP4 beside it, if one was made (named, not embedded).
        command: the command line that reproduces the run.
        files: names of the files in the run folder, listed for the reader.
    """
    title = f"{scenario.name}: {log.method.upper()} run"
    reproduce = command or f"musv run {scenario.source or 'SCENARIO.toml'} --method {log.method}"
    body = [
        f"<h1>{_esc(title)}</h1>",
        f'<p class="sub">{_esc(scenario.description)}</p>' if scenario.description else "",
        _status(log, scenario),
        _scenario_section(scenario, log),
        _metrics_section(metrics, log),
        _figures_section(figures, Path(animation) if animation else None,
                         Path(mp4) if mp4 else None),
        "<h2>Reproduce</h2>",
        f"<pre><code>{_esc(reproduce)}</code></pre>",
        "<p>The per-step log is in <code>log.csv</code> (one row per step and vessel) and "
        "<code>log.npz</code> (every logged array); <code>docs/outputs.md</code> describes "
        "each file.</p>",
    ]
    if files:
        body += ["<h3>Files in the run folder</h3>",
                 "<p>" + ", ".join(f"<code>{_esc(name)}</code>" for name in files) + "</p>"]
    body.append(f"<footer>{_esc(made_by(scenario))}</footer>")
    return "\n".join([
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{_esc(title)}</title>",
        f"<style>{_CSS}</style>",
        "</head>",
        "<body>",
        *[part for part in body if part],
        "</body>",
        "</html>",
        "",
    ])


def made_by(scenario: Scenario) -> str:
    """The footer: the musv that made the report, when, and the scenario file's digest."""
    from musv.output.provenance import provenance

    p = provenance(scenario)
    return (f"Made by musv {p['musv_version']} (revision {p['musv_revision']}) on {p['made_utc']}, "
            f"Python {p['python']}, NumPy {p['numpy']}, Numba {p['numba']}; scenario "
            f"{p['scenario_file']}, SHA-256 {p['scenario_sha256'][:16]}.")


def write_report(log: SimLog, metrics: Metrics, scenario: Scenario, out_dir: str | Path,
                 figures: Sequence[RunFigure], *, animation: str | Path | None = None,
                 mp4: str | Path | None = None, command: str | None = None) -> Path:
    """Write ``report.html`` into ``out_dir`` and return its path.

    Args:
        log: the run's log.
        metrics: its metrics.
        scenario: the scenario that was run (with the method actually used).
        out_dir: the run folder; the files already in it are listed in the report.
        figures: the figures to embed, in order (their PNG files are read).
        animation: the GIF to embed, if one was made.
        mp4: the MP4 beside it, if one was made (named, not embedded).
        command: the command line that reproduces the run.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = sorted({p.name for p in out.iterdir() if p.is_file()} | {REPORT_NAME})
    text = render_report(log, metrics, scenario, figures, animation=animation, mp4=mp4,
                         command=command, files=files)
    path = out / REPORT_NAME
    path.write_text(text, encoding="utf-8")
    return path
