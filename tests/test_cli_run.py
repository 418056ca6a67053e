"""`musv run` writes a readable run folder; `musv validate` checks without running."""

from __future__ import annotations

import json

from musv.cli import main
from musv.log import SimLog


def test_run_writes_log_metrics_and_figures(tmp_path, paper_dir, capsys):
    out = tmp_path / "run"
    assert main(["run", str(paper_dir / "condition2.toml"), "--method", "ansb",
                 "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["method"] == "ansb" and metrics["completed"]
    assert metrics["max_expected_speed_mps"] <= 1.5 + 1e-9
    for name in ("log.csv", "log.npz", "paths.png", "speed-usv1.png"):
        assert (out / name).stat().st_size > 0
    log = SimLog.load(out)
    assert log.positions.shape == (log.n_steps, 5, 2)
    assert "sailing time" in capsys.readouterr().out


def test_validate(paper_dir, capsys):
    assert main(["validate", str(paper_dir / "condition1.toml")]) == 0
    assert "5 vessels, 1 obstacle, " in capsys.readouterr().out


def test_validate_checks_every_file_and_says_which_failed(paper_dir, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[mission]\ntarget_m = [1]\n", encoding="utf-8")
    files = [str(paper_dir / "condition1.toml"), str(bad), str(paper_dir / "condition2.toml")]
    assert main(["validate", *files]) == 2
    captured = capsys.readouterr()
    assert captured.out.count(": ok: ") == 2
    assert f"{bad}: mission.target_m" in captured.err and "Traceback" not in captured.err


def test_run_refuses_an_out_that_is_a_file_before_it_runs(paper_dir, tmp_path, capsys):
    taken = tmp_path / "results.txt"
    taken.write_text("not a folder", encoding="utf-8")
    assert main(["run", str(paper_dir / "condition1.toml"), "--out", str(taken), "--no-animation"]) == 2
    err = capsys.readouterr().err
    assert "is a file, not a folder" in err and "Traceback" not in err
    assert taken.read_text(encoding="utf-8") == "not a folder"


def test_a_run_that_reaches_its_time_limit_exits_3_and_says_so(paper_dir, tmp_path, capsys):
    text = (paper_dir / "condition2.toml").read_text(encoding="utf-8")
    short = tmp_path / "short.toml"
    assert "max_time_s = 20000.0" in text
    short.write_text(text.replace("max_time_s = 20000.0", "max_time_s = 30.0", 1), encoding="utf-8")
    assert main(["run", str(short), "--out", str(tmp_path / "run"), "--no-animation"]) == 3
    captured = capsys.readouterr()
    assert "time limit (30 s) before every vessel arrived" in captured.err
    assert "sailing time          n/a (not every vessel arrived)" in captured.out
    assert (tmp_path / "run" / "metrics.json").is_file()
