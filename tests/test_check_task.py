"""``musv.testing.check_task``: every registered behaviour passes it, and a broken one fails it.

``AxisKeeping`` below is a behaviour of the test's own: keep each vessel on
the line ``x = x_line`` (``sigma = x``, ``sigma_d = x_line``, ``J = [1, 0]``).
Two parameters break it on purpose, each in one place, so that one compiled
planner serves every case: ``jacobian_sign = -1`` flips the row its
``task_function`` gives (the Jacobian check must catch it), ``kernel_gain = 2``
doubles the gain in its compiled ``level`` (the engine check must catch it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pytest

from musv.compiled import kernel
from musv.nsb.stack import AX, BLOCK, BX, FLEET, J00, J01, J10, J11, LAW, PARAMETER, PX, VM, VX, VY
from musv.tasks import TASK_TYPES
from musv.tasks.base import ROWS, Limits, Task, TaskFunction, task_velocity
from musv.tasks.gains import CONSTANT, ConstantGain, GainLaw, SoftSaturationGain, gain_value, method_gain
from musv.testing import TaskCheckError, TaskCheckReport, check_task


class AxisData(NamedTuple):
    line: np.ndarray  # (B,) [m]
    gains: np.ndarray  # (B, 2) gain law (code, parameter)
    kernel_gain: np.ndarray  # (B,) factor on the gain: 1 unless broken on purpose


@kernel
def axis_level(data, dense, slot, block):
    state, index, w = block.state, block.index_rows, block.w
    for k in range(w):
        fb = index[FLEET + k]
        state[LAW + k], state[PARAMETER + k] = data.gains[fb, 0], data.gains[fb, 1]
        state[AX + k], state[BX + k] = data.line[fb], data.kernel_gain[fb]
    for k in range(min(w, BLOCK)):
        vm, law = state[VM + k], int(state[LAW + k])
        e = state[AX + k] - state[PX + k]  # sigma_d - sigma
        lam = state[BX + k] * gain_value(law, state[PARAMETER + k], abs(e), math.nan, vm)
        vx, vy = task_velocity(1.0, 0.0, 0.0, 0.0, e, 0.0, lam, 0.0, law != CONSTANT, vm)
        state[J00 + k], state[J01 + k], state[J10 + k], state[J11 + k] = 1.0, 0.0, 0.0, 0.0
        state[VX + k], state[VY + k] = vx, vy
    return ROWS


@dataclass(frozen=True)
class AxisKeeping(Task):
    kind = "axis_keeping_check_task_test"
    Data = AxisData
    level = axis_level

    @dataclass(frozen=True)
    class Params:
        line_m: float = 10.0
        gain_per_s: float = 0.05
        radius_m: float = 5.0
        jacobian_sign: float = 1.0
        kernel_gain: float = 1.0

    line: float
    gain_law: GainLaw
    jacobian_sign: float = 1.0
    kernel_gain: float = 1.0

    @classmethod
    def from_scenario(cls, scenario, params):
        law = method_gain(scenario.guidance.method, params.gain_per_s, SoftSaturationGain(params.radius_m))
        return cls(line=params.line_m, gain_law=law, jacobian_sign=params.jacobian_sign,
                   kernel_gain=params.kernel_gain)

    @classmethod
    def pack(cls, tasks: Sequence[Task], n_vessels: int, limits: Limits) -> AxisData:
        return AxisData(line=np.array([t.line for t in tasks]),
                        gains=np.array([(t.gain_law.code, t.gain_law.parameter) for t in tasks], dtype=float),
                        kernel_gain=np.array([t.kernel_gain for t in tasks]))

    def task_function(self, positions, fleet) -> TaskFunction:
        n = len(positions)
        jac = np.zeros((n, 1, 1, 2))
        jac[..., 0] = self.jacobian_sign
        return TaskFunction(sigma=np.asarray(positions)[:, None, :1].copy(), jacobian=jac,
                            desired=np.full((n, 1, 1), self.line), active=np.ones((n, 1), dtype=bool))


OURS = {AxisKeeping.kind}


#: Fleet-level tasks, whose Jacobians couple the vessels: checked against the
#: fleet-level reference instead (tests/test_barycentre.py).
COUPLED = {kind for kind, task in TASK_TYPES.items() if task.coupled}


def test_a_fleet_level_task_is_refused_with_a_reason():
    assert "barycentre_formation" in COUPLED
    with pytest.raises(TaskCheckError, match="fleet-level task"):
        check_task("barycentre_formation")


@pytest.mark.parametrize("kind", sorted(set(TASK_TYPES) - OURS - COUPLED))
def test_every_registered_behaviour_passes(kind):
    """Every behaviour registered when this module is collected but its own (checked below)
    and the fleet-level ones: the package's (lane keeping, of tests/test_new_behaviour.py,
    is checked there)."""
    report = check_task(TASK_TYPES[kind])
    assert isinstance(report, TaskCheckReport) and report.kind == kind
    assert report.jacobian_entries > 0 and report.velocity_entries > 0
    assert report.jacobian_error <= 1e-6 and report.velocity_error <= 1e-12


def test_the_package_behaviours_are_checked_where_they_act():
    # Enough of the interesting cases come up: avoidance acting, and under both methods.
    report = check_task("collision_avoidance", fleets=12)
    assert report.active_entries > 50
    assert report.jacobian_skipped < 0.05 * report.jacobian_entries


def test_the_test_behaviour_passes_as_written():
    report = check_task(AxisKeeping, fleets=4)
    assert report.jacobian_error < 1e-8  # sigma = x: the differences are exact but for rounding
    assert report.velocity_error <= 1e-12


def test_a_jacobian_with_the_wrong_sign_fails():
    with pytest.raises(TaskCheckError, match=r"axis_keeping_check_task_test.*Jacobian of instance "
                                             r"'axis_keeping_check_task_test'.*finite differences"):
        check_task(AxisKeeping, AxisKeeping.Params(jacobian_sign=-1.0), fleets=2)


def test_a_kernel_that_disagrees_with_its_task_function_fails():
    with pytest.raises(TaskCheckError, match=r"engine's task velocity of instance "
                                             r"'axis_keeping_check_task_test' on vessel \d+ .*"
                                             r"differs from eq. 8"):
        check_task(AxisKeeping, AxisKeeping.Params(kernel_gain=2.0), fleets=2)


def test_params_may_be_drawn_per_fleet():
    drawn = []

    def draw(rng):
        drawn.append(AxisKeeping.Params(line_m=float(rng.uniform(-50, 50))))
        return drawn[-1]

    check_task(AxisKeeping, draw, fleets=3)
    assert len(drawn) == 3 and len({p.line_m for p in drawn}) == 3


def test_what_cannot_be_checked_is_refused(monkeypatch):
    class NoFunction(AxisKeeping):
        """Not registered (no kind of its own): check_task refuses it as such."""

    with pytest.raises(TaskCheckError, match="not a registered behaviour"):
        check_task(NoFunction)
    with pytest.raises(TaskCheckError, match="no behaviour of kind 'no_such_kind'"):
        check_task("no_such_kind")
    # A behaviour that gives no task function (the interface's default).
    monkeypatch.setattr(AxisKeeping, "task_function", Task.task_function)
    with pytest.raises(NotImplementedError, match="gives no task_function"):
        AxisKeeping(line=0.0, gain_law=ConstantGain(0.1)).task_function(np.zeros((2, 2)), None)
    with pytest.raises(TaskCheckError, match=r"axis_keeping_check_task_test.*gives no task_function"):
        check_task(AxisKeeping, fleets=1)


def test_a_task_function_of_the_wrong_shape_is_refused(monkeypatch):
    def flat(self, positions, fleet):
        n = len(positions)
        return TaskFunction(sigma=np.asarray(positions)[:, :1], jacobian=np.zeros((n, 1, 2)),
                            desired=np.zeros((n, 1)), active=np.ones(n, dtype=bool))

    monkeypatch.setattr(AxisKeeping, "task_function", flat)
    with pytest.raises(TaskCheckError, match=r"task_function's sigma is shaped \(\d+, 1\), expected"):
        check_task(AxisKeeping, fleets=1)
