"""MAVLink addresses (pymavlink connection strings), checked by :mod:`musv.scenario.address`.

They live there so that the scenario loader checks a ``[live]`` table's
addresses before any MAVLink code is imported.
"""

from __future__ import annotations

from musv.scenario.address import NETWORK_SCHEMES, address_problem

__all__ = ["NETWORK_SCHEMES", "address_problem"]
