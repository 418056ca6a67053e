"""The API reference builds, whole, from the public modules' docstrings (tools/build_api.py).

CI installs pdoc with the ``lint`` extra (through ``docs``); without it these skip.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

pytest.importorskip("pdoc")

ROOT = Path(__file__).resolve().parents[1]


def _build_api():
    spec = importlib.util.spec_from_file_location("build_api", ROOT / "tools" / "build_api.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _text(page: Path) -> str:
    return re.sub(r"<[^>]+>", " ", page.read_text(encoding="utf-8"))


def test_the_reference_builds_without_warnings(tmp_path):
    build_api = _build_api()
    failures, _ = build_api.build(tmp_path)
    assert failures == []
    # Every public module has its page, and the pages hold what users call.
    for name in build_api.PUBLIC_MODULES:
        assert (tmp_path / (name.replace(".", "/") + ".html")).is_file(), name
    index = (tmp_path / "index.html").read_text(encoding="utf-8")
    assert 'href="musv/guidance.html"' in index
    guidance = _text(tmp_path / "musv" / "guidance.html")
    assert "Guidance" in guidance and "initial_memory" in guidance and "step" in guidance
    scenario = _text(tmp_path / "musv" / "scenario.html")
    assert "parse_scenario" in scenario and "load_scenario" in scenario
    # Google-style sections are rendered as sections (docformat "google"), not left as text.
    formations = (tmp_path / "musv" / "formations.html").read_text(encoding="utf-8")
    assert "assign_slots_grouped" in formations
    assert '<h6 id="arguments">Arguments:</h6>' in formations
    # Internal modules stay out.
    assert not (tmp_path / "musv" / "cli.html").exists()
    assert not (tmp_path / "musv" / "bridges.html").exists()


def test_a_warning_fails_the_build(tmp_path, monkeypatch, capsys):
    # A module whose __all__ names something it does not define: pdoc warns, the build fails.
    package = tmp_path / "src"
    package.mkdir()
    (package / "broken_for_api.py").write_text('"""A module."""\n\n__all__ = ["missing"]\n', encoding="utf-8")
    monkeypatch.syspath_prepend(str(package))
    build_api = _build_api()
    monkeypatch.setattr(build_api, "PUBLIC_MODULES", ("broken_for_api",))
    try:
        # pdoc reads a module once a process, and warns then: one build, checked twice.
        assert build_api.main([str(tmp_path / "api")]) == 1
    finally:
        sys.modules.pop("broken_for_api", None)
    assert "Found 'missing' in broken_for_api.__all__" in capsys.readouterr().err
