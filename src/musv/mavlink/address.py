"""Alias of :mod:`musv.bridges.mavlink.address`, for the scenario loader's import (see the package)."""

from __future__ import annotations

from musv.bridges.mavlink.address import NETWORK_SCHEMES, address_problem

__all__ = ["NETWORK_SCHEMES", "address_problem"]
