"""Scenario files: TOML in, a frozen validated :class:`Scenario` out."""

from musv.scenario.load import check_scenario, load_scenario, parse_scenario
from musv.scenario.schema import (
    METHODS,
    FormationSpec,
    GuidanceSpec,
    LegSpec,
    ObstacleSpec,
    Scenario,
    SimulationSpec,
    VesselSpec,
)

__all__ = [
    "METHODS",
    "FormationSpec",
    "GuidanceSpec",
    "LegSpec",
    "ObstacleSpec",
    "Scenario",
    "SimulationSpec",
    "VesselSpec",
    "check_scenario",
    "load_scenario",
    "parse_scenario",
]
