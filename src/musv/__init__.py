"""musv: formation guidance of multiple unmanned surface vehicles (NSB / ANSB)."""

from __future__ import annotations

#: The package's version: the one place it is kept. pyproject.toml reads it from
#: here, CITATION.cff repeats it and CHANGELOG.md has a heading for it (both tested).
__version__ = "0.1.0"
