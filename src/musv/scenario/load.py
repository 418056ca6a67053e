"""Read a scenario from TOML into a validated :class:`~musv.scenario.schema.Scenario`.

Every problem is reported as a :class:`~musv.exceptions.ScenarioError` naming
the file, the field (its dotted TOML path) and what was expected; unknown keys
are refused with the closest valid key suggested. The format is described in
``docs/scenario-format.md``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import typing
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from musv.disturbances import CurrentRegion, Disturbance
from musv.dynamics.nomoto import NomotoParams
from musv.exceptions import ModelParameterError, MusvWarning, ScenarioError
from musv.formations import ASSIGNMENTS, SHAPES, SIZE_KEYS
from musv.nsb.fusion import PROJECTIONS
from musv.obstacles import boundary
from musv.scenario.address import address_problem
from musv.scenario.schema import (
    LIVE_COMMANDS,
    LIVE_POSITIONS,
    LIVE_THRUST_MAPS,
    METHODS,
    PATH_KINDS,
    PER_VESSEL_FORMATION,
    SAFETY_FILTERS,
    TASK_SETS,
    FormationSpec,
    GuidanceSpec,
    LegSpec,
    LiveSpec,
    Method,
    ObstacleSpec,
    PathSpec,
    SafetyFilterSpec,
    Scenario,
    SimulationSpec,
    VesselSpec,
)
from musv.tasks import TASK_TYPES
from musv.traffic import Ship, hull_radius

TOP_LEVEL = ("scenario", "simulation", "mission", "formation", "guidance", "fleet", "vessel",
             "obstacles", "traffic", "environment", "reference", "live")
MODELS = ("kinematic", "nomoto")
OBSTACLE_SHAPES = ("circle", "polygon")
SPEED_REFERENCES = ("planned", "projected")
HEADING_RATE_LIMITS = ("off", "model", "stated")

#: ``[fleet.nomoto]`` / ``[vessel.nomoto]`` key -> (NomotoParams field, factor to SI/radians).
NOMOTO_KEYS: dict[str, tuple[str, float]] = {
    "K_per_s": ("K", 1.0),
    "T_s": ("T", 1.0),
    "alpha_s2_per_deg2": ("alpha", 1.0),
    "k1": ("k1", 1.0),
    "k2": ("k2", 1.0),
    "k3": ("k3", 1.0),
    "rudder_limit_deg": ("rudder_limit", math.pi / 180.0),
    "rudder_rate_limit_deg_per_s": ("rudder_rate_limit", math.pi / 180.0),
    "voltage_min_V": ("voltage_min", 1.0),
    "voltage_max_V": ("voltage_max", 1.0),
}


class _Reader:
    """Typed access to a TOML table that knows where it is, for error messages."""

    def __init__(self, table: Mapping[str, Any], path: str, source: str | None) -> None:
        self.table = table
        self.path = path
        self.source = source
        self.used: set[str] = set()

    def field(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(self.field(key), message, source=self.source)

    def has(self, key: str) -> bool:
        return key in self.table

    def raw(self, key: str, default: Any = ..., *, expected: str = "a value") -> Any:
        self.used.add(key)
        if key not in self.table:
            if default is ...:
                raise self.error(key, f"missing; expected {expected}")
            return default
        return self.table[key]

    def number(
        self,
        key: str,
        default: Any = ...,
        *,
        low: float | None = None,
        high: float | None = None,
        low_open: bool = False,
        allow_inf: bool = False,
    ) -> float:
        bounds = _bounds_text(low, high, low_open)
        if key not in self.table and default is not ...:
            self.used.add(key)
            return default  # a default is taken as given, not checked
        value = self.raw(key, default, expected=f"a number{bounds}")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"expected a number{bounds}, got {value!r}")
        value = float(value)
        if not math.isfinite(value) and not (allow_inf and value == math.inf):
            raise self.error(key, f"expected a finite number, got {value!r}")
        if low is not None and (value <= low if low_open else value < low):
            raise self.error(key, f"expected a number{bounds}, got {value:g}")
        if high is not None and value > high:
            raise self.error(key, f"expected a number{bounds}, got {value:g}")
        return value

    def text(self, key: str, default: Any = ..., *, choices: tuple[str, ...] | None = None,
             expected: str | None = None) -> str:
        expected = expected or (f"one of {_quoted(choices)}" if choices else "a string")
        value = self.raw(key, default, expected=expected)
        if not isinstance(value, str):
            raise self.error(key, f"expected {expected}, got {value!r}")
        if choices is not None and value not in choices:
            raise self.error(key, f"expected {expected}, got {value!r}{_suggest(value, choices)}")
        return value

    def integer(self, key: str, default: Any = ..., *, low: int = 1, high: int | None = None) -> int:
        expected = f"an integer >= {low}" if high is None else f"an integer {low}-{high}"
        value = self.raw(key, default, expected=expected)
        if (isinstance(value, bool) or not isinstance(value, int) or value < low
                or (high is not None and value > high)):
            raise self.error(key, f"expected {expected}, got {value!r}")
        return value

    def gains(self, key: str, default: Any = ...) -> tuple[float, float, float]:
        value = self.raw(key, default, expected="[Kp, Ki, Kd], three numbers >= 0")
        ok = (
            isinstance(value, list | tuple)
            and len(value) == 3
            and all(isinstance(c, int | float) and not isinstance(c, bool) for c in value)
            and all(math.isfinite(float(c)) and c >= 0 for c in value)
        )
        if not ok:
            raise self.error(key, f"expected [Kp, Ki, Kd], three numbers >= 0, got {value!r}")
        return (float(value[0]), float(value[1]), float(value[2]))

    def flag(self, key: str, default: Any = ...) -> bool:
        value = self.raw(key, default, expected="true or false")
        if not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {value!r}")
        return value

    def point(self, key: str, default: Any = ...) -> tuple[float, float]:
        value = self.raw(key, default, expected="a pair of numbers [x, y] in metres")
        ok = (
            isinstance(value, list | tuple)
            and len(value) == 2
            and all(isinstance(c, int | float) and not isinstance(c, bool) for c in value)
            and all(math.isfinite(float(c)) for c in value)
        )
        if not ok:
            raise self.error(key, f"expected a pair of numbers [x, y] in metres, got {value!r}")
        return (float(value[0]), float(value[1]))

    def sub(self, key: str, *, required: bool = False) -> _Reader:
        self.used.add(key)
        if key not in self.table:
            if required:
                raise self.error(key, "missing table")
            return type(self)({}, self.field(key), self.source)
        value = self.table[key]
        if not isinstance(value, Mapping):
            raise self.error(key, f"expected a table, got {value!r}")
        return type(self)(value, self.field(key), self.source)

    def tables(self, key: str, *, required: bool = False) -> list[_Reader]:
        self.used.add(key)
        if key not in self.table:
            if required:
                raise self.error(key, "missing; expected one or more [[" + self.field(key) + "]] tables")
            return []
        value = self.table[key]
        if not isinstance(value, list) or not all(isinstance(v, Mapping) for v in value):
            raise self.error(key, "expected an array of tables ([[" + self.field(key) + "]])")
        if required and not value:
            raise self.error(key, "expected one or more [[" + self.field(key) + "]] tables, got none")
        return [type(self)(v, f"{self.field(key)}[{i}]", self.source) for i, v in enumerate(value)]

    def finish(self, allowed: tuple[str, ...] | None = None) -> None:
        """Refuse keys that were never read (typos, misplaced settings)."""
        valid = tuple(allowed) if allowed is not None else tuple(sorted(self.used))
        for key in self.table:
            if key not in valid:
                hint = _suggest(key, valid)
                known = f"; valid keys here: {_quoted(valid)}" if not hint and valid else ""
                raise self.error(key, f"unknown key{hint}{known}")


def _quoted(items: tuple[str, ...] | None) -> str:
    return ", ".join(repr(i) for i in items or ())


def _suggest(word: str, choices: tuple[str, ...]) -> str:
    close = difflib.get_close_matches(word, choices, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _bounds_text(low: float | None, high: float | None, low_open: bool) -> str:
    parts = []
    if low is not None:
        parts.append(f"{'>' if low_open else '>='} {low:g}")
    if high is not None:
        parts.append(f"<= {high:g}")
    return f" {' and '.join(parts)}" if parts else ""


def read_toml(path: str | Path) -> dict[str, Any]:
    """The TOML document in ``path``.

    Raises:
        ScenarioError: the file is missing, unreadable or not TOML (field
            ``(file)`` or ``(syntax)``), naming the file.
    """
    path = Path(path)
    source = str(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError("(file)", "no such file", source=source) from None
    except OSError as exc:
        raise ScenarioError("(file)", f"cannot be read: {exc.strerror}", source=source) from None
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ScenarioError("(file)", "is UTF-16 (it starts with a UTF-16 byte-order mark); TOML files are "
                            "UTF-8: save it as UTF-8", source=source)
    if raw.startswith(b"\xef\xbb\xbf"):
        raise ScenarioError("(file)", "starts with a UTF-8 byte-order mark, which TOML does not allow: "
                            "save it as UTF-8 without a BOM", source=source)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise ScenarioError("(file)", f"is not UTF-8 text (byte {exc.start} on line {line} is "
                            f"0x{raw[exc.start]:02x}); a scenario file is TOML, UTF-8 text",
                            source=source) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("(syntax)", f"not valid TOML: {exc}", source=source) from None
    return data


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file.

    Raises:
        ScenarioError: the file is missing, is not TOML, or a field is wrong;
            the message names the file and the field.
    """
    return parse_scenario(read_toml(path), source=str(path))


