"""Checks for a behaviour's author: :func:`check_task` (issue 14).

A behaviour (:mod:`musv.tasks.base`) is two things that must agree: its task
function, ``sigma(p)`` with Jacobian ``J = d sigma / d p``, desired value
``sigma_d`` and gain law, given in NumPy by :meth:`Task.task_function`, and
its compiled ``level``, which the engine runs. :func:`check_task` checks

1. the Jacobian against central finite differences of ``sigma``, at random
   points around random fleets, for every instance (points where ``sigma`` is
   not smooth within the difference step, such as a polygon's medial axis or
   a vessel on what it avoids, are left out and counted);
2. the engine against eq. 8, ``v = J^+ (lambda (sigma_d - sigma) + f)``,
   computed here in NumPy from the task function and the behaviour's gain law
   (SVD pseudo-inverse, the gain laws of eqs. 10, 13 and 16): each level's
   task velocity and activity in :meth:`musv.guidance.Guidance.step` (its
   ``levels=True`` output, before fusion and the speed bound), for random
   fleets whose priority stack holds the behaviour alone and with the
   package's behaviours, under NSB and ANSB.

Nothing compiled is called on the NumPy side, so an error in the kernel, its
dispatch by the engine, or the task function shows. The steps are first
steps (no avoidance active before: eq. 13's onset error is the error now).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from musv.fleet import FleetState
from musv.formations import SHAPES
from musv.geometry import TINY, FloatArray
from musv.guidance import Guidance
from musv.nsb.pinv import RANK_TOL
from musv.obstacles import Obstacle
from musv.scenario.schema import FormationSpec, GuidanceSpec, Method, Scenario, VesselSpec
from musv.tasks.base import TASK_TYPES, Task, TaskFunction
from musv.tasks.gains import CONSTANT, ONSET, SOFT_SATURATION, GainLaw

#: The package's own behaviours, which share the stack with the one checked.
BUILT_IN = ("collision_avoidance", "target_reaching", "formation")


class TaskCheckError(AssertionError):
    """A behaviour failed :func:`check_task`; the message says where and by how much."""


@dataclass(frozen=True)
class TaskCheckReport:
    """What :func:`check_task` measured on a behaviour that passed.

    Attributes:
        kind: the behaviour.
        fleets: random fleets planned (each once alone, once with the package's behaviours).
        jacobian_error: worst ``|J - finite differences| / (1 + |finite differences|)``
            over every judged entry.
        jacobian_entries: (point, vessel, instance, row, axis) entries judged.
        jacobian_skipped: finite entries left out: ``sigma`` not smooth within the step.
        velocity_error: [m/s] worst ``|engine - eq. 8|`` of a task velocity.
        velocity_entries: (fleet, vessel, level) task velocities compared.
        active_entries: of those, how many act.
    """

    kind: str
    fleets: int
    jacobian_error: float
    jacobian_entries: int
    jacobian_skipped: int
    velocity_error: float
    velocity_entries: int
    active_entries: int


def check_task(task_type: type[Task] | str, params: Any = None, *, fleets: int = 12, points: int = 8,
               seed: int = 0, jacobian_tol: float = 1e-6, velocity_tol: float = 1e-12,
               step: float = 1e-6) -> TaskCheckReport:
    """Check a registered behaviour's Jacobian and the engine's eq. 8 against its task function.

    Args:
        task_type: the :class:`Task` subclass (registered: defined with a
            ``kind``), or its kind.
        params: its ``Params`` for the scenarios; a function of a
            :class:`numpy.random.Generator` giving one per fleet; or None: the
            package's behaviours draw theirs at random, others use ``Params()``.
        fleets: random fleets (2-8 vessels, up to 3 obstacles: circles fixed,
            moving and on tracks, and polygons), half under NSB, half ANSB.
        points: random evaluation points per fleet for the finite differences
            (one per vessel each, around the fleet).
        seed: of the random draws (the same seed, the same checks).
        jacobian_tol: on ``|J - finite differences| / (1 + |finite differences|)``.
        velocity_tol: [m/s] on ``|engine - eq. 8|``, before the speed bound.
        step: the finite-difference step, relative to ``max(1, |p|)`` [m].

    Returns:
        The worst errors found, and how many entries were judged.

    Raises:
        TaskCheckError: naming the behaviour, the instance (level), the vessel
            and fleet, and the error, if a check fails or cannot be made (the
            behaviour is not registered, gives no task function, or its
            arrays are not shaped as :class:`musv.tasks.base.TaskFunction` says).
    """
    cls = _registered(task_type)
    kind = cls.kind
    if cls.coupled:
        raise TaskCheckError(f"check_task({kind!r}): a fleet-level task (Task.coupled): its Jacobian "
                             "couples the vessels, and check_task checks each vessel's own; check it "
                             "against a fleet-level computation of eq. 8 instead")
    rng = np.random.default_rng(seed)
    jac_worst, jac_n, jac_skipped = 0.0, 0, 0
    vel_worst, vel_n, act_n = 0.0, 0, 0
    judged_instances: set[str] = set()
    seen: dict[str, None] = {}  # every instance's label, in order
    for f in range(fleets):
        method: Method = "nsb" if f % 2 == 0 else "ansb"
        scenario, fleet = _random_fleet(rng, method)
        own = _params(kind, params, rng)
        others = {k: _params(k, None, rng) for k in BUILT_IN if k != kind}
        mixed = [kind, *others]
        rng.shuffle(mixed)
        for priority in ([kind], mixed):
            spec = GuidanceSpec(method=method, priority=tuple(priority), params={kind: own, **others})
            s = Scenario(name=scenario.name, vessels=scenario.vessels, target=scenario.target,
                         obstacles=scenario.obstacles, formation=scenario.formation, guidance=spec)
            where = f"fleet {f} ({method}, stack {list(priority)})"
            guidance = Guidance.from_scenario(s)
            position = [t.kind for t in guidance.tasks].index(kind)
            task = guidance.tasks[position]
            labels = task.labels()
            seen.update(dict.fromkeys(labels))
            column = sum(t.n_instances for t in guidance.tasks[:position])
            if len(priority) == 1:  # the Jacobian first: eq. 8 rests on it
                worst, n_judged, n_skipped, judged = _check_jacobian(
                    task, fleet, rng, points, step, jacobian_tol, f"check_task({kind!r}) {where}")
                jac_worst = max(jac_worst, worst)
                jac_n += n_judged
                jac_skipped += n_skipped
                judged_instances |= judged
            out, _ = guidance.step(fleet, guidance.initial_memory(fleet), levels=True)
            want, active = _eq8(task, fleet, s.v_max(), where)
            got = out.task_velocity[:, column:column + task.n_instances]
            got_active = out.active[:, column:column + task.n_instances]
            differs = got_active != active
            if differs.any():
                i, k = (int(x) for x in np.argwhere(differs)[0])
                raise TaskCheckError(
                    f"check_task({kind!r}): instance {labels[k]!r} on vessel {i} of {where}: the engine "
                    f"says it {'acts' if got_active[i, k] else 'does not act'}, the task function says "
                    f"it {'acts' if active[i, k] else 'does not'} ({int(differs.sum())} such entries)")
            err = np.max(np.abs(got - want), axis=-1)
            i, k = (int(x) for x in np.unravel_index(int(np.argmax(err)), err.shape))
            if not err[i, k] <= velocity_tol:
                raise TaskCheckError(
                    f"check_task({kind!r}): the engine's task velocity of instance {labels[k]!r} on vessel "
                    f"{i} of {where} differs from eq. 8 computed from the task function by "
                    f"{err[i, k]:.3g} m/s > {velocity_tol:g}: engine {got[i, k].tolist()}, eq. 8 "
                    f"{want[i, k].tolist()}")
            vel_worst = max(vel_worst, float(err[i, k]))
            vel_n += err.size
            act_n += int(active.sum())
    unjudged = [label for label in seen if label not in judged_instances]
    if fleets > 0 and unjudged:
        raise TaskCheckError(f"check_task({kind!r}): no point where sigma is smooth and defined was found "
                             f"for instances {unjudged}: their Jacobians are not checked")
    return TaskCheckReport(kind=kind, fleets=fleets, jacobian_error=jac_worst, jacobian_entries=jac_n,
                           jacobian_skipped=jac_skipped, velocity_error=vel_worst, velocity_entries=vel_n,
                           active_entries=act_n)


def _registered(task_type: type[Task] | str) -> type[Task]:
    """The behaviour ``task_type`` (a class or a kind), checked to be registered."""
    if isinstance(task_type, str):
        if task_type not in TASK_TYPES:
            raise TaskCheckError(f"check_task: no behaviour of kind {task_type!r} is registered "
                                 f"(known: {sorted(TASK_TYPES)})")
        return TASK_TYPES[task_type]
    kind = str(getattr(task_type, "kind", ""))
    is_task = isinstance(task_type, type) and issubclass(task_type, Task)
    if not is_task or TASK_TYPES.get(kind) is not task_type:
        raise TaskCheckError(f"check_task: {task_type!r} is not a registered behaviour (a Task subclass "
                             "with a kind; see musv.tasks.base)")
    return task_type


def _task_function(task: Task, positions: FloatArray, fleet: FleetState, where: str) -> TaskFunction:
    """``task.task_function``, its shapes checked against :class:`TaskFunction`'s."""
    try:
        tf = task.task_function(positions, fleet)
    except NotImplementedError as error:
        raise TaskCheckError(f"check_task({task.kind!r}): {error}; check_task needs it "
                             "(musv.tasks.base.Task.task_function)") from error
    n, k = len(positions), task.n_instances
    sigma = np.asarray(tf.sigma)
    m = sigma.shape[-1] if sigma.ndim == 3 else 0
    shapes = {"sigma": (n, k, m), "jacobian": (n, k, m, 2), "desired": (n, k, m), "active": (n, k)}
    if tf.feedforward is not None:
        shapes["feedforward"] = (n, k)
    for name, shape in shapes.items():
        got = np.shape(getattr(tf, name))
        if got != shape or m not in (1, 2):
            want = str(shape) if m in (1, 2) else str(shape).replace(f", {m}", ", m", 1)
            raise TaskCheckError(f"check_task({task.kind!r}) {where}: task_function's {name} is shaped "
                                 f"{got}, expected {want} (N = {n} vessels, K = n_instances = {k} "
                                 "instances, m = 1 or 2 rows)")
    return tf


def _gain(law: GainLaw, error: FloatArray, v_max: FloatArray) -> FloatArray:
    """``lambda`` [1/s] of the laws (eqs. 10, 13, 16), at a first step (onset error = error now)."""
    if law.code == CONSTANT:
        return np.full(error.shape, float(law.parameter))
    if law.code == SOFT_SATURATION:
        return v_max / np.sqrt(error * error + law.parameter ** 2)
    if law.code == ONSET:
        return v_max / np.maximum(error, TINY)
    raise TaskCheckError(f"check_task: no NumPy form of the gain law {law!r} (code {law.code})")


def _pinv(jacobian: FloatArray) -> FloatArray:
    """Pseudo-inverse of (..., m, 2) Jacobians by SVD, singular values ``<= RANK_TOL`` dropped."""
    u, s, vt = np.linalg.svd(jacobian, full_matrices=False)
    inv = np.zeros_like(s)
    np.divide(1.0, s, out=inv, where=s > RANK_TOL)
    return np.swapaxes(vt, -1, -2) @ (inv[..., :, None] * np.swapaxes(u, -1, -2))


def _eq8(task: Task, fleet: FleetState, v_max: FloatArray, where: str) -> tuple[FloatArray, np.ndarray]:
    """Eq. 8 of every vessel and instance from the task function: (N, K, 2) [m/s] and (N, K) activity."""
    tf = _task_function(task, fleet.positions, fleet, where)
    active = np.asarray(tf.active, dtype=bool)
    error = np.where(active[..., None], np.asarray(tf.desired) - np.asarray(tf.sigma), 0.0)  # sigma_d - sigma
    jac = np.where(active[..., None, None], np.asarray(tf.jacobian, dtype=float), 0.0)
    norm = np.sqrt(np.sum(error * error, axis=-1))
    vm = np.broadcast_to(np.asarray(v_max, dtype=float)[:, None], norm.shape)
    rate = _gain(task.gain_law, norm, vm)[..., None] * error
    if tf.feedforward is not None:
        ff = np.where(active, np.asarray(tf.feedforward, dtype=float), 0.0)
        rate[..., 0] += ff
        if task.gain_law.bounds_speed:  # the law's promise |rate| <= v_max holds with the feed-forward
            size = np.sqrt(np.sum(rate * rate, axis=-1))
            capped = (ff != 0.0) & (size > vm)
            rate[capped] *= (vm[capped] / size[capped])[:, None]
    velocity = (_pinv(jac) @ rate[..., None])[..., 0]
    return np.where(active[..., None], velocity, 0.0), active


def _check_jacobian(task: Task, fleet: FleetState, rng: np.random.Generator, points: int, step: float,
                    tol: float, where: str) -> tuple[float, int, int, set[str]]:
    """``J`` against central differences of ``sigma`` at ``points`` random positions of the fleet.

    An entry is judged where ``sigma`` is defined at all five points of its
    difference and smooth across them: the second-order one-sided
    derivatives either side agree within ``tol / 2`` (a kink within two steps
    would set them apart by its jump, which a central difference across it
    would halve and hide), and so do the central differences over one step
    and two (their gap is three times the truncation error of the first:
    close to a singular point, such as a vessel on what it avoids, it grows).

    Returns:
        ``(worst error, entries judged, finite entries skipped, instances judged)``.
    """
    labels = task.labels()
    n = len(fleet.positions)
    worst, judged_n, skipped = 0.0, 0, 0
    judged: set[str] = set()
    for _ in range(points):
        scale = np.exp(rng.uniform(math.log(0.05), math.log(30.0), size=(n, 1)))
        p = fleet.positions + scale * rng.normal(size=(n, 2))
        h = step * np.maximum(1.0, np.max(np.abs(p), axis=1))  # (N,) [m]
        base = _task_function(task, p, fleet, where)
        s0 = np.asarray(base.sigma, dtype=float)
        for axis in range(2):
            shift = np.zeros((n, 2))
            shift[:, axis] = h
            s = {c: np.asarray(_task_function(task, p + c * shift, fleet, where).sigma, dtype=float)
                 for c in (-2, -1, 1, 2)}
            hh = h[:, None, None]
            central = (s[1] - s[-1]) / (2.0 * hh)
            wide = (s[2] - s[-2]) / (4.0 * hh)
            forward = (-3.0 * s0 + 4.0 * s[1] - s[2]) / (2.0 * hh)
            backward = (3.0 * s0 - 4.0 * s[-1] + s[-2]) / (2.0 * hh)
            jac = np.asarray(base.jacobian, dtype=float)[..., axis]
            finite = np.isfinite(s0) & np.isfinite(jac)
            for c in s:
                finite &= np.isfinite(s[c])
            with np.errstate(invalid="ignore"):
                size = 0.5 * tol * (1.0 + np.abs(central))
                smooth = finite & (np.abs(forward - backward) <= size) & (np.abs(wide - central) <= size)
                err = np.where(smooth, np.abs(jac - central) / (1.0 + np.abs(central)), 0.0)
            skipped += int(finite.sum() - smooth.sum())
            judged_n += int(smooth.sum())
            judged |= {labels[k] for k in np.flatnonzero(smooth.any(axis=(0, 2)))}
            i, k, r = np.unravel_index(int(np.argmax(err)), err.shape)
            if not err[i, k, r] <= tol:
                raise TaskCheckError(
                    f"{where}: the Jacobian of instance {labels[k]!r} (row {r}, d/d{'xy'[axis]}) on vessel "
                    f"{i} at p = {p[i].tolist()} differs from central finite differences of sigma by "
                    f"{err[i, k, r]:.3g} (relative) > {tol:g}: J = {jac[i, k, r]!r}, finite differences "
                    f"{central[i, k, r]!r} (step {h[i]:.3g} m)")
            worst = max(worst, float(err[i, k, r]))
    return worst, judged_n, skipped, judged


def _params(kind: str, params: Any, rng: np.random.Generator) -> Any:
    """The ``Params`` of behaviour ``kind`` for one fleet (see :func:`check_task`)."""
    if callable(params) and not isinstance(params, type):
        return params(rng)
    if params is not None:
        return params
    cls = TASK_TYPES[kind].Params
    if kind == "target_reaching":
        return cls(gain_per_s=rng.uniform(1e-4, 0.05), regulation_radius_m=rng.uniform(1.0, 100.0))
    if kind == "formation":
        return cls(gain_per_s=rng.uniform(1e-3, 0.2), threshold_m=rng.uniform(1.0, 50.0))
    if kind == "collision_avoidance":
        return cls(gain_per_s=rng.uniform(1e-3, 0.5), vessel_safe_distance_m=rng.uniform(0.5, 20.0),
                   inter_vessel_rule=str(rng.choice(["logical", "symmetric"])),
                   compensate_vessel_motion=bool(rng.integers(2)))
    return cls()


def _obstacle(rng: np.random.Generator) -> Obstacle:
    """A random obstacle: a circle (fixed, at a constant velocity, on a timed track) or a polygon."""
    shape = rng.choice(["circle", "moving", "track", "polygon", "polygon"])
    influence = 0.0 if rng.integers(4) == 0 else float(rng.uniform(0.01, 5.0))
    centre = rng.uniform(-60.0, 60.0, size=2)
    if shape == "polygon":
        # Star-shaped about its centre (the angles increase), so a simple outline; either orientation.
        k = int(rng.integers(3, 8))
        steps = np.arange(k) + rng.uniform(-0.3, 0.3, k)
        angles = rng.uniform(-math.pi, math.pi) + 2.0 * math.pi * steps / k
        if rng.integers(2):
            angles = angles[::-1]
        vertices = centre + rng.uniform(2.0, 15.0, size=(k, 1)) * np.column_stack([np.cos(angles),
                                                                                    np.sin(angles)])
        return Obstacle(shape="polygon", vertices=tuple((float(x), float(y)) for x, y in vertices),
                        influence_radius=influence)
    radius = float(rng.uniform(0.5, 15.0))
    if shape == "track":
        times = np.cumsum(rng.uniform(1.0, 30.0, size=int(rng.integers(2, 4)))) - rng.uniform(0.0, 10.0)
        track = tuple((float(t), float(rng.uniform(-60.0, 60.0)), float(rng.uniform(-60.0, 60.0)))
                      for t in times)
        return Obstacle(centre=(track[0][1], track[0][2]), radius=radius, influence_radius=influence,
                        track=track)
    moving = shape == "moving"
    velocity = (float(rng.uniform(-2.0, 2.0)), float(rng.uniform(-2.0, 2.0))) if moving else (0.0, 0.0)
    return Obstacle(centre=(float(centre[0]), float(centre[1])), radius=radius, influence_radius=influence,
                    velocity=velocity)


def _random_fleet(rng: np.random.Generator, method: Method) -> tuple[Scenario, FleetState]:
    """A random scenario (its guidance set later) and a fleet state in it.

    The state is often awkward on purpose: vessels near or on each other, near
    or on an obstacle (a circle's centre, a polygon's edge), on their goals.
    """
    n = int(rng.integers(2, 9))
    starts = rng.uniform(-60.0, 60.0, size=(n, 2))
    v_max = rng.uniform(0.2, 3.0, size=n)
    shape = str(rng.choice(sorted(SHAPES)))
    orientation = None if rng.integers(2) else float(rng.uniform(-math.pi, math.pi))
    formation = FormationSpec(shape=shape, size=float(rng.uniform(2.0, 30.0)), orientation=orientation,
                              assignment=str(rng.choice(["optimal", "fixed"])))
    obstacles = tuple(_obstacle(rng) for _ in range(int(rng.integers(0, 4))))
    scenario = Scenario(
        name="check_task",
        vessels=tuple(VesselSpec(f"USV{i + 1}", (float(x), float(y)), 0.0, float(vm))
                      for i, ((x, y), vm) in enumerate(zip(starts, v_max, strict=True))),
        target=(float(rng.uniform(-150.0, 150.0)), float(rng.uniform(-150.0, 150.0))),
        obstacles=obstacles, formation=formation, guidance=GuidanceSpec(method=method))
    t = float(rng.uniform(0.0, 60.0))
    goals = scenario.goals()
    positions = np.zeros((n, 2))
    for i in range(n):
        options = ["free", "goal"] + ["near_vessel", "near_vessel", "on_vessel"] * (i > 0) \
            + ["near_obstacle", "near_obstacle", "on_obstacle"] * bool(obstacles)
        how = str(rng.choice(options))
        direction = np.array([math.cos(a := rng.uniform(-math.pi, math.pi)), math.sin(a)])
        if how == "free":
            positions[i] = rng.uniform(-60.0, 60.0, size=2)
        elif how == "goal":
            positions[i] = goals[i]
        elif how in ("near_vessel", "on_vessel"):
            j = int(rng.integers(0, i))
            rho = rng.uniform(0.0, 20.0) if how == "near_vessel" else 0.0
            positions[i] = positions[j] + rho * direction
        else:
            o = obstacles[int(rng.integers(len(obstacles)))]
            if o.shape == "polygon":
                v = np.asarray(o.vertices)
                if how == "on_obstacle":  # the middle of an edge
                    k = int(rng.integers(len(v)))
                    positions[i] = 0.5 * (v[k] + v[(k + 1) % len(v)])
                else:
                    positions[i] = v.mean(axis=0) + rng.uniform(0.0, 20.0) * direction
            else:
                rho = 0.0 if how == "on_obstacle" else rng.uniform(0.0, 1.3) * o.safe_distance
                positions[i] = o.centre_at(t) + rho * direction
    fleet = FleetState(positions, rng.uniform(-math.pi, math.pi, size=n), rng.uniform(0.0, 3.0, size=n), t)
    return scenario, fleet

