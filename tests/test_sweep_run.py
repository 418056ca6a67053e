"""Sweeps run on a local Dask cluster: one row per run, reproducible, streamed and resumable."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from test_sweep_spec import TOY_BASE, TOY_SWEEP, write_toy

import musv.studies.sweep.run as sweep_run
from musv.cli import main
from musv.studies.sweep.design import plan_runs
from musv.studies.sweep.run import run_sweep
from musv.studies.sweep.spec import SweepError, load_sweep
from musv.studies.sweep.table import columns

#: Per-run compute time: differs from run to run, so never compared.
UNCOMPARED = ("wall_time_s",)


def read_table(out: Path) -> list[dict[str, str]]:
    """``runs.csv`` sorted by run id, without the wall-clock column."""
    with open(out / "runs.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    rows = [{k: v for k, v in r.items() if k not in UNCOMPARED} for r in rows]
    return sorted(rows, key=lambda r: int(r["run_id"]))


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, list[dict[str, str]]]:
    """The toy sweep run once through the CLI on the default LocalCluster (2 workers)."""
    folder = tmp_path_factory.mktemp("reference")
    sweep = write_toy(folder)
    out = folder / "out"
    assert main(["sweep", str(sweep), "--out", str(out)]) == 0
    return out, read_table(out)


def test_local_sweep_writes_one_row_per_run_with_parameters_and_metrics(reference):
    out, rows = reference
    spec = load_sweep(out.parent / "toy-sweep.toml")
    assert [int(r["run_id"]) for r in rows] == list(range(8))
    with open(out / "runs.csv", newline="") as fh:
        assert next(csv.reader(fh)) == columns(spec)
    for r in rows:
        assert r["method"] == "ansb" and r["error"] == ""
        assert float(r["r_c_m"]) in (20.0, 40.0) and 5.0 <= float(r["r_f_m"]) <= 15.0
        assert float(r["max_expected_speed_mps"]) <= 1.5 + 1e-9
        assert r["success"] == str(r["failure"] == "")
    assert any(r["success"] == "True" for r in rows)
    # The file itself is left sorted by run id once the sweep ends.
    assert [int(r["run_id"]) for r in csv.DictReader(open(out / "runs.csv"))] == list(range(8))
    manifest = json.loads((out / "sweep.json").read_text())
    assert manifest["runs"] == 8 and manifest["fingerprint"] == spec.fingerprint()
    summary = (out / "summary.md").read_text()
    assert "## r_c_m" in summary and "| 20 | 4 |" in summary and "## start_shift_max_m" in summary
    for name in ("r_c_m", "vessel_safe_distance_m", "r_f_m", "start_shift_max_m", "obstacle_shift_max_m"):
        assert (out / "plots" / f"{name}.png").stat().st_size > 0


def test_same_table_in_this_process_and_again(reference, tmp_path):
    _, rows = reference
    spec = load_sweep(write_toy(tmp_path))
    run_sweep(spec, tmp_path / "serial", workers=0, plots=False, report=lambda line: None)
    assert read_table(tmp_path / "serial") == rows
    run_sweep(spec, tmp_path / "batched", workers=2, batch=3, plots=False, report=lambda line: None)
    assert read_table(tmp_path / "batched") == rows


def test_limit_then_rerun_completes_only_the_missing_runs(reference, tmp_path, capsys):
    _, rows = reference
    sweep = write_toy(tmp_path)
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "--out", str(out), "--limit", "3", "--no-plots",
                 "--workers", "0"]) == 0
    assert "5 run(s) left" in capsys.readouterr().out
    assert [r["run_id"] for r in read_table(out)] == ["0", "1", "2"]
    first = (out / "runs.csv").read_text().splitlines()[1:4]
    assert main(["sweep", str(sweep), "--out", str(out), "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert "3 already in" in text and "running 5" in text and "[8/8] runs done" in text
    assert (out / "runs.csv").read_text().splitlines()[1:4] == first  # not rerun: same wall times
    assert read_table(out) == rows
    assert main(["sweep", str(sweep), "--out", str(out), "--no-plots"]) == 0
    assert "running 0" in capsys.readouterr().out


def test_interrupted_sweep_keeps_finished_rows_and_resumes(reference, tmp_path, monkeypatch):
    _, rows = reference
    spec = load_sweep(write_toy(tmp_path))
    out = tmp_path / "out"
    real = sweep_run.execute_runs
    calls = []

    def interrupt_on_the_fourth(spec, batch, **options):  # a sweep of 8 runs in this process: batches of one
        calls.append([settings.run_id for settings in batch])
        if len(calls) == 4:
            raise KeyboardInterrupt
        return real(spec, batch, **options)

    monkeypatch.setattr(sweep_run, "execute_runs", interrupt_on_the_fourth)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, workers=0, report=lambda line: None)
    assert calls == [[0], [1], [2], [3]]
    assert [r["run_id"] for r in read_table(out)] == ["0", "1", "2"]
    monkeypatch.setattr(sweep_run, "execute_runs", real)
    # A row half written when the process died is dropped and its run done again.
    with open(out / "runs.csv", "a") as fh:
        fh.write("3,1,1,ansb,20.0,5")
    outcome = run_sweep(spec, out, workers=0, plots=False, report=lambda line: None)
    assert outcome.ran == 5 and outcome.complete
    assert read_table(out) == rows


def test_prewritten_partial_table_is_completed(reference, tmp_path):
    out_ref, rows = reference
    spec = load_sweep(write_toy(tmp_path))
    out = tmp_path / "out"
    out.mkdir()
    (out / "sweep.json").write_text((out_ref / "sweep.json").read_text())
    lines = (out_ref / "runs.csv").read_text().splitlines(keepends=True)
    (out / "runs.csv").write_text("".join([lines[0], lines[7], lines[2], lines[5]]))  # runs 6, 1, 4
    done = []
    outcome = run_sweep(spec, out, workers=0, plots=False, report=done.append)
    assert outcome.ran == 5 and "3 already in" in done[0]
    assert read_table(out) == rows


def test_folder_of_another_sweep_is_refused_until_restart(reference, tmp_path, capsys):
    out_ref, rows = reference
    sweep = write_toy(tmp_path, TOY_SWEEP.replace("seed = 7", "seed = 8"))
    out = tmp_path / "out"
    out.mkdir()
    for name in ("runs.csv", "sweep.json"):
        (out / name).write_text((out_ref / name).read_text())
    assert main(["sweep", str(sweep), "--out", str(out), "--workers", "0"]) == 2
    assert "written by another sweep" in capsys.readouterr().err
    assert main(["sweep", str(sweep), "--out", str(out), "--workers", "0", "--restart",
                 "--no-plots"]) == 0
    new = read_table(out)
    assert len(new) == 8 and new != rows  # other seed, other draws


def test_report_only_dry_run_and_replay(reference, capsys):
    out, rows = reference
    sweep = out.parent / "toy-sweep.toml"
    (out / "summary.md").unlink()
    assert main(["sweep", str(sweep), "--out", str(out), "--report-only", "--no-plots"]) == 0
    assert (out / "summary.md").exists()
    assert main(["sweep", str(sweep), "--dry-run"]) == 0
    assert "8 runs = 4 grid point(s) x 2 sample(s)" in capsys.readouterr().out
    assert main(["sweep", str(sweep), "--out", str(out), "--replay", "5"]) == 0
    metrics = json.loads((out / "replay-5" / "metrics.json").read_text())
    # The replay simulates; the table's kinematic rows come from the compiled
    # runner (execute_runs): the same run, to round-off.
    assert metrics["steps"] == int(rows[5]["steps"])
    assert metrics["min_inter_vessel_distance_m"] == pytest.approx(
        float(rows[5]["min_inter_vessel_distance_m"]), abs=1e-9)
    assert (out / "replay-5" / "paths.png").stat().st_size > 0


def test_report_only_without_a_table_is_an_error(tmp_path):
    spec = load_sweep(write_toy(tmp_path))
    with pytest.raises(SweepError, match="run the sweep first"):
        sweep_run.report_only(spec, tmp_path / "nothing")


@pytest.mark.filterwarnings("ignore:.*acts under ANSB only")
@pytest.mark.parametrize("model", ["kinematic", "nomoto"])
def test_runs_are_stepped_together_with_the_simulator_s_metrics(tmp_path, model):
    # execute_runs steps the runs in compiled batches (grouped by what a batch must
    # share: here the method); each row is the one execute_run, which simulates,
    # gives: the same loop, so the same outcome, steps and counts, and the metrics
    # (summed in the loop, or computed from the log) to round-off.
    sweep = TOY_SWEEP.replace("[grid]\n", "[grid]\nmethod = [\"ansb\", \"nsb\"]\n")
    base = TOY_BASE if model == "kinematic" else TOY_BASE.replace(
        "[simulation]\ndt_s = 1.0\n", "[simulation]\nmodel = \"nomoto\"\ndt_s = 0.1\n")
    assert model == "kinematic" or "nomoto" in base
    path = write_toy(tmp_path, sweep)
    (tmp_path / "toy.toml").write_text(base, encoding="utf-8")
    spec = load_sweep(path)
    plans = plan_runs(spec)
    assert sweep_run.stepped_together(spec, plans)
    together = [r.row for r in sweep_run.execute_runs(spec, plans)]
    alone = [sweep_run.execute_run(spec, settings).row for settings in plans]
    assert [r["run_id"] for r in together] == [s.run_id for s in plans]
    assert {r["method"] for r in together} == {"ansb", "nsb"}
    exact = ("success", "failure", "completed", "steps", "speed_bound_violations", "sailing_time_s",
             "error", "method", "r_c_m", "r_f_m")
    for a, b in zip(together, alone, strict=True):
        for column in exact:
            assert a[column] == b[column], column
        for column in ("max_expected_speed_mps", "formation_rms_error_m", "final_formation_error_m",
                       "min_inter_vessel_distance_m", "min_inter_vessel_time_s", "min_obstacle_clearance_m"):
            assert a[column] == pytest.approx(b[column], abs=1e-9), column


def test_runs_the_compiled_runner_cannot_step_are_simulated(tmp_path):
    # A mission of two legs: a batch holds one stack, and each leg is a stack of its own.
    legs = TOY_BASE.replace("target_m = [80.0, 0.0]\n", "target_m = [80.0, 0.0]\n\n[[mission.leg]]\n"
                            "waypoint_m = [40.0, -20.0]\narrival_radius_m = 8.0\n")
    (tmp_path / "toy.toml").write_text(legs, encoding="utf-8")
    one_each = TOY_SWEEP.replace("samples = 2", "samples = 1")
    (tmp_path / "toy-sweep.toml").write_text(one_each, encoding="utf-8")
    spec = load_sweep(tmp_path / "toy-sweep.toml")
    plans = plan_runs(spec)[:2]
    assert not sweep_run.stepped_together(spec, plans)
    rows = [r.row for r in sweep_run.execute_runs(spec, plans)]
    assert rows == [{**sweep_run.execute_run(spec, s).row, "wall_time_s": r["wall_time_s"]}
                    for s, r in zip(plans, rows, strict=True)]
