"""The sweep file: TOML in, a frozen validated :class:`SweepSpec` out.

A sweep file names a base scenario and says what to vary around it::

    [sweep]
    base = "../paper/condition1.toml"   # relative to this file
    seed = 1
    samples = 4                          # random draws per grid point
    method = "ansb"                      # or a list, which sweeps it

    [grid]                               # every combination is run
    r_c_m = [40, 70, 100]
    vessel_safe_distance_m = [3, 5]

    [perturb]                            # drawn afresh for each sample
    start_position_sigma_m = 2.0         # Gaussian, per vessel and axis
    obstacle_shift_m = 10.0              # uniform in a disc, per obstacle
    r_f_m = { uniform = [5, 20] }

Every problem raises :class:`~musv.exceptions.ScenarioError` naming the file
and the dotted field, in the style of the scenario loader; unknown keys get
"did you mean ...?". The format is described in ``docs/sweeps.md``.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from musv.exceptions import MusvError, MusvWarning
from musv.scenario import METHODS, Scenario, load_scenario
from musv.scenario.load import _Reader as TableReader
from musv.scenario.load import read_toml
from musv.scenario.schema import SAFETY_FILTERS

TOP_LEVEL = ("sweep", "grid", "perturb")
SWEEP_KEYS = ("name", "description", "base", "seed", "samples", "method", "paired", "max_time_s",
              "collision_distance_m")
DISTRIBUTIONS = ("uniform", "loguniform")
#: Default closest approach of two vessels that still counts as no collision [m].
COLLISION_DISTANCE_M = 1.0
#: Redraws allowed when a perturbed start falls inside an obstacle or onto another vessel.
MAX_REDRAWS = 1000

#: Random stream of each perturbation: a run's draws for one perturbation come
#: from ``SeedSequence(seed, spawn_key=(key, stream))``, so enabling another
#: perturbation does not change the draws of this one.
START_STREAM = 10
OBSTACLE_STREAM = 11


class SweepError(MusvError):
    """A sweep cannot go on: its output folder belongs to another sweep, the cluster is unreachable."""


@dataclass(frozen=True)
class Parameter:
    """A scalar scenario parameter a sweep can grid or perturb.

    Attributes:
        name: the key in ``[grid]`` / ``[perturb]``, with its unit suffix.
        label: what it is, with the paper's symbol and unit, for plots and tables.
        low: smallest allowed value; ``low_open`` excludes it.
        ansb_only: it only acts under ANSB (an adaptive-gain parameter).
        task: guidance task kind it acts through (``None``: none in particular); a
            sweep of it is refused when the base's priority leaves that task out.
        needs_obstacles: it sets a property of the obstacles.
        stream: its random stream when perturbed (see :data:`START_STREAM`).
    """

    name: str
    label: str
    low: float
    low_open: bool
    ansb_only: bool
    task: str | None
    needs_obstacles: bool
    stream: int

    def allowed(self) -> str:
        """The allowed range as text, e.g. ``"> 0"``."""
        return f"{'>' if self.low_open else '>='} {self.low:g}"

    def accepts(self, value: float) -> bool:
        """Whether ``value`` is in the allowed range."""
        return value > self.low if self.low_open else value >= self.low


#: Every scalar parameter, by its sweep-file key. Applied in :mod:`musv.studies.sweep.design`.
PARAMETERS: dict[str, Parameter] = {p.name: p for p in (
    Parameter("r_c_m", "r_c, ANSB regulation radius (eq. 10) [m]", 0.0, True, True,
              "target_reaching", False, 1),
    Parameter("r_f_m", "r_f, ANSB formation threshold (eq. 16) [m]", 0.0, True, True,
              "formation", False, 2),
    Parameter("vessel_safe_distance_m", "d, safe distance between vessels [m]", 0.0, True, False,
              "collision_avoidance", False, 3),
    Parameter("obstacle_influence_radius_m", "r_in, obstacle influence radius [m]", 0.0, False,
              False, "collision_avoidance", True, 4),
    Parameter("formation_size_m", "formation size (polygon circumradius) [m]", 0.0, True, False,
              None, False, 5),
    Parameter("current_speed_mps", "uniform current speed [m/s]", 0.0, False, False,
              None, False, 6),
)}

#: Grid parameters whose values are names: ``safety_filter`` (``[guidance.safety_filter]``
#: off, or on with that method: :data:`musv.scenario.schema.SAFETY_FILTERS`).
CHOICES: dict[str, tuple[str, ...]] = {"safety_filter": ("off", *SAFETY_FILTERS)}

#: Labels of the other columns a sweep can be summarised by.
LABELS: dict[str, str] = {
    "method": "guidance method",
    "safety_filter": "safety filter",
    "start_shift_max_m": "largest start displacement of any vessel [m]",
    "obstacle_shift_max_m": "largest obstacle displacement [m]",
    **{name: p.label for name, p in PARAMETERS.items()},
}


@dataclass(frozen=True)
class Distribution:
    """A random draw for a scalar parameter.

    Attributes:
        kind: ``"uniform"`` on ``[low, high]``, or ``"loguniform"`` (uniform in
            ``log``, for scale parameters such as ``r_c``).
        low, high: bounds, in the parameter's unit.
    """

    kind: Literal["uniform", "loguniform"]
    low: float
    high: float


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file.

    Attributes:
        name: label of the sweep and of its default output folder.
        description: free text.
        source: the sweep file (for messages), or ``None``.
        base_path: the base scenario file, resolved.
        base: the base scenario, validated by the scenario loader.
        base_digest: SHA-256 of the base scenario's content (parsed TOML
            without ``[scenario]`` and ``[reference]``), to recognise the
            sweep when resuming.
        seed: root of every run's random numbers (``numpy.random.SeedSequence``).
        samples: random draws per grid point.
        paired: the same draws at every grid point (common random numbers);
            otherwise each run draws its own.
        grid: ``(name, values)`` per gridded parameter, in file order;
            ``method`` first when it is swept.
        fixed_method: the one method of every run, when not gridded.
        distributions: ``(name, Distribution)`` per perturbed scalar parameter.
        start_position_sigma: [m] standard deviation of each start coordinate's
            Gaussian offset (0: starts not perturbed).
        obstacle_shift: [m] radius of the disc each obstacle centre moves in,
            uniformly (0: obstacles not moved).
        max_time: [s] end of every run instead of the base's, or ``None``.
        collision_distance: [m] two vessels closer than this count as a collision.
    """

    name: str
    description: str
    source: str | None
    base_path: str
    base: Scenario
    base_digest: str
    seed: int
    samples: int
    paired: bool
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    fixed_method: str | None
    distributions: tuple[tuple[str, Distribution], ...]
    start_position_sigma: float
    obstacle_shift: float
    max_time: float | None
    collision_distance: float

    @property
    def grid_shape(self) -> tuple[int, ...]:
        """Number of values of each gridded parameter."""
        return tuple(len(values) for _, values in self.grid)

    @property
    def n_points(self) -> int:
        """Grid points (1 without a grid)."""
        return math.prod(self.grid_shape)

    @property
    def n_runs(self) -> int:
        """Runs in the sweep: grid points times samples."""
        return self.n_points * self.samples

    @property
    def methods(self) -> tuple[str, ...]:
        """The methods the sweep runs."""
        grid = dict(self.grid)
        return tuple(grid["method"]) if "method" in grid else (str(self.fixed_method),)

    @property
    def perturbs_starts(self) -> bool:
        """Whether the start positions are drawn at random."""
        return self.start_position_sigma > 0

    @property
    def perturbs_obstacles(self) -> bool:
        """Whether the obstacle centres are drawn at random."""
        return self.obstacle_shift > 0 and bool(self.base.obstacles)

    @property
    def perturbed(self) -> bool:
        """Whether anything is random."""
        return bool(self.distributions) or self.perturbs_starts or self.perturbs_obstacles

    def fingerprint(self) -> str:
        """SHA-256 of everything that defines the runs and their rows.

        Two specs with the same fingerprint produce the same table, so a
        sweep may resume into an output folder only under its own fingerprint.
        The name, description and file locations are not part of it.
        """
        data = {
            "base": self.base_digest,
            "seed": self.seed,
            "samples": self.samples,
            "paired": self.paired,
            "grid": [[name, list(values)] for name, values in self.grid],
            "method": self.fixed_method,
            "distributions": [[n, d.kind, d.low, d.high] for n, d in self.distributions],
            "start_position_sigma_m": self.start_position_sigma,
            "obstacle_shift_m": self.obstacle_shift,
            "max_time_s": self.max_time,
            "collision_distance_m": self.collision_distance,
        }
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