def parse_scenario(data: Mapping[str, Any], *, source: str | None = None) -> Scenario:
    """Validate an already-parsed TOML document (a dict) into a :class:`Scenario`."""
    root = _Reader(data, "", source)
    meta = root.sub("scenario")
    name = meta.text("name", Path(source).stem if source else "scenario")
    description = meta.text("description", "")
    meta.finish()

    sim = _simulation(root.sub("simulation"))
    mission = root.sub("mission", required=True)
    path = None
    if mission.has("path"):
        if mission.has("target_m"):
            raise mission.error("target_m", "a path ends where it ends: give mission.target_m or "
                                "[mission.path], not both")
        path = _path(mission.sub("path"))
        target = (math.nan, math.nan)  # where the path ends, once the fleet is read
    else:
        target = mission.point("target_m")
    n_vessels = len(root.table.get("vessel", [])) if isinstance(root.table.get("vessel"), list) else 0
    legs = tuple(_leg(leg, n_vessels) for leg in mission.tables("leg"))
    mission.finish()

    fleet = root.sub("fleet")
    default_vmax = fleet.number("v_max_mps", None, low=0.0, low_open=True) if fleet.has(
        "v_max_mps") else None
    fleet.used.add("v_max_mps")
    fleet_nomoto = _nomoto_overrides(fleet.sub("nomoto"))
    fleet.finish()
    vessel_tables = root.tables("vessel", required=True)
    vessels = tuple(_vessel(v, i, default_vmax, fleet_nomoto, sim.model)
                    for i, v in enumerate(vessel_tables))
    obstacles = tuple(_obstacle(o) for o in root.tables("obstacles"))
    traffic = tuple(_ship(t, k) for k, t in enumerate(root.tables("traffic")))
    traffic_at = len(obstacles)
    obstacles += tuple(ship.obstacle() for ship in traffic)  # each ship sails as a moving circle
    formation = _formation(root.sub("formation"), len(vessels))
    guidance = _guidance(root.sub("guidance"), sim.dt * sim.guidance_every)
    environment = _environment(root.sub("environment"))
    reference = _reference(root.sub("reference"))
    live = _live(root.sub("live"), len(vessels))
    root.finish(TOP_LEVEL)

    if path is not None:
        end = path.table().at(path.progress(np.array([v.position for v in vessels]).mean(axis=0))[1])[0]
        target = (float(end[0]), float(end[1]))
    scenario = Scenario(
        name=name, vessels=vessels, target=target, obstacles=obstacles, formation=formation,
        guidance=guidance, simulation=sim, environment=environment, legs=legs,
        description=description, source=source, reference=reference, live=live, path=path,
        traffic=traffic, traffic_at=traffic_at,
    )
    check_scenario(scenario)
    return scenario


