"""The safety filter's comparison methods (``musv.safety.baselines``, ``musv.sim.baseline``).

* The CBF-QP program's solution keeps every barrier row and speed bound and
  is the least change: no feasible velocity drawn at random is nearer the
  plans (Hypothesis, small fleets with obstacles and a ship).
* In the closed loop (kinematic model), on the random scenarios of
  ``tests/test_safety_in_engine.py``: under CBF-QP no two vessels come closer
  than the separation and no vessel enters a circle while every program is
  feasible (the discrete-time argument of docs/safety.md); under pyrvo's
  ORCA the runs arrive and the closest approaches print with ``-s``.
* ``musv run --safety-filter`` and the scenario key; what the methods refuse.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_safety_in_engine import TOLERANCE, _closest, _random_scenario

from musv.exceptions import ScenarioError
from musv.metrics import compute_metrics
from musv.safety import Status
from musv.scenario.load import load_scenario, parse_scenario
from musv.simulate import simulate

pytest.importorskip("clarabel")
pytest.importorskip("pyrvo")

from musv.safety.baselines import BaselineParameters, CbfQpFilter  # noqa: E402
from musv.sim.baseline import BaselineError  # noqa: E402


@st.composite
def programs(draw):  # noqa: ANN201
    n = draw(st.integers(1, 5))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    positions = rng.uniform(-20.0, 20.0, (n, 2))
    desired = rng.uniform(-1.5, 1.5, (n, 2))
    fixed = np.column_stack([rng.uniform(-30.0, 30.0, (2, 2)), rng.uniform(1.0, 4.0, 2)])
    ship = np.array([[*rng.uniform(-30.0, 30.0, 2), 8.0, *rng.uniform(-2.0, 2.0, 2)]])
    return positions, desired, fixed, ship


@settings(max_examples=40, deadline=None)
@given(programs())
def test_the_barrier_program_keeps_its_rows_and_is_the_least_change(case) -> None:  # noqa: ANN001
    positions, desired, fixed, ship = case
    n = len(positions)
    v_max = np.full(n, 1.5)
    filt = CbfQpFilter(BaselineParameters(separation=5.0, dt=1.0, barrier_gain=0.5), v_max, fixed)
    u, status = filt(positions, np.zeros((n, 2)), desired, ship)
    a, b = filt.rows(positions, ship)
    if (status == Status.INFEASIBLE_SAFEST).any():
        return  # some pair or circle already inside: no claim of least change
    assert np.all(a @ u.reshape(-1) <= b + 1e-6 * (1.0 + np.abs(b)))
    assert np.all(np.linalg.norm(u, axis=1) <= 1.5 * (1.0 + 1e-7))
    cost = np.sum((u - desired) ** 2)
    rng = np.random.default_rng(0)
    angles, radii = rng.uniform(0, 2 * np.pi, (4000, n)), 1.5 * np.sqrt(rng.uniform(0, 1, (4000, n)))
    samples = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=-1)  # (K, n, 2)
    feasible = np.all(samples.reshape(len(samples), -1) @ a.T <= b, axis=1)
    if feasible.any():
        others = np.sum((samples[feasible] - desired) ** 2, axis=(1, 2))
        assert cost <= others.min() + 1e-6


def _with(scenario, kind: str):  # noqa: ANN001, ANN202
    return scenario.with_safety_filter(kind)


def test_the_barrier_certificate_keeps_the_separation_in_the_closed_loop() -> None:
    worst_pair = worst_obstacle = math.inf
    for seed in range(8):
        scenario = _with(_random_scenario(seed), "cbf-qp")
        separation = scenario.guidance.safety_filter.separation
        log = simulate(scenario)
        status = log.filter_status
        assert status is not None
        bad = np.flatnonzero((status == Status.INFEASIBLE_SAFEST).any(axis=1))
        end = int(bad[0]) if bad.size else len(log.time) - 1
        pair, obstacle = _closest(log, end)
        # The interior-point solution keeps its rows to about 1e-8 of their scale.
        assert pair >= separation - TOLERANCE - 1e-6, (seed, pair, end)
        assert obstacle >= -TOLERANCE - 1e-6, (seed, obstacle, end)
        worst_pair, worst_obstacle = min(worst_pair, pair), min(worst_obstacle, obstacle)
    print(f"\nCBF-QP, 8 random scenarios: closest pair {worst_pair:.6f} m, deepest {worst_obstacle:.2e} m")


def test_orca_through_pyrvo_sails_the_random_scenarios() -> None:
    closest = math.inf
    for seed in range(8):
        log = simulate(_with(_random_scenario(seed), "pyrvo"))
        assert log.meta["safety_filter"]["method"] == "pyrvo"
        m = compute_metrics(log)
        closest = min(closest, m.min_inter_vessel_distance_m)
        assert not np.isnan(log.positions).any()
    print(f"\npyrvo ORCA, 8 random scenarios: closest pair {closest:.3f} m")


def test_the_comparison_methods_run_from_the_scenario_and_the_command_line(tmp_path, capsys) -> None:  # noqa: ANN001
    from musv.cli import main

    text = (tmp_path / "s.toml")
    text.write_text(
        '[scenario]\nname = "two"\n[mission]\ntarget_m = [60.0, 0.0]\n'
        '[guidance.safety_filter]\nenabled = true\nmethod = "cbf-qp"\nbarrier_gain_per_s = 0.4\n'
        '[[vessel]]\nposition_m = [0.0, -6.0]\n[[vessel]]\nposition_m = [0.0, 6.0]\n')
    s = load_scenario(text)
    assert (s.guidance.safety_filter.kind, s.guidance.safety_filter.barrier_gain) == ("cbf-qp", 0.4)
    assert main(["run", str(text), "--out", str(tmp_path / "run"), "--no-animation", "-q"]) == 0
    assert main(["run", str(text), "--safety-filter", "pyrvo", "--out", str(tmp_path / "orca"),
                 "--no-animation", "-q"]) == 0
    assert (tmp_path / "orca" / "metrics.json").exists()
    assert "ORCA through pyrvo (comparison)" in (tmp_path / "orca" / "report.html").read_text()
    bad = {
        '{ method = "rvo" }': "safety_filter.method",
        '{ method = "pyrvo", barrier_gain_per_s = 1.0 }': 'is read only with method = "cbf-qp"',
    }
    for table, message in bad.items():
        with pytest.raises(ScenarioError, match=message):
            parse_scenario(__import__("tomllib").loads(
                f'mission = {{ target_m = [60.0, 0.0] }}\nvessel = [{{ position_m = [0.0, 0.0] }}]\n'
                f'guidance = {{ safety_filter = {table} }}'))
    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    nominal = load_scenario(root / "scenarios/paper/nominal/ansb-2m.toml").with_safety_filter("cbf-qp")
    with pytest.raises(BaselineError, match="kinematic model only"):
        simulate(nominal)
