"""From a sweep to its runs: the grid, the random draws and the scenario of each run.

Everything here is a pure function of the :class:`~musv.studies.sweep.spec.SweepSpec`
and a run id, so a run's parameters never depend on which worker ran it, in
which order, or whether the sweep was resumed.

Numbering: grid points enumerate the product of the gridded values in file
order, the last parameter varying fastest; run ``id = point * samples +
sample``.

Randomness: each perturbation of a run draws from its own generator,
``default_rng(SeedSequence(seed, spawn_key=(key, stream)))``, which is
``SeedSequence(seed).spawn(...)[key].spawn(...)[stream]`` without building the
other children. ``key`` is the sample index when the sweep is ``paired``
(every grid point sees the same perturbed missions: common random numbers,
so the comparison across a gridded parameter is not blurred by the draws)
and the run id otherwise; ``stream`` is fixed per perturbation
(:class:`~musv.studies.sweep.spec.Parameter.stream`), so adding a perturbation to a
sweep file leaves the others' draws as they were.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from musv.exceptions import ScenarioError
from musv.scenario import Scenario
from musv.studies.sweep.spec import (
    MAX_REDRAWS,
    OBSTACLE_STREAM,
    PARAMETERS,
    START_STREAM,
    Distribution,
    SweepSpec,
)

Point = tuple[float, float]


@dataclass(frozen=True)
class RunSettings:
    """What one run changes in the base scenario. Plain data, cheap to send to a worker.

    Attributes:
        run_id: ``grid_point * samples + sample``.
        grid_point: index of the grid point.
        sample: index of the random draw at that grid point.
        values: ``(name, value)`` of the method and of every gridded or
            perturbed scalar parameter, in table order.
        start_positions: (N) perturbed start ``(x, y)`` [m], or ``None``.
        obstacle_centres: (M) moved obstacle centres ``(x, y)`` [m], or ``None``.
    """

    run_id: int
    grid_point: int
    sample: int
    values: tuple[tuple[str, Any], ...]
    start_positions: tuple[Point, ...] | None = None
    obstacle_centres: tuple[Point, ...] | None = None

    def value(self, name: str) -> Any:
        """The value of parameter ``name`` in this run."""
        return dict(self.values)[name]


def grid_values(spec: SweepSpec, point: int) -> tuple[tuple[str, Any], ...]:
    """``(name, value)`` of each gridded parameter at grid point ``point``."""
    if not 0 <= point < spec.n_points:
        raise IndexError(f"grid point {point} outside 0..{spec.n_points - 1}")
    out = []
    for name, values in reversed(spec.grid):  # mixed radix, last parameter fastest
        point, index = divmod(point, len(values))
        out.append((name, values[index]))
    return tuple(reversed(out))


def generator(spec: SweepSpec, run_id: int, stream: int) -> np.random.Generator:
    """The random generator of one perturbation (``stream``) of run ``run_id``."""
    key = run_id % spec.samples if spec.paired else run_id
    return np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(key, stream)))


def draw(dist: Distribution, rng: np.random.Generator) -> float:
    """One value of ``dist``."""
    if dist.kind == "loguniform":
        return float(math.exp(rng.uniform(math.log(dist.low), math.log(dist.high))))
    return float(rng.uniform(dist.low, dist.high))


def uniform_in_disc(rng: np.random.Generator, radius: float, n: int) -> np.ndarray:
    """(n, 2) [m] points uniform in a disc of ``radius`` about the origin."""
    r = radius * np.sqrt(rng.uniform(0.0, 1.0, n))  # sqrt: uniform in area, not in radius
    theta = rng.uniform(0.0, 2.0 * np.pi, n)
    return np.column_stack([r * np.cos(theta), r * np.sin(theta)])


def _impossible(starts: np.ndarray, centres: np.ndarray, radii: np.ndarray,
                collision_distance: float) -> bool:
    """Whether the mission fails before it begins.

    It does with a start inside an obstacle (the loader's rule: no start
    within a radius), or two vessels starting closer than the collision
    distance [m].
    """
    if centres.size and np.any(np.linalg.norm(starts[:, None] - centres[None], axis=-1) <= radii):
        return True
    i, j = np.triu_indices(len(starts), 1)
    return bool(i.size) and bool(np.min(np.linalg.norm(starts[i] - starts[j], axis=-1))
                                 < collision_distance)


def _geometry(spec: SweepSpec, run_id: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Perturbed starts and obstacle centres, redrawn until the mission is possible (:func:`_impossible`)."""
    base = spec.base
    starts0 = base.initial_positions()
    centres0 = np.array([o.centre for o in base.obstacles], dtype=float).reshape(-1, 2)
    radii = np.array([o.radius for o in base.obstacles], dtype=float)
    if not (spec.perturbs_starts or spec.perturbs_obstacles):
        return None, None
    rng_s = generator(spec, run_id, START_STREAM)
    rng_o = generator(spec, run_id, OBSTACLE_STREAM)
    for _ in range(MAX_REDRAWS):
        # Redrawing the whole geometry (not one vessel) keeps the draws
        # independent of the order in which vessels would be checked.
        starts = starts0 + rng_s.normal(0.0, spec.start_position_sigma, starts0.shape) \
            if spec.perturbs_starts else starts0
        centres = centres0 + uniform_in_disc(rng_o, spec.obstacle_shift, len(centres0)) \
            if spec.perturbs_obstacles else centres0
        if not _impossible(starts, centres, radii, spec.collision_distance):
            return (starts if spec.perturbs_starts else None,
                    centres if spec.perturbs_obstacles else None)
    raise ScenarioError("perturb", f"run {run_id}: no draw in {MAX_REDRAWS} put every start outside "
                        "every obstacle and the vessels at least collision_distance_m apart; reduce "
                        "start_position_sigma_m or obstacle_shift_m", source=spec.source)