def _simulation(r: _Reader) -> SimulationSpec:
    spec = SimulationSpec(
        model=r.text("model", "kinematic", choices=MODELS),
        dt=r.number("dt_s", 1.0, low=0.0, low_open=True),
        max_time=r.number("max_time_s", 20000.0, low=0.0, low_open=True),
        arrival_tolerance=r.number("arrival_tolerance_m", 3.0, low=0.0, low_open=True),
        guidance_every=r.integer("guidance_every", 1),
        heading_pid=r.gains("heading_pid", [1.0, 0.001, 1.0]),
        speed_pid=r.gains("speed_pid", [2.0, 0.001, 0.001]),
        speed_reference=r.text("speed_reference", "planned", choices=SPEED_REFERENCES),
        drift_compensation=r.flag("drift_compensation", True),
        drift_time_constant=r.number("drift_time_constant_s", 5.0, low=0.0),
        heading_rate_limit=r.text("heading_rate_limit", "off", choices=HEADING_RATE_LIMITS),
        heading_rate=math.radians(r.number("heading_rate_deg_s", math.inf, low=0.0, low_open=True)),
    )
    stated = r.has("heading_rate_deg_s")
    if (spec.heading_rate_limit == "stated") != stated:
        if stated:
            raise r.error("heading_rate_deg_s", 'is read only with heading_rate_limit = "stated", '
                          f'got heading_rate_limit = "{spec.heading_rate_limit}"')
        raise r.error("heading_rate_limit", 'expected heading_rate_deg_s beside "stated" (the turn '
                      "rate [deg/s])")
    r.finish()
    if spec.max_time < spec.dt:
        raise r.error("max_time_s", f"expected at least one step (>= dt_s = {spec.dt:g}), "
                      f"got {spec.max_time:g}")
    return spec


