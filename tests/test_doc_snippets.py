"""Every Python snippet of the README and of docs/ runs as written.

Each runs in a fresh folder that holds the repository's ``scenarios/`` (the
paths the snippets name), so what a snippet writes (``results/...``) stays
out of the repository. The snippets are the docs' own text, read here, not
copies.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SNIPPETS = [(path.relative_to(ROOT).as_posix(), k, code)
            for path in FILES
            for k, code in enumerate(re.findall(r"^```python\n(.*?)^```", path.read_text(encoding="utf-8"),
                                                flags=re.DOTALL | re.MULTILINE))]


def test_the_docs_have_their_snippets():
    assert {name for name, _, _ in SNIPPETS} >= {"README.md", "docs/outputs.md", "docs/sweeps.md",
                                                 "docs/tutorial-python-fleet.md", "docs/tutorial-own-loop.md"}


@pytest.mark.parametrize(("name", "k", "code"), SNIPPETS, ids=[f"{n}-{k + 1}" for n, k, _ in SNIPPETS])
def test_a_snippet_runs(name, k, code, tmp_path, monkeypatch):
    os.symlink(ROOT / "scenarios", tmp_path / "scenarios")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, f"{name}, Python snippet {k + 1}", "exec"), {"__name__": "snippet"})  # noqa: S102
