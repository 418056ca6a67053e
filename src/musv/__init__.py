"""musv: formation guidance of multiple unmanned surface vehicles (NSB / ANSB)."""

from __future__ import annotations

__version__ = "0.1.0"