def _nomoto_overrides(r: _Reader) -> dict[str, tuple[float, str]]:
    """``NomotoParams`` field -> (value in SI/radians, dotted field it came from)."""
    out = {}
    for key, (name, factor) in NOMOTO_KEYS.items():
        if not r.has(key):
            continue
        if key == "rudder_limit_deg":  # checked here so the message is in degrees
            value = r.number(key, low=0.0, low_open=True, high=90.0)
        elif key == "rudder_rate_limit_deg_per_s":
            value = r.number(key, low=0.0, low_open=True, allow_inf=True)
        else:
            value = r.number(key)
        out[name] = (value * factor, r.field(key))
    r.finish(tuple(NOMOTO_KEYS))
    return out


def _vessel(r: _Reader, index: int, default_vmax: float | None,
            fleet_nomoto: dict[str, tuple[float, str]], model: str) -> VesselSpec:
    overrides = {**fleet_nomoto, **_nomoto_overrides(r.sub("nomoto"))}
    try:
        params = NomotoParams(**{name: value for name, (value, _) in overrides.items()})
    except ModelParameterError as exc:
        name = str(exc).split(":", 1)[0]
        key = next((k for k, (n, _) in NOMOTO_KEYS.items() if n == name), name)
        where = overrides[name][1] if name in overrides else r.field(f"nomoto.{key}")
        detail = str(exc).split(":", 1)[1].strip() if ":" in str(exc) else str(exc)
        raise ScenarioError(where, f"{detail} (vessel model parameter {key})",
                            source=r.source) from None
    # ANSB needs each vessel's top speed: the Nomoto model's own unless stated.
    fallback = default_vmax if default_vmax is not None else (
        float(params.max_speed) if model == "nomoto" else 1.5)
    spec = VesselSpec(
        name=r.text("name", f"USV{index + 1}"),
        position=r.point("position_m"),
        heading=math.radians(r.number("heading_deg", 0.0)),
        v_max=r.number("v_max_mps", fallback, low=0.0, low_open=True),
        nomoto=params,
    )
    r.finish()
    return spec


def _points(r: _Reader, key: str, width: int, minimum: int, what: str) -> list[tuple[float, ...]]:
    raw = r.raw(key, expected=what)
    ok = (
        isinstance(raw, list)
        and len(raw) >= minimum
        and all(isinstance(p, list) and len(p) == width for p in raw)
        and all(isinstance(c, int | float) and not isinstance(c, bool) and math.isfinite(c)
                for p in raw for c in p)
    )
    if not ok:
        raise r.error(key, f"expected {what}, got {raw!r}")
    return [tuple(float(c) for c in p) for p in raw]


def _outline(r: _Reader) -> list[tuple[float, float]]:
    """The ``vertices_m`` of a polygon: at least three ``[x, y]`` points [m]."""
    points = _points(r, "vertices_m", 2, 3, "at least three points [[x, y], ...] in metres")
    return [(x, y) for x, y in points]


def _track(r: _Reader) -> tuple[tuple[float, float, float], ...]:
    """A moving circle's ``track``: timed waypoints ``[[t_s, x_m, y_m], ...]``, times increasing."""
    points = _points(r, "track", 3, 2, "at least two waypoints [[t_s, x_m, y_m], ...]")
    track = [(t, x, y) for t, x, y in points]
    times = [w[0] for w in track]
    if any(b <= a for a, b in zip(times, times[1:], strict=False)):
        raise r.error("track", f"expected strictly increasing times, got {times}")
    return tuple(track)


def _obstacle(r: _Reader) -> ObstacleSpec:
    shape = r.text("shape", "circle", choices=OBSTACLE_SHAPES)
    influence = r.number("influence_radius_m", 0.0, low=0.0)
    if shape == "polygon":
        vertices = _outline(r)
        from shapely import Polygon
        from shapely.validation import explain_validity

        outline = Polygon(vertices)
        if not outline.is_valid or outline.area <= 0:
            raise r.error("vertices_m", f"expected a simple outline, got {explain_validity(outline)}"
                          if not outline.is_valid else "expected a polygon with an area, got none")
        r.finish(("shape", "influence_radius_m", "vertices_m"))
        return ObstacleSpec(shape="polygon", vertices=tuple(vertices), influence_radius=influence)
    radius = r.number("radius_m", low=0.0, low_open=True)
    track: tuple = ()
    velocity = (0.0, 0.0)
    if r.has("track"):
        if r.has("centre_m") or r.has("velocity_mps"):
            raise r.error("track", "a track replaces centre_m and velocity_mps; give one or the other")
        track = _track(r)
        centre = track[0][1:]
    else:
        centre = r.point("centre_m")
        velocity = r.point("velocity_mps", (0.0, 0.0))
    r.finish(("shape", "influence_radius_m", "radius_m", "centre_m", "velocity_mps", "track"))
    return ObstacleSpec(centre=centre, radius=radius, influence_radius=influence,
                        velocity=velocity, track=track)


