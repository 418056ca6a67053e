"""Null-space-based fusion of prioritised tasks (section II.A, eq. 4) and the ANSB speed bound."""

from musv.nsb.fusion import PROJECTIONS, FusionResult, fuse
from musv.nsb.pinv import null_projector, pinv
from musv.nsb.speed_bound import bound_speed

__all__ = ["PROJECTIONS", "FusionResult", "bound_speed", "fuse", "null_projector", "pinv"]
