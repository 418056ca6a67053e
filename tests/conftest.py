"""Shared test helpers."""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper"


def _source_digest() -> str:
    """A digest of every source file of the package."""
    h = hashlib.sha256()
    for path in sorted((ROOT / "src" / "musv").rglob("*.py")):
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


# Numba's cache knows a compiled function's own file, not the files of the
# kernels it calls: after an edit of a behaviour (musv/tasks), the engine's
# cached code could still run the old one. Unless NUMBA_CACHE_DIR is set (CI
# sets a fresh one), the tests keep their compiled code in a folder of this
# exact source tree. Set here, before musv (and so any compiled function) is
# imported.
os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(tempfile.gettempdir()) / f"musv-numba-{_source_digest()}"))


@pytest.fixture
def paper_dir() -> Path:
    return PAPER