def _ship(r: _Reader, index: int) -> Ship:
    """A ``[[traffic]]`` ship: its size and domain, and a constant velocity or a track."""
    name = r.text("name", f"ship {index + 1}")
    length = r.number("length_m", low=0.0, low_open=True)
    beam = r.number("beam_m", low=0.0, low_open=True)
    if beam > length:
        raise r.error("beam_m", f"expected at most length_m ({length:g} m), got {beam:g}")
    hull = hull_radius(length, beam)
    domain = r.number("safe_domain_m", 2.0 * length, low=hull)
    if r.has("track"):
        for key in ("position_m", "course_deg", "speed_mps"):
            if r.has(key):
                raise r.error("track", "a track replaces position_m, course_deg and speed_mps; "
                              f"got {key} too")
        track = _track(r)
        r.finish(("name", "length_m", "beam_m", "safe_domain_m", "track"))
        return Ship(name=name, length=length, beam=beam, domain=domain, track=track)
    position = r.point("position_m")
    course = math.radians(r.number("course_deg", low=-360.0, high=360.0))
    speed = r.number("speed_mps", low=0.0)
    r.finish(("name", "length_m", "beam_m", "safe_domain_m", "position_m", "course_deg", "speed_mps"))
    return Ship(name=name, length=length, beam=beam, domain=domain, position=position, course=course,
                speed=speed)


def _path(r: _Reader) -> PathSpec:
    """``[mission.path]``: a polyline or an ellipse for the fleet's centre (:class:`PathSpec`)."""
    kind = r.text("kind", choices=PATH_KINDS)
    lookahead = r.number("lookahead_m", 10.0, low=0.0, low_open=True)
    speed = r.number("speed_mps", low=0.0, low_open=True) if r.has("speed_mps") else None
    r.used.add("speed_mps")
    if kind == "polyline":
        points = _points(r, "points_m", 2, 2, "at least two points [[x, y], ...] in metres")
        closed = r.flag("closed", False)
        spec = PathSpec(kind=kind, points=tuple((x, y) for x, y in points), closed=closed,
                        turn_radius=r.number("turn_radius_m", 20.0, low=0.0),
                        laps=r.integer("laps", 1) if closed else 1, lookahead=lookahead, speed=speed)
        if not closed and r.has("laps"):
            raise r.error("laps", "an open polyline is sailed once; laps are for a closed path "
                          "(closed = true)")
        r.finish(("kind", "lookahead_m", "speed_mps", "points_m", "closed", "turn_radius_m", "laps"))
        where = "points_m"
    else:
        axes = r.point("semi_axes_m")
        if min(axes) <= 0:
            raise r.error("semi_axes_m", "expected two positive semi-axes [a, b] in metres, got "
                          f"{list(axes)}")
        spec = PathSpec(kind=kind, centre=r.point("centre_m"), semi_axes=axes,
                        orientation=math.radians(r.number("orientation_deg", 0.0)),
                        start=math.radians(r.number("start_deg", 0.0)), clockwise=r.flag("clockwise", True),
                        laps=r.integer("laps", 1), lookahead=lookahead, speed=speed)
        r.finish(("kind", "lookahead_m", "speed_mps", "centre_m", "semi_axes_m", "orientation_deg",
                  "start_deg", "clockwise", "laps"))
        where = "semi_axes_m"
    try:
        spec.table()
    except ValueError as exc:
        raise r.error(where, str(exc)) from None
    return spec


def _leg(r: _Reader, n_vessels: int) -> LegSpec:
    formation = _formation(r.sub("formation"), n_vessels) if r.has("formation") else None
    if formation is None:
        r.used.add("formation")
    spec = LegSpec(waypoint=r.point("waypoint_m"),
                   arrival_radius=r.number("arrival_radius_m", 10.0, low=0.0, low_open=True),
                   formation=formation)
    r.finish()
    return spec


def _environment(r: _Reader) -> Disturbance:
    regions = []
    for region in r.tables("current_region"):
        vertices = _outline(region)
        from shapely import Polygon
        from shapely.validation import explain_validity

        if not Polygon(vertices).is_valid:
            raise region.error("vertices_m", "expected a simple outline, got "
                               + explain_validity(Polygon(vertices)))
        regions.append(CurrentRegion(tuple(vertices), region.point("current_mps")))
        region.finish()
    spec = Disturbance(current=r.point("current_mps", (0.0, 0.0)), regions=tuple(regions),
                       wind_drift=r.point("wind_drift_mps", (0.0, 0.0)))
    r.finish()
    return spec