def _points(a: np.ndarray | None) -> tuple[Point, ...] | None:
    return None if a is None else tuple((float(x), float(y)) for x, y in a)


def plan_run(spec: SweepSpec, run_id: int) -> RunSettings:
    """The settings of run ``run_id`` (pure: the same for the same spec and id)."""
    if not 0 <= run_id < spec.n_runs:
        raise IndexError(f"run {run_id} outside 0..{spec.n_runs - 1}")
    point, sample = divmod(run_id, spec.samples)
    values = list(grid_values(spec, point))
    if spec.fixed_method is not None:
        values.insert(0, ("method", spec.fixed_method))
    for name, dist in spec.distributions:
        values.append((name, draw(dist, generator(spec, run_id, PARAMETERS[name].stream))))
    starts, centres = _geometry(spec, run_id)
    return RunSettings(run_id=run_id, grid_point=point, sample=sample, values=tuple(values),
                       start_positions=_points(starts), obstacle_centres=_points(centres))


def plan_runs(spec: SweepSpec, run_ids: Iterable[int] | None = None) -> list[RunSettings]:
    """:func:`plan_run` for ``run_ids`` (default: every run), in the order given."""
    ids = range(spec.n_runs) if run_ids is None else run_ids
    return [plan_run(spec, i) for i in ids]


def _task_param(kind: str, field: str) -> Callable[[Scenario, float], Scenario]:
    def apply(s: Scenario, value: float) -> Scenario:
        params = dict(s.guidance.params)
        params[kind] = replace(params[kind], **{field: value})
        return replace(s, guidance=replace(s.guidance, params=params))
    return apply


def _influence(s: Scenario, value: float) -> Scenario:
    return replace(s, obstacles=tuple(replace(o, influence_radius=value) for o in s.obstacles))


def _size(s: Scenario, value: float) -> Scenario:
    return replace(s, formation=replace(s.formation, size=value))


def _current(s: Scenario, speed: float) -> Scenario:
    # The base's uniform current keeps its direction; without one the current
    # sets to starboard of the x axis (+y), across the paper's courses.
    c = np.asarray(s.environment.current, dtype=float)
    direction = c / np.linalg.norm(c) if np.linalg.norm(c) > 0 else np.array([0.0, 1.0])
    current = tuple(float(x) for x in speed * direction)
    return replace(s, environment=replace(s.environment, current=current))


#: How each scalar parameter of :data:`~musv.studies.sweep.spec.PARAMETERS` is set on a scenario.
SETTERS: dict[str, Callable[[Scenario, float], Scenario]] = {
    "r_c_m": _task_param("target_reaching", "regulation_radius_m"),
    "r_f_m": _task_param("formation", "threshold_m"),
    "vessel_safe_distance_m": _task_param("collision_avoidance", "vessel_safe_distance_m"),
    "obstacle_influence_radius_m": _influence,
    "formation_size_m": _size,
    "current_speed_mps": _current,
}


def apply_settings(base: Scenario, settings: RunSettings, *, max_time: float | None = None) -> Scenario:
    """The scenario of one run: ``base`` with ``settings`` (and ``max_time`` [s]) applied."""
    s = base
    for name, value in settings.values:
        if name == "method":
            s = s.with_method(value)
        elif name == "safety_filter":
            s = s.with_safety_filter(value)
        else:
            s = SETTERS[name](s, float(value))
    if settings.start_positions is not None:
        s = replace(s, vessels=tuple(replace(v, position=p)
                                     for v, p in zip(s.vessels, settings.start_positions, strict=True)))
    if settings.obstacle_centres is not None:
        s = replace(s, obstacles=tuple(replace(o, centre=c)
                                       for o, c in zip(s.obstacles, settings.obstacle_centres,
                                                       strict=True)))
    if max_time is not None:
        s = replace(s, simulation=replace(s.simulation, max_time=max_time))
    return replace(s, name=f"{base.name}-run{settings.run_id}")


def scenario_for(spec: SweepSpec, settings: RunSettings) -> Scenario:
    """The scenario of one run of ``spec``."""
    return apply_settings(spec.base, settings, max_time=spec.max_time)


def parameter_row(spec: SweepSpec, settings: RunSettings) -> dict[str, Any]:
    """The parameter columns of a run's row: ids, values, displacements and positions."""
    row: dict[str, Any] = {"run_id": settings.run_id, "grid_point": settings.grid_point,
                           "sample": settings.sample, **dict(settings.values)}
    if settings.start_positions is not None:
        moved = np.asarray(settings.start_positions) - spec.base.initial_positions()
        row["start_shift_max_m"] = float(np.linalg.norm(moved, axis=1).max())
    if settings.obstacle_centres is not None:
        centres0 = np.array([o.centre for o in spec.base.obstacles], dtype=float)
        moved = np.asarray(settings.obstacle_centres) - centres0
        row["obstacle_shift_max_m"] = float(np.linalg.norm(moved, axis=1).max())
    for i, (x, y) in enumerate(settings.start_positions or (), 1):
        row[f"start_{i}_x_m"], row[f"start_{i}_y_m"] = x, y
    for k, (x, y) in enumerate(settings.obstacle_centres or (), 1):
        row[f"obstacle_{k}_x_m"], row[f"obstacle_{k}_y_m"] = x, y
    return row
