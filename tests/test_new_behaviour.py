"""A behaviour added from outside the package sails a scenario: one class, no engine change.

``LaneKeeping`` below is a behaviour a user might write: keep each vessel on the
line ``y = y_lane`` (a rank-1 task, ``sigma = y``, ``sigma_d = y_lane``,
``J = [0, 1]``), with a constant gain under NSB and eq. 10's soft saturation
under ANSB. It is defined here, in the test, through the interface of
``musv.tasks.base`` alone; the scenario file names it in ``guidance.priority``
and sets its ``[guidance.lane_keeping]`` table, and the fleet sails with it.
Its ``task_function`` lets ``musv.testing.check_task`` check it.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from musv.compiled import kernel
from musv.nsb.stack import AX, BLOCK, FLEET, J00, J01, J10, J11, LAW, PARAMETER, PY, VM, VX, VY
from musv.scenario.load import parse_scenario
from musv.simulate import simulate
from musv.tasks.base import ROWS, Limits, Task, TaskFunction, task_velocity
from musv.tasks.gains import CONSTANT, GainLaw, SoftSaturationGain, gain_value, method_gain
from musv.testing import check_task


class LaneData(NamedTuple):
    lane: np.ndarray  # (B,) [m]
    gains: np.ndarray  # (B, 2) gain law (code, parameter)


@kernel
def lane_level(data, dense, slot, block):
    state, index, w = block.state, block.index_rows, block.w
    for k in range(w):
        fb = index[FLEET + k]
        state[LAW + k], state[PARAMETER + k] = data.gains[fb, 0], data.gains[fb, 1]
        state[AX + k] = data.lane[fb]
    for k in range(min(w, BLOCK)):
        vm, law = state[VM + k], int(state[LAW + k])
        e = state[AX + k] - state[PY + k]  # sigma_d - sigma
        lam = gain_value(law, state[PARAMETER + k], abs(e), math.nan, vm)
        vx, vy = task_velocity(0.0, 1.0, 0.0, 0.0, e, 0.0, lam, 0.0, law != CONSTANT, vm)
        state[J00 + k], state[J01 + k], state[J10 + k], state[J11 + k] = 0.0, 1.0, 0.0, 0.0
        state[VX + k], state[VY + k] = vx, vy
    return ROWS


@dataclass(frozen=True)
class LaneKeeping(Task):
    kind = "lane_keeping"
    Data = LaneData
    level = lane_level

    @dataclass(frozen=True)
    class Params:
        lane_m: float = 0.0
        gain_per_s: float = 0.05
        radius_m: float = 5.0

    lane: float
    gain_law: GainLaw

    @classmethod
    def from_scenario(cls, scenario, params):
        return cls(lane=params.lane_m, gain_law=method_gain(scenario.guidance.method, params.gain_per_s,
                                                             SoftSaturationGain(params.radius_m)))

    @classmethod
    def pack(cls, tasks: Sequence[Task], n_vessels: int, limits: Limits) -> LaneData:
        return LaneData(lane=np.array([t.lane for t in tasks]),
                        gains=np.array([(t.gain_law.code, t.gain_law.parameter) for t in tasks], dtype=float))

    def task_function(self, positions, fleet) -> TaskFunction:
        # sigma = y, sigma_d = y_lane, J = [0, 1], for every vessel (one instance).
        n = len(positions)
        jac = np.zeros((n, 1, 1, 2))
        jac[..., 1] = 1.0
        return TaskFunction(sigma=np.asarray(positions)[:, None, 1:].copy(), jacobian=jac,
                            desired=np.full((n, 1, 1), self.lane), active=np.ones((n, 1), dtype=bool))


SCENARIO = {
    "scenario": {"name": "lane"},
    "vessel": [{"name": f"USV{i + 1}", "position_m": [0.0, y]} for i, y in enumerate((-30.0, -10.0, 15.0))],
    "mission": {"target_m": [600.0, 0.0]},
    "guidance": {"method": "ansb", "priority": ["collision_avoidance", "lane_keeping", "target_reaching"],
                 "lane_keeping": {"lane_m": 40.0, "radius_m": 5.0}},
    "simulation": {"dt_s": 1.0, "max_time_s": 200.0},
}


def test_a_behaviour_defined_outside_the_package_steers_the_fleet():
    scenario = parse_scenario(SCENARIO, source="lane.toml")
    log = simulate(scenario)
    y = log.positions[:, :, 1]
    # Every vessel reaches the lane and keeps it, under the target reaching below it.
    assert np.all(np.abs(y[-1] - 40.0) < 0.5), y[-1]
    assert np.all(log.positions[-1, :, 0] > log.positions[0, :, 0] + 100.0)  # and sails on
    # Its level is in the log, acting on every vessel; the ANSB speed bound holds.
    col = log.labels.index("lane_keeping")
    assert log.active[:, :, col].all()
    assert np.all(np.linalg.norm(log.velocity, axis=-1) <= log.v_max + 1e-9)


def test_it_passes_check_task():
    # Its Jacobian against finite differences, and the engine's eq. 8 (alone and with the
    # package's behaviours, NSB and ANSB) against the one computed from its task function.
    def params(rng):
        return LaneKeeping.Params(lane_m=float(rng.uniform(-50.0, 50.0)),
                                  gain_per_s=float(rng.uniform(0.01, 0.2)),
                                  radius_m=float(rng.uniform(1.0, 20.0)))

    report = check_task(LaneKeeping, params)
    assert report.jacobian_error < 1e-8 and report.velocity_error <= 1e-12


def test_without_it_the_fleet_does_not_go_to_the_lane():
    guidance = {"method": "ansb", "priority": ["collision_avoidance", "target_reaching"]}
    data = {**SCENARIO, "guidance": guidance}
    log = simulate(parse_scenario(data, source="lane.toml"))
    assert np.all(np.abs(log.positions[-1, :, 1] - 40.0) > 5.0)


def test_a_later_process_without_it_still_loads_the_engine():
    # Numba reads every signature of a compiled function's disk cache back at
    # once: had the lane-keeping runs above been cached, a process that cannot
    # import this file (musv run, a Dask worker) would fail to load the engine.
    parse_scenario(SCENARIO, source="lane.toml")  # the behaviour in use in this process
    code = ("from musv.scenario import load_scenario; from musv.guidance import Guidance; "
            "from musv.fleet import FleetState; s = load_scenario('scenarios/paper/condition1.toml'); "
            "g = Guidance.from_scenario(s); f = FleetState.at_rest(s.initial_positions()); "
            "print(g.step(f, g.initial_memory(f))[0].speed.max())")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # tests/ is not importable there
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    done = subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    assert float(done.stdout) > 0.0