def _formation(r: _Reader, n_vessels: int) -> FormationSpec:
    shapes = (*SHAPES, "custom")
    shape = r.text("shape", "polygon", choices=shapes)
    size_key = SIZE_KEYS.get(shape, "size_m")
    other = "spacing_m" if size_key == "size_m" else "size_m"
    if r.has(other):
        raise r.error(other, f"shape {shape!r} takes {size_key!r}, not {other!r}")
    size = r.number(size_key, 15.0, low=0.0, low_open=True)
    assignment = r.text("assignment", "optimal", choices=ASSIGNMENTS)
    orientation = r.raw("orientation_deg", None)
    if orientation is not None:
        orientation = math.radians(r.number("orientation_deg"))
    offsets = None
    if shape == "custom":
        raw = r.raw("offsets_m", expected=f"{n_vessels} pairs [[x, y], ...] in metres")
        ok = (
            isinstance(raw, list)
            and len(raw) == n_vessels
            and all(isinstance(p, list) and len(p) == 2 for p in raw)
            and all(isinstance(c, int | float) and not isinstance(c, bool) for p in raw for c in p)
            and all(math.isfinite(float(c)) for p in raw for c in p)
        )
        if not ok:
            raise r.error("offsets_m", f"expected {n_vessels} pairs [[x, y], ...] in metres "
                          f"(one per vessel), got {raw!r}")
        offsets = tuple((float(p[0]), float(p[1])) for p in raw)
    elif r.has("offsets_m"):
        raise r.error("offsets_m", f"only used with shape = \"custom\" (shape is {shape!r})")
    r.finish()
    return FormationSpec(shape=shape, size=size, orientation=orientation, offsets=offsets,
                         assignment=assignment)


def _guidance(r: _Reader, plan_step: float) -> GuidanceSpec:
    method = typing.cast(Method, r.text("method", "ansb", choices=METHODS))
    kinds = tuple(TASK_TYPES)
    raw_priority = r.raw("priority", list(GuidanceSpec.priority))
    if not isinstance(raw_priority, list) or not raw_priority:
        raise r.error("priority", f"expected a non-empty list of task kinds from {_quoted(kinds)}, "
                      f"got {raw_priority!r}")
    for item in raw_priority:
        if item not in kinds:
            raise r.error("priority", f"unknown task kind {item!r}"
                          f"{_suggest(str(item), kinds)}; expected kinds from {_quoted(kinds)}")
    if len(set(raw_priority)) != len(raw_priority):
        raise r.error("priority", f"each task kind may appear once, got {raw_priority!r}")
    projection = r.text("projection", "successive", choices=PROJECTIONS)
    bound = r.flag("speed_bound") if r.has("speed_bound") else r.raw("speed_bound", None)
    hold = r.number("heading_hold_speed_mps", 1e-3, low=0.0)
    task_set = r.text("task_set", "per-vessel", choices=TASK_SETS)
    if task_set != "per-vessel" and not set(PER_VESSEL_FORMATION) & set(raw_priority):
        raise r.error("task_set", f"{task_set!r} replaces {_quoted(PER_VESSEL_FORMATION)} in the "
                      f"priority, which has neither: {raw_priority!r}")
    # The barycentre reading takes its gains from the tasks it replaces.
    wanted = set(raw_priority) | (set(PER_VESSEL_FORMATION) if task_set != "per-vessel" else set())
    params = {kind: _params(r.sub(kind), TASK_TYPES[kind].Params) for kind in kinds
              if kind in wanted or r.has(kind)}
    avoidance = params.get("collision_avoidance") or TASK_TYPES["collision_avoidance"].Params()
    safety = _safety_filter(r.sub("safety_filter"), float(avoidance.vessel_safe_distance_m), plan_step)
    r.finish()
    return GuidanceSpec(method=method, priority=tuple(raw_priority), projection=projection,
                        speed_bound=bound, params=params, heading_hold_speed=hold, task_set=task_set,
                        safety_filter=safety)


