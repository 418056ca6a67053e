"""A run's outputs say where they came from: the musv revision, the date and the scenario's digest."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

from musv.cli import main

EXAMPLE = Path(__file__).resolve().parents[1] / "scenarios" / "examples" / "ellipse-loop.toml"


def test_metrics_and_report_carry_the_provenance(tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(EXAMPLE), "--out", str(out), "--no-animation"]) == 0
    record = json.loads((out / "metrics.json").read_text())
    p = record["provenance"]
    assert p["musv_version"] and p["musv_revision"]
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", p["made_utc"])
    assert p["scenario_file"] == str(EXAMPLE)
    assert p["scenario_sha256"] == hashlib.sha256(EXAMPLE.read_bytes()).hexdigest()
    assert p["method"] == "nsb"
    footer = re.search(r"<footer>(.*?)</footer>", (out / "report.html").read_text(encoding="utf-8")).group(1)
    assert f"revision {p['musv_revision']}" in footer
    assert p["scenario_sha256"][:16] in footer