# --------------------------------------------------------------------------- reading


class _Reader(TableReader):
    """The scenario loader's typed table access, plus refusing unknown keys by a list."""

    def refuse_unknown(self, valid: tuple[str, ...], what: str = "key") -> None:
        for key in self.table:
            if key not in valid:
                raise self.error(key, f"unknown {what}{_hint(key, valid)}")


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _quoted(items: tuple[str, ...]) -> str:
    return ", ".join(repr(i) for i in items)


def _suggest(word: str, valid: tuple[str, ...]) -> str:
    """``" (did you mean 'x'?)"`` when a valid name is close to ``word``, else ``""``."""
    close = difflib.get_close_matches(word, valid, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _hint(word: str, valid: tuple[str, ...]) -> str:
    """:func:`_suggest`, or the valid names when nothing is close (for unknown keys)."""
    return _suggest(word, valid) or (f"; valid here: {_quoted(valid)}" if valid else "")


def load_sweep(path: str | Path) -> SweepSpec:
    """Load and validate a sweep file and its base scenario.

    Raises:
        ScenarioError: the sweep file or its base scenario is missing, not
            TOML, or has a wrong field; the message names the file and the field.
    """
    path = Path(path)
    return parse_sweep(read_toml(path), source=str(path), directory=path.parent)


def parse_sweep(data: Mapping[str, Any], *, source: str | None = None,
                directory: str | Path = ".") -> SweepSpec:
    """Validate a parsed sweep file (a dict); ``base`` is resolved against ``directory``."""
    root = _Reader(data, "", source)
    root.refuse_unknown(TOP_LEVEL, "table")
    head = root.sub("sweep", required=True)
    head.refuse_unknown(SWEEP_KEYS)

    base_rel = head.text("base", expected="the base scenario file, a path relative to this file")
    base_path = Path(os.path.normpath(Path(directory) / base_rel))
    if not base_path.is_file():
        raise head.error("base", f"no such scenario file: {base_path}")
    base = load_scenario(base_path)  # its own errors name the base file
    name = head.text("name", Path(source).stem if source else base.name)
    description = head.text("description", "")
    seed = head.integer("seed", 0, low=0)
    samples = head.integer("samples", 1, low=1)
    paired = head.flag("paired", True)
    max_time = head.number("max_time_s", None, low=0.0, low_open=True)
    if max_time is not None and max_time < base.simulation.dt:
        raise head.error("max_time_s", f"expected at least one step (>= the base's dt_s = "
                         f"{base.simulation.dt:g}), got {max_time:g}")
    collision = head.number("collision_distance_m", COLLISION_DISTANCE_M, low=0.0)

    grid_r = root.sub("grid")
    grid = _grid(grid_r)
    fixed_method = _method(head, grid_r, grid, base)
    if fixed_method is None:
        grid = [next(g for g in grid if g[0] == "method")] + [g for g in grid if g[0] != "method"]

    pert = root.sub("perturb")
    sigma, shift, distributions = _perturb(pert, grid_r)
    if shift > 0 and not base.obstacles:
        raise pert.error("obstacle_shift_m", "has no effect: the base scenario has no obstacles")
    if samples > 1 and not (distributions or sigma > 0 or (shift > 0 and base.obstacles)):
        raise head.error("samples", f"{samples} draws per grid point, but nothing is perturbed, "
                         "so they would all be the same run; set samples = 1 or add [perturb] entries")

    spec = SweepSpec(
        name=name, description=description, source=source, base_path=str(base_path), base=base,
        base_digest=_digest(base_path), seed=seed, samples=samples, paired=paired,
        grid=tuple(grid), fixed_method=fixed_method, distributions=tuple(distributions),
        start_position_sigma=sigma, obstacle_shift=shift, max_time=max_time,
        collision_distance=collision,
    )
    _check_against_base(spec, grid_r, pert)
    return spec


def _grid(r: _Reader) -> list[tuple[str, tuple[Any, ...]]]:
    valid = ("method", *CHOICES, *PARAMETERS)
    out: list[tuple[str, tuple[Any, ...]]] = []
    for key, values in r.table.items():
        if key not in valid:
            raise r.error(key, f"unknown parameter{_hint(key, valid)}")
        if key == "method" or key in CHOICES:
            choices = METHODS if key == "method" else CHOICES[key]
            kind = "methods" if key == "method" else "names"
            expected = f"a non-empty list of {kind} from {_quoted(choices)}"
            ok = isinstance(values, list) and values and all(isinstance(v, str) for v in values)
            if not ok:
                raise r.error(key, f"expected {expected}, got {values!r}")
            for i, v in enumerate(values):
                if v not in choices:
                    raise r.error(f"{key}[{i}]", f"expected one of {_quoted(choices)}, got {v!r}"
                                  f"{_suggest(v, choices)}")
            parsed: tuple[Any, ...] = tuple(values)
        else:
            p = PARAMETERS[key]
            expected = f"a non-empty list of numbers {p.allowed()} (one value: [x])"
            if not isinstance(values, list) or not values:
                raise r.error(key, f"expected {expected}, got {values!r}")
            for i, v in enumerate(values):
                if not _is_number(v) or not math.isfinite(float(v)) or not p.accepts(float(v)):
                    raise r.error(f"{key}[{i}]", f"expected a number {p.allowed()}, got {v!r}")
            parsed = tuple(float(v) for v in values)
        if len(set(parsed)) != len(parsed):
            raise r.error(key, f"each value may appear once, got {values!r}")
        out.append((key, parsed))
    return out


def _method(head: _Reader, grid_r: _Reader, grid: list, base: Scenario) -> str | None:
    """The fixed method of every run, or ``None`` when the method is gridded."""
    in_grid = any(name == "method" for name, _ in grid)
    if "method" not in head.table:
        return None if in_grid else base.guidance.method
    if in_grid:
        raise head.error("method", "also given in grid.method; give the method in one place")
    value = head.table["method"]
    if isinstance(value, list):  # a list here is the same as grid.method
        sub = _Reader({"method": value}, grid_r.path, head.source)
        grid.append(_grid(sub)[0])
        return None
    if not isinstance(value, str) or value not in METHODS:
        hint = _suggest(value, METHODS) if isinstance(value, str) else ""
        raise head.error("method", f"expected one of {_quoted(METHODS)} or a list of them, "
                         f"got {value!r}{hint}")
    return value


def _perturb(r: _Reader, grid_r: _Reader) -> tuple[float, float, list[tuple[str, Distribution]]]:
    valid = ("start_position_sigma_m", "obstacle_shift_m", *PARAMETERS)
    distributions: list[tuple[str, Distribution]] = []
    for key in r.table:
        if key == "method":
            raise r.error(key, "the method cannot be drawn at random; grid it with "
                          "grid.method = [\"ansb\", \"nsb\"]")
        if key in CHOICES:
            raise r.error(key, f"cannot be drawn at random; grid it (grid.{key} = [...])")
        if key not in valid:
            raise r.error(key, f"unknown perturbation{_hint(key, valid)}")
        if key in grid_r.table:
            raise r.error(key, f"also in [grid] ({grid_r.field(key)}); a parameter is either "
                          "gridded or perturbed")
        if key in PARAMETERS:
            distributions.append((key, _distribution(r, key, PARAMETERS[key])))
    sigma = r.number("start_position_sigma_m", 0.0, low=0.0)
    shift = r.number("obstacle_shift_m", 0.0, low=0.0)
    return sigma, shift, distributions


def _distribution(r: _Reader, key: str, p: Parameter) -> Distribution:
    value = r.table[key]
    example = f"{{uniform = [low, high]}} or {{loguniform = [low, high]}}, values {p.allowed()}"
    if not isinstance(value, Mapping) or len(value) != 1:
        raise r.error(key, f"expected a table with one distribution, {example}, got {value!r}")
    sub = r.sub(key)
    kind = next(iter(value))
    if kind not in DISTRIBUTIONS:
        raise sub.error(kind, f"unknown distribution{_hint(kind, DISTRIBUTIONS)}")
    bounds = value[kind]
    ok = (isinstance(bounds, list) and len(bounds) == 2 and all(_is_number(b) for b in bounds)
          and all(math.isfinite(float(b)) for b in bounds) and float(bounds[0]) < float(bounds[1]))
    if not ok:
        raise sub.error(kind, f"expected [low, high], two finite numbers with low < high, "
                        f"got {bounds!r}")
    low, high = float(bounds[0]), float(bounds[1])
    if not p.accepts(low) or (kind == "loguniform" and low <= 0):
        need = "> 0" if kind == "loguniform" else p.allowed()
        raise sub.error(kind, f"expected low {need} for {key}, got {low:g}")
    return Distribution(kind, low, high)


def _check_against_base(spec: SweepSpec, grid_r: _Reader, pert: _Reader) -> None:
    """Refuse parameters that would have no effect on the base scenario."""
    base = spec.base
    swept = [(grid_r, name) for name, _ in spec.grid if name != "method" and name not in CHOICES]
    swept += [(pert, name) for name, _ in spec.distributions]
    for reader, name in swept:
        p = PARAMETERS[name]
        if p.task is not None and p.task not in base.guidance.priority:
            raise reader.error(name, f"has no effect: the base scenario's guidance.priority "
                               f"has no {p.task!r} task")
        if p.needs_obstacles and not base.obstacles:
            raise reader.error(name, "has no effect: the base scenario has no obstacles")
        if name == "formation_size_m" and base.formation.shape == "custom":
            raise reader.error(name, "has no effect: the base formation is custom (offsets_m)")
        if p.ansb_only and "ansb" not in spec.methods:
            raise reader.error(name, "has no effect: it is an ANSB parameter and the sweep runs NSB only")
        if p.ansb_only and "nsb" in spec.methods:
            warnings.warn(f"{spec.source or 'sweep'}: {reader.field(name)}: acts under ANSB only; "
                          "the NSB runs repeat the same run for each of its values",
                          MusvWarning, stacklevel=4)


def _digest(base_path: Path) -> str:
    """SHA-256 of the base scenario's content, ignoring comments, layout, name and reference."""
    data = read_toml(base_path)
    data = {k: v for k, v in data.items() if k not in ("scenario", "reference")}
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()