def _safety_filter(r: _Reader, separation: float, plan_step: float) -> SafetyFilterSpec:
    """``[guidance.safety_filter]`` (``docs/safety.md``); horizons of at least the plan's step."""
    enabled = r.flag("enabled", False)
    separation = r.number("separation_m", separation, low=0.0, low_open=True)
    low = f"at least the plan's step dt_s x guidance_every = {plan_step:g} s"
    horizon = r.number("horizon_s", 5.0, low=0.0, low_open=True)
    if horizon < plan_step:
        raise r.error("horizon_s", f"expected a number of seconds {low}, got {horizon:g}")
    obstacle_horizon = r.number("obstacle_horizon_s", horizon, low=0.0, low_open=True)
    if obstacle_horizon < plan_step:
        raise r.error("obstacle_horizon_s", f"expected a number of seconds {low}, got {obstacle_horizon:g}")
    ship_horizon = r.number("ship_horizon_s", max(60.0, horizon), low=0.0, low_open=True)
    if ship_horizon < plan_step:
        raise r.error("ship_horizon_s", f"expected a number of seconds {low}, got {ship_horizon:g}")
    max_neighbours = r.integer("max_neighbours", 16, low=1)
    margin = r.number("obstacle_margin_m", 0.0, low=0.0)
    colregs = r.flag("colregs", True)
    kind = r.text("method", "musv", choices=SAFETY_FILTERS)
    gain = (r.number("barrier_gain_per_s", None, low=0.0, low_open=True)
            if r.has("barrier_gain_per_s") else None)
    r.used.add("barrier_gain_per_s")
    if gain is not None and kind != "cbf-qp":
        raise r.error("barrier_gain_per_s", f'is read only with method = "cbf-qp", got method = "{kind}"')
    r.finish()
    return SafetyFilterSpec(enabled=enabled, separation=separation, horizon=horizon,
                            obstacle_horizon=obstacle_horizon, ship_horizon=ship_horizon,
                            max_neighbours=max_neighbours, obstacle_margin=margin, colregs=colregs,
                            kind=kind, barrier_gain=gain)


def _params(r: _Reader, params_type: type) -> Any:
    """Fill a task's frozen ``Params`` dataclass from its table, checking types."""
    hints = typing.get_type_hints(params_type)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(params_type):
        if not r.has(f.name):
            continue
        hint = hints[f.name]
        if typing.get_origin(hint) is typing.Literal:
            values[f.name] = r.text(f.name, choices=tuple(typing.get_args(hint)))
        elif hint is bool:
            values[f.name] = r.flag(f.name)
        elif hint is float:
            values[f.name] = r.number(f.name, low=0.0, low_open=True)
        else:  # pragma: no cover - a task declared a type the reader does not know
            raise TypeError(f"unsupported parameter type {hint!r} for {f.name}")
    r.finish(tuple(f.name for f in dataclasses.fields(params_type)))
    return params_type(**values)


def _live(r: _Reader, n_vessels: int) -> LiveSpec:
    """``[live]``: the vessels' MAVLink addresses and the bridge's settings (``docs/live.md``)."""
    connections: tuple[str, ...] = ()
    if r.has("connections"):
        raw = r.raw("connections")
        if not isinstance(raw, list) or len(raw) != n_vessels:
            count = len(raw) if isinstance(raw, list) else "not a list"
            raise r.error("connections", f"expected {n_vessels} MAVLink addresses, one per "
                          f"[[vessel]] in order, got {count}")
        for k, text in enumerate(raw):
            problem = address_problem(text)
            if problem:
                raise r.error(f"connections[{k}]", problem)
        connections = tuple(raw)
    sysids: tuple[int, ...] = ()
    if r.has("sysids"):
        raw = r.raw("sysids")
        ok = (isinstance(raw, list) and len(raw) == n_vessels
              and all(isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 255 for v in raw))
        if not ok:
            raise r.error("sysids", f"expected {n_vessels} MAVLink system ids 1-255, one per "
                          f"[[vessel]] in order, got {raw!r}")
        if len(set(raw)) != len(raw):
            raise r.error("sysids", f"expected a different system id for each vessel, got {raw!r}")
        sysids = tuple(raw)
    origin = None
    if r.has("origin_lat_deg") or r.has("origin_lon_deg"):
        origin = (r.number("origin_lat_deg", low=-85.0, high=85.0),
                  r.number("origin_lon_deg", low=-180.0, high=180.0),
                  r.number("origin_alt_m", 0.0))
    elif r.has("origin_alt_m"):
        raise r.error("origin_alt_m", "given without origin_lat_deg and origin_lon_deg")
    r.used.update(("origin_lat_deg", "origin_lon_deg", "origin_alt_m"))
    position = r.text("position", "local", choices=LIVE_POSITIONS)
    if position == "global" and origin is None:
        raise r.error("position", "\"global\" needs the frame's origin: set origin_lat_deg and "
                      "origin_lon_deg")
    cruise = r.number("cruise_speed_mps", None, low=0.0, low_open=True) if r.has(
        "cruise_speed_mps") else None
    r.used.add("cruise_speed_mps")
    station = None
    if r.has("ground_station"):
        station = r.raw("ground_station")
        problem = address_problem(station)
        if problem:
            raise r.error("ground_station", problem)
    spec = LiveSpec(
        connections=connections, sysids=sysids,
        rate_hz=r.number("rate_hz", 2.0, low=0.0, low_open=True, high=50.0),
        command=r.text("command", "velocity", choices=LIVE_COMMANDS),
        position=position, origin=origin,
        stale_after=r.number("stale_after_s", 3.0, low=0.0, low_open=True),
        lost_after_missed=r.integer("lost_after_missed", 8, low=0),
        stale_horizon=r.number("stale_horizon_s", 5.0, low=0.0),
        fresh_samples=r.integer("fresh_samples", 3),
        thrust_map=r.text("thrust_map", "rover", choices=LIVE_THRUST_MAPS),
        cruise_speed=cruise,
        wait=r.number("wait_s", 30.0, low=0.0, low_open=True),
        ground_station=station,
        ais_port=r.integer("ais_port", low=0, high=65535) if r.has("ais_port") else None,
        ais_slots=r.integer("ais_slots", 8, low=1, high=64),
        ais_max_age=r.number("ais_max_age_s", 60.0, low=0.0, low_open=True),
    )
    r.used.add("ais_port")
    if spec.ais_port is not None and origin is None:
        raise r.error("ais_port", "AIS positions are geodetic: set origin_lat_deg and origin_lon_deg, "
                      "the scenario frame's origin")
    r.finish()
    return spec


