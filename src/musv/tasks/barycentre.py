"""Barycentre and formation shape: the fleet-level formation tasks of the classic NSB.

Arrichiello, Chiaverini and Fossen (2006) and Antonelli, Arrichiello and
Chiaverini move a formation with two tasks of the whole fleet instead of the
paper's per-vessel target reaching and formation (eqs. 9-11, 15-17). With
``p`` the fleet's stacked positions (2N) and ``c = (1/N) sum_i p_i``:

* the **barycentre**, ``sigma_b = c`` (2), ``J_b = (1/N) [I I ... I]``
  (2 x 2N), desired value the target ``p_t``; ``J_b^+ = [I; I; ...; I]``,
  so eq. 8 gives every vessel the same velocity,
  ``v_b = lambda_b (p_t - c)``;
* the **formation shape**, ``sigma_f = [p_1 - c; ...; p_N - c]`` (2N),
  ``J_f = (I_N - 11^T / N) (x) I_2``, desired value the slot offsets
  ``delta_f,d`` (which average to zero); ``J_f`` is an orthogonal projector,
  ``J_f^+ = J_f``, so eq. 8 gives ``v_f,i = w_i - mean_j w_j`` with
  ``w_i = lambda_i e_i`` and ``e_i = c + delta_f,d,i - p_i``: each vessel's
  slot error under its gain, with the fleet mean removed.

The two are orthogonal: ``J_b J_f^+ = 0`` (the shape moves no centre) and
``J_f J_b^+ = 0`` (the centre moves no shape), so the null space of the shape,
``N_f = I - J_f^+ J_f``, is the fleet's common motion, where ``v_b`` lies:
``N_f v_b = v_b``, and the shape then converges at its own gain while the
centre moves. Fused shape first (NSB, eq. 4), the plan is ``v_f + v_b``.

Gains (both gain laws): NSB, constants, ``lambda_b`` = the target-reaching
``lambda_c`` and ``lambda_i`` = the formation ``lambda_f`` (IV.A); ANSB, eq. 10
on the centre's distance, ``lambda_b = V / sqrt(D^2 + r_c^2)`` with
``D = |p_t - c|`` and ``V`` the fleet's slowest ``v_max``, and eq. 16 on each
slot error, ``lambda_i = v_max,i / sqrt(|e_i|^2 + r_f^2)``. The parameters
are those of ``[guidance.target_reaching]`` and ``[guidance.formation]``: the
same mission under the other reading of the tasks.

The speed bound (ANSB) is shared as a priority choice, shape first: the shape
takes what it needs of each vessel's ``v_max`` and the barycentre gets one
factor for the whole fleet, ``s = min_i max{s in [0, 1] : |v_f,i + s v_b| <=
v_max,i}`` (0 if some vessel's shape alone takes its whole ``v_max``), so
that the centre moves as one body and the shape is not
distorted by vessels slowed at different rates. The engine's own bound
(:mod:`musv.nsb.speed_bound`) still applies to each vessel after the levels
above (collision avoidance), so ``|v_i| <= v_max`` holds for every vessel.

On a path (``[mission.path]``, :mod:`musv.paths`) the barycentre follows it by
line-of-sight guidance instead of sailing straight to the target: with ``s*``
the path's point nearest the centre (searched from the last step's, a window
of one lookahead ahead: the progress is kept in the memory, in the fleet's
first vessel's slot), ``gamma_p`` the tangent and ``e`` the cross-track error
there, ``v_b = U (cos chi_d, sin chi_d)`` with ``chi_d = gamma_p -
atan(e / Delta)`` and ``U`` the path's speed. Within one lookahead of the
path's end the centre makes for the end under the barycentre's own gain law,
``min(U, lambda_b D)``. The formation frame turns with the tangent: the slots
are ``delta_f,d,i = R(gamma_p) delta_i`` (``delta_i`` in the formation's own
frame), so there is no step turn anywhere, and their own motion is fed
forward (eq. 8's ``sigma_dot_d``): ``omega R' delta_i = omega (-delta_y,
delta_x)`` with the turn rate ``omega = kappa s_dot`` and ``s_dot = (v_b .
t) / (1 - kappa e)`` the centre's progress along the path. That motion comes
with the centre's, so it is part of the barycentre's row and shares its fleet
factor: a fleet slowed by the bound turns its frame more slowly too, and the
slot error stays that of the shape's own dynamics, ``e_dot_i = -lambda_i e_i``.

In the engine the fleet-level maths is done once per fleet and step
(``prepare``); ``level`` stacks each vessel's two rows: the shape with a zero
Jacobian row, since its null space is the common motion and leaves the vessel
free for the barycentre, then the barycentre with ``J = I``, which leaves
nothing below. With collision avoidance above, whose null spaces are each
vessel's own, this is the successive NSB of the whole fleet exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from musv.compiled import kernel
from musv.geometry import FloatArray
from musv.nsb.speed_bound import bound_factor
from musv.nsb.stack import FLEET, VESSEL, record_level, stack_one
from musv.paths import PathTable, path_at, path_nearest
from musv.tasks.base import STACKED, Limits, Task
from musv.tasks.formation import CooperativeFormation, fleet_centre
from musv.tasks.gains import GainLaw, SoftSaturationGain, gain_value, method_gain
from musv.tasks.target import TargetReaching

if TYPE_CHECKING:
    from musv.scenario.schema import Scenario


#: Columns of :attr:`BarycentreData.path`.
(PATH_COUNT, PATH_CLOSED, PATH_END, PATH_LOOKAHEAD, PATH_SPEED, PATH_TURNS) = range(6)
N_PATH = 6


class BarycentreData(NamedTuple):
    """What the compiled barycentre and shape tasks read, for B fleets of N vessels.

    Attributes:
        offsets: (B, N, 2) [m] slot offsets ``delta_f,d`` now (mean zero); on a
            path whose frame turns, written by ``prepare`` from ``body``.
        body: (B, N, 2) [m] the slots in the formation's own frame.
        target: (B, 2) [m] the target ``p_t`` of the centre.
        v_max: (B, N) [m/s] each vessel's maximum speed (the gains and the budget).
        gains: (B, 4) the barycentre's gain law ``(code, parameter)``, then the shape's.
        bounded: (B,) 1.0 where the fleet factor shares the speed bound (ANSB).
        path: (B, N_PATH) each fleet's path (``PATH_*`` columns): its table's
            vertex count (0: no path), closed (1.0), the progress [m] at which
            it ends, the lookahead ``Delta`` [m], the speed ``U`` [m/s], and
            whether the formation frame turns with it (1.0).
        path_points, path_s, path_gamma: (B, M, 2), (B, M), (B, M) each fleet's
            path table (:class:`musv.paths.PathTable`), padded to the longest.
        centre: (B, 2) [m] ``c`` now; centre_velocity: (B, 2) [m/s] ``v_b``
            (eq. 8, or the path's LOS, before the bound); turn_rate: (B,)
            [rad/s] ``omega`` of the formation frame; fleet_factor: (B,) the
            barycentre's factor ``s``; shape_velocity: (B, N, 2) [m/s]
            ``v_f,i``. Written by ``prepare``.
    """

    offsets: np.ndarray
    body: np.ndarray
    target: np.ndarray
    v_max: np.ndarray
    gains: np.ndarray
    bounded: np.ndarray
    path: np.ndarray
    path_points: np.ndarray
    path_s: np.ndarray
    path_gamma: np.ndarray
    centre: np.ndarray
    centre_velocity: np.ndarray
    turn_rate: np.ndarray
    fleet_factor: np.ndarray
    shape_velocity: np.ndarray


@kernel(inline="always")
def _approach(data, b, cx, cy, slowest, cap):
    """``v_b`` toward the target under the barycentre's gain law (eq. 8 or 10), at most ``cap`` [m/s]."""
    dx, dy = data.target[b, 0] - cx, data.target[b, 1] - cy
    d = math.sqrt(dx * dx + dy * dy)
    lam = gain_value(int(data.gains[b, 0]), data.gains[b, 1], d, math.nan, slowest)
    if lam * d > cap:
        lam = cap / d
    return lam * dx, lam * dy


@kernel(inline="always")
def _follow_path(data, b, cx, cy, slowest, memory_in, memory_out, slot):
    """Fleet ``b``'s ``v_b`` on its path (LOS) and its frame's turn rate; the slots turned.

    The progress along the path is carried in the memory slot ``slot`` of the
    fleet's first vessel (NaN at first: the nearest point of the whole path).
    """
    par = data.path[b]
    count, closed, end = int(par[PATH_COUNT]), par[PATH_CLOSED] != 0.0, par[PATH_END]
    delta, speed = par[PATH_LOOKAHEAD], par[PATH_SPEED]
    points, s_table, gamma = data.path_points[b], data.path_s[b], data.path_gamma[b]
    last = memory_in.onset[b, 0, slot] if memory_in.instance[b, 0, slot] >= 0 else math.nan
    if math.isnan(last):
        s = path_nearest(points, s_table, count, closed, cx, cy, 0.0, s_table[count - 1])
    else:
        last = min(last, end)
        s = path_nearest(points, s_table, count, closed, cx, cy, last, min(last + delta, end))
    memory_out.instance[b, 0, slot], memory_out.onset[b, 0, slot] = 0, s
    xp, yp, g, kappa = path_at(points, s_table, gamma, count, closed, s)
    cg, sg = math.cos(g), math.sin(g)
    if par[PATH_TURNS] != 0.0:
        for i in range(data.body.shape[1]):
            ox, oy = data.body[b, i, 0], data.body[b, i, 1]
            data.offsets[b, i, 0], data.offsets[b, i, 1] = cg * ox - sg * oy, sg * ox + cg * oy
    # The cross-track error, positive to starboard of the path.
    e = -(cx - xp) * sg + (cy - yp) * cg
    if s + delta < end:
        chi = g - math.atan(e / delta)  # LOS
        bx, by = speed * math.cos(chi), speed * math.sin(chi)
    else:
        bx, by = _approach(data, b, cx, cy, slowest, speed)
    turn = 0.0
    if par[PATH_TURNS] != 0.0:
        turn = kappa * (bx * cg + by * sg) / max(1.0 - kappa * e, 0.5)
    return bx, by, turn


@kernel(_nrt=False)
def barycentre_prepare(data, b, world, memory_in, memory_out, out, slot):
    """The fleet-level maths of fleet ``b``: ``c``, ``v_b``, every ``v_f,i`` and the fleet factor."""
    pos = world.pos
    n = pos.shape[1]
    cx, cy = fleet_centre(pos, b)
    data.centre[b, 0], data.centre[b, 1] = cx, cy
    slowest = data.v_max[b, 0]
    for i in range(n):
        slowest = min(slowest, data.v_max[b, i])
    # The barycentre, eq. 8 with J_b^+ = [I ... I]^T: the same velocity for every vessel.
    turn = 0.0
    if data.path[b, PATH_COUNT] > 0.0:
        bx, by, turn = _follow_path(data, b, cx, cy, slowest, memory_in, memory_out, slot)
    else:
        bx, by = _approach(data, b, cx, cy, slowest, math.inf)
    data.centre_velocity[b, 0], data.centre_velocity[b, 1] = bx, by
    data.turn_rate[b] = turn
    # The shape, eq. 8 with J_f^+ = J_f: each slot error under its gain, less the fleet mean.
    code, parameter = int(data.gains[b, 2]), data.gains[b, 3]
    mx, my = 0.0, 0.0
    for i in range(n):
        ex = cx + data.offsets[b, i, 0] - pos[b, i, 0]
        ey = cy + data.offsets[b, i, 1] - pos[b, i, 1]
        lam = gain_value(code, parameter, math.sqrt(ex * ex + ey * ey), math.nan, data.v_max[b, i])
        data.shape_velocity[b, i, 0], data.shape_velocity[b, i, 1] = lam * ex, lam * ey
        mx += lam * ex
        my += lam * ey
    mx, my = mx / n, my / n
    factor = 1.0
    for i in range(n):
        fx, fy = data.shape_velocity[b, i, 0] - mx, data.shape_velocity[b, i, 1] - my
        data.shape_velocity[b, i, 0], data.shape_velocity[b, i, 1] = fx, fy
        if data.bounded[b] != 0.0:
            # Shape first in each vessel's budget; one barycentre factor for the fleet.
            vm = data.v_max[b, i]
            ux = bx - turn * data.offsets[b, i, 1]
            uy = by + turn * data.offsets[b, i, 0]
            share = bound_factor(fx, fy, ux, uy, vm) if fx * fx + fy * fy < vm * vm else 0.0
            factor = min(factor, share)
    data.fleet_factor[b] = factor
    if out.formation.shape[1] > 0:
        for i in range(n):
            out.formation[b, i, 0], out.formation[b, i, 1] = data.offsets[b, i, 0], data.offsets[b, i, 1]


@kernel(_nrt=False)
def barycentre_level(data, dense, slot, block):  # noqa: ARG001 - the interface's signature
    """Stack each vessel's shape row (zero Jacobian) and barycentre row (``J = I``)."""
    state = block.state
    index = block.index_rows
    projection = block.projection
    keep_records = block.record
    records = block.rec
    for k in range(block.w):
        fb, i = index[FLEET + k], index[VESSEL + k]
        vx, vy = data.shape_velocity[fb, i, 0], data.shape_velocity[fb, i, 1]
        gx, gy, s = stack_one(state, k, 0.0, 0.0, 0.0, 0.0, vx, vy, projection)
        if keep_records:
            record_level(k, index, records, dense, vx, vy, gx, gy, s)
        f, turn = data.fleet_factor[fb], data.turn_rate[fb]
        # The centre's motion, and the slot's own as the frame turns with it (omega R' delta_i).
        vx = data.centre_velocity[fb, 0] - turn * data.offsets[fb, i, 1]
        vy = data.centre_velocity[fb, 1] + turn * data.offsets[fb, i, 0]
        gx, gy, s = stack_one(state, k, 1.0, 0.0, 0.0, 1.0, f * vx, f * vy, projection)
        if keep_records:
            # (gx, gy) holds f already: the bound's own factor s is what the record scales
            # it by once a level was cut (f s would scale by f twice).
            record_level(k, index, records, dense + 1, vx, vy, gx, gy, s)
    return STACKED


@dataclass(frozen=True)
class BarycentreFormation(Task):
    """Move the fleet's centre to the target while its shape converges to the slots.

    Attributes:
        offsets: (N, 2) [m] slot offsets ``delta_f,d`` in the inertial frame (mean zero).
        target: (2,) [m] the target of the centre.
        v_max: (N,) [m/s] each vessel's maximum speed.
        gain_law: the barycentre's: constant ``lambda_c`` (NSB) or eq. 10 with ``r_c`` (ANSB).
        shape_law: the shape's: constant ``lambda_f`` (NSB) or eq. 16 with ``r_f`` (ANSB).
        bounded: whether the fleet factor shares the speed bound (the scenario's bound).
        path: the centre's path (None: it makes for ``target``).
        lookahead: ``Delta`` [m] of the path's LOS guidance; speed: ``U`` [m/s] along it.
        end_progress: [m] the arc length at which the path ends (laps included).
        body: (N, 2) [m] the slots in the formation's own frame, when the
            frame turns with the path (None: ``offsets`` hold still).
    """

    kind = "barycentre_formation"
    Data = BarycentreData
    level = barycentre_level
    prepare = barycentre_prepare
    coupled = True

    @dataclass(frozen=True)
    class Params:
        """``[guidance.barycentre_formation]``: none of its own.

        The gains are those of ``[guidance.target_reaching]`` (the barycentre)
        and ``[guidance.formation]`` (the shape).
        """

    offsets: FloatArray
    target: FloatArray
    v_max: FloatArray
    gain_law: GainLaw
    shape_law: GainLaw
    bounded: bool
    path: PathTable | None = None
    lookahead: float = 10.0
    speed: float = 1.0
    end_progress: float = 0.0
    body: FloatArray | None = None

    @classmethod
    def from_scenario(cls, scenario: Scenario, params: BarycentreFormation.Params) -> BarycentreFormation:
        """The scenario's slots and target, with the gains of its target reaching and formation."""
        spec = scenario.guidance
        target = spec.params.get("target_reaching") or TargetReaching.Params()
        shape = spec.params.get("formation") or CooperativeFormation.Params()
        path = scenario.path
        follow: dict = {}
        if path is not None:
            follow = {"path": path.table(), "lookahead": path.lookahead,
                      "end_progress": scenario.path_progress()[1],
                      "speed": float(scenario.v_max().min()) if path.speed is None else path.speed,
                      "body": scenario.formation_body() if scenario.formation_turns() else None}
        return cls(offsets=scenario.slot_offsets(), target=np.asarray(scenario.target, dtype=float),
                   v_max=scenario.v_max(),
                   gain_law=method_gain(spec.method, target.gain_per_s,
                                        SoftSaturationGain(target.regulation_radius_m)),
                   shape_law=method_gain(spec.method, shape.gain_per_s,
                                         SoftSaturationGain(shape.threshold_m)),
                   bounded=spec.bounded, **follow)

    @classmethod
    def pack(cls, tasks: Sequence[Task], n_vessels: int, limits: Limits) -> BarycentreData:
        """Each fleet's slots, target, limits and gain laws; the rest is written by ``prepare``."""
        nb = len(tasks)
        if any(not isinstance(task, BarycentreFormation) for task in tasks):
            b = next(b for b, task in enumerate(tasks) if not isinstance(task, BarycentreFormation))
            raise TypeError(f"fleet {b}: expected a BarycentreFormation, got {type(tasks[b]).__name__}")
        fleets = [task for task in tasks if isinstance(task, BarycentreFormation)]
        if len({task.path is None for task in fleets}) > 1:
            raise ValueError("every fleet of a batch follows a path, or none does (their memories differ)")
        m = max((len(task.path.s) for task in fleets if task.path is not None), default=0)
        z = np.zeros
        data = BarycentreData(offsets=z((nb, n_vessels, 2)), body=z((nb, n_vessels, 2)), target=z((nb, 2)),
                              v_max=z((nb, n_vessels)), gains=z((nb, 4)), bounded=z(nb), path=z((nb, N_PATH)),
                              path_points=z((nb, m, 2)), path_s=z((nb, m)), path_gamma=z((nb, m)),
                              centre=z((nb, 2)), centre_velocity=z((nb, 2)), turn_rate=z(nb),
                              fleet_factor=np.ones(nb), shape_velocity=z((nb, n_vessels, 2)))
        for b, task in enumerate(fleets):
            data.offsets[b], data.target[b], data.v_max[b] = task.offsets, task.target, task.v_max
            if task.path is not None:
                table, k = task.path, len(task.path.s)
                data.path_points[b, :k], data.path_s[b, :k], data.path_gamma[b, :k] = (table.points, table.s,
                                                                                       table.gamma)
                data.path[b] = (k, float(table.closed), task.end_progress, task.lookahead, task.speed,
                                float(task.body is not None))
                if task.body is not None:
                    data.body[b] = task.body
            data.gains[b] = (task.gain_law.code, task.gain_law.parameter, task.shape_law.code,
                             task.shape_law.parameter)
            data.bounded[b] = 1.0 if task.bounded else 0.0
        return data

    @property
    def n_instances(self) -> int:
        """Two rows per vessel: the shape, then the barycentre."""
        return 2

    def max_levels(self, limits: Limits) -> int:
        """Both act on every vessel."""
        return 2

    def n_slots(self, limits: Limits) -> int:
        """On a path, one: the progress along it [m] (kept in the fleet's first vessel's slot)."""
        return 0 if self.path is None else 1

    def labels(self) -> tuple[str, ...]:
        """The shape's level, then the barycentre's."""
        return ("formation_shape", "barycentre")
