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
    assert "5 vessels" in capsys.readouterr().out