def _reference(r: _Reader) -> dict[str, float | str]:
    """What the paper reports for this scenario: numbers, or a statement as text."""
    out: dict[str, float | str] = {}
    for key, value in r.table.items():
        out[key] = r.text(key) if isinstance(value, str) else r.number(key)
    return out


def check_scenario(s: Scenario) -> None:
    """Checks across fields, for a loaded scenario or one built or changed in code.

    Vessel names of their own, starts outside obstacles, every leg reachable,
    a defined course, and the formation offsets (re-centred with a warning).

    Raises:
        ScenarioError: naming the field (and ``s.source`` when it came from a file).
    """
    source = s.source
    seen: dict[str, int] = {}
    for i, vessel in enumerate(s.vessels):
        if vessel.name in seen:
            # The logs, the report and a live session tell the vessels apart by name.
            raise ScenarioError(f"vessel[{i}].name", f"{vessel.name!r} is vessel[{seen[vessel.name]}]'s "
                                "name too; each vessel needs a name of its own", source=source)
        seen[vessel.name] = i
    if s.obstacles:
        dist, _, _ = boundary(s.obstacles, s.initial_positions(), 0.0)
        for i, k in zip(*np.nonzero(dist <= 0.0), strict=True):
            o = s.obstacles[k]
            where = (f"centre {o.centre}, radius {o.radius:g} m" if o.shape == "circle"
                     else f"polygon of {len(o.vertices)} vertices")
            raise ScenarioError(f"vessel[{i}].position_m", f"starts inside obstacles[{k}] ({where})",
                                source=source)
        # A leg whose end lies inside a fixed obstacle can never be completed.
        ends = s.waypoints()
        dist, _, _ = boundary(tuple(o for o in s.obstacles if not o.moving), ends, 0.0)
        fixed = [k for k, o in enumerate(s.obstacles) if not o.moving]
        for leg, j in zip(*np.nonzero(dist <= 0.0), strict=True):
            field = "mission.target_m" if leg == len(s.legs) else f"mission.leg[{leg}].waypoint_m"
            raise ScenarioError(field, f"inside obstacles[{fixed[j]}]: this leg can never be "
                                "completed", source=source)
    if s.path is not None:
        if s.guidance.task_set != "barycentre":
            raise ScenarioError("guidance.task_set", "a path is followed by the fleet's centre: it needs "
                                '"barycentre" (the per-vessel reading has no centre to steer), got '
                                f"{s.guidance.task_set!r}", source=source)
        if s.legs:
            raise ScenarioError("mission.leg", "a path takes the place of the legs: give "
                                "[mission.path] or [[mission.leg]], not both", source=source)
        end = s.path.table().at(s.path_progress()[1])[0]
        if not np.allclose(end, s.target, atol=1e-6):
            raise ScenarioError("mission.target_m", f"the target {s.target} is not where the path ends "
                                f"({end[0]:.3f}, {end[1]:.3f}) for this fleet's start", source=source)
    elif s.formation.orientation is None and math.dist(
        tuple(s.initial_positions().mean(axis=0)), s.target
    ) < 1e-9:
        raise ScenarioError("mission.target_m", "the target is the fleet's start centre, so the "
                            "course is undefined; set formation.orientation_deg", source=source)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        s.slot_offsets()
    for w in caught:
        if issubclass(w.category, MusvWarning):
            warnings.warn(f"{source or 'scenario'}: formation: {w.message}", MusvWarning, stacklevel=3)
