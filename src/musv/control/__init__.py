"""Low-level control of each vessel: a pure PID (eq. 18) and the heading/speed autopilot (IV.D)."""

from __future__ import annotations

from musv.control.autopilot import AutopilotConfig, AutopilotState, autopilot_step
from musv.control.pid import PIDGains, PIDState, pid_step

__all__ = [
    "AutopilotConfig",
    "AutopilotState",
    "PIDGains",
    "PIDState",
    "autopilot_step",
    "pid_step",
]
