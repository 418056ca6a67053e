"""Metrics against hand-computed values, and an interrupted run keeps its partial record."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from helpers import make_scenario

from musv.cli import main
from musv.metrics import compute_metrics, segment_min_distance
from musv.simulate import simulate


def test_closest_approach_between_samples_is_found():
    # Two points pass each other: 4 m apart at both ends of the step, 0 m halfway.
    d, tau = segment_min_distance(np.array([[-2.0, 0.0]]), np.array([[2.0, 0.0]]))
    assert np.isclose(d[0], 0.0) and np.isclose(tau[0], 0.5)
    d, tau = segment_min_distance(np.array([[3.0, 4.0]]), np.array([[3.0, 4.0]]))
    assert np.isclose(d[0], 5.0) and tau[0] == 0.0


def test_metrics_of_a_straight_kinematic_run():
    # One vessel, NSB constant gain along x: path length = distance sailed.
    s = make_scenario([[0.0, 0.0]], target=(100, 0), method="nsb", size=1e-9)
    log = simulate(s)
    m = compute_metrics(log)
    assert m.completed
    assert np.isclose(m.path_length_m[0], np.linalg.norm(log.positions[-1] - log.positions[0]))
    assert m.sailing_time_s == log.time[-1]
    assert m.formation_iae_m_s == pytest.approx(0.0, abs=1e-9)
    assert m.peak_heading_rate_dps[0] == pytest.approx(0.0, abs=1e-9)
    assert m.saturated_time_s == 0.0
    assert m.rudder_effort_deg2_s == []


def test_saturated_time_counts_steps_above_vmax_before_the_bound():
    # ANSB with two perpendicular demands: target ahead, formation slot abeam.
    s = make_scenario([[0.0, 0.0], [0.0, 1.0]], target=(400, 0), size=40.0, safe=0.5)
    log = simulate(replace(s, simulation=replace(s.simulation, max_time=30.0)))
    m = compute_metrics(log)
    unbounded = np.linalg.norm(log.unbounded_velocity, axis=-1)
    assert m.saturated_time_s == np.any(unbounded > 1.5 + 1e-9, axis=1).sum() * log.dt
    assert m.saturated_time_s > 0
    assert m.max_expected_speed_mps <= 1.5 + 1e-9


def test_interrupted_run_keeps_a_readable_partial_record(tmp_path, paper_dir, monkeypatch):
    # simulate() calls progress after each chunk of steps (the first of 64): Ctrl-C
    # there, as it would come, after the third.
    reached = []
    real = simulate

    def interrupt_after_three(scenario, *, progress=None):
        def progress_then_stop(t, t_max):
            reached.append(t)
            if len(reached) == 3:
                raise KeyboardInterrupt  # what Ctrl-C raises in the loop
        return real(scenario, progress=progress_then_stop)

    monkeypatch.setattr("musv.simulate.simulate", interrupt_after_three)
    out = tmp_path / "partial"
    assert main(["run", str(paper_dir / "condition2.toml"), "--out", str(out)]) == 130
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["interrupted"] and not metrics["completed"]
    steps = round(reached[-1] / 1.0)  # condition 2 steps at dt = 1 s: every step done is kept
    assert steps >= 3 * 64 and metrics["steps"] == steps
    rows = (out / "log.csv").read_text().splitlines()
    assert len(rows) == 1 + steps * 5  # header + the steps x 5 vessels


def test_a_log_with_two_samples_at_one_instant_has_its_transit_metrics():
    """A live session's log may repeat a timestamp: the course over ground must not divide by zero."""
    s = make_scenario([(0.0, -5.0), (0.0, 5.0), (-5.0, 0.0)], target=(300.0, 0.0))
    log = simulate(s)
    time = log.time.copy()
    time[10::10] = time[9:-1:10]  # every tenth sample at its predecessor's instant
    m, repeated = compute_metrics(log), compute_metrics(replace(log, time=time))
    assert np.isfinite(repeated.formation_transit_rms_m)
    assert repeated.formation_transit_across_rms_m == pytest.approx(m.formation_transit_across_rms_m,
                                                                    abs=0.05)


def test_sigterm_keeps_a_readable_partial_record_as_ctrl_c_does(tmp_path, paper_dir, monkeypatch):
    """SIGTERM (``timeout``, a batch scheduler) during the run: the same partial folder, status 143."""
    import os
    import signal

    reached = []
    real = simulate
    before = signal.getsignal(signal.SIGTERM)

    def terminate_after_three(scenario, *, progress=None):
        def progress_then_term(t, t_max):
            reached.append(t)
            if len(reached) == 3:
                os.kill(os.getpid(), signal.SIGTERM)  # delivered to this, the main, thread
        return real(scenario, progress=progress_then_term)

    monkeypatch.setattr("musv.simulate.simulate", terminate_after_three)
    out = tmp_path / "partial"
    assert main(["run", str(paper_dir / "condition2.toml"), "--out", str(out), "--no-animation"]) == 143
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["interrupted"] and not metrics["completed"]
    assert metrics["steps"] >= 3 * 64
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is put back
