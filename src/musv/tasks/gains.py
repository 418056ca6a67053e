"""Gain laws: the scalar ``lambda`` of eq. 8, ``v = J^+ lambda (sigma_d - sigma)``.

A gain law maps each task instance's error norm ``e = |sigma_d - sigma|``, the
error norm it had when it became active (``e0``) and the vessel's maximum speed
to the gain. The traditional NSB uses constants; the adaptive ANSB uses laws
with a physical meaning, chosen so that the speed a task asks for, ``lambda e``,
stays within ``v_max``:

* :class:`SoftSaturationGain`, eqs. 10 and 16: ``lambda = v_max / sqrt(e^2 + r^2)``
  so ``lambda e = v_max e / sqrt(e^2 + r^2) < v_max``, close to ``v_max`` far
  away and ramping down over the regulation radius ``r`` near the goal;
* :class:`OnsetGain`, eq. 13: ``lambda = v_max / e0``, so the avoidance speed is
  ``v_max`` when avoidance starts and falls to 0 at the safe distance;
* :class:`DepthGain`, not the paper's: ``lambda = v_max / max(h, e)``, so the
  avoidance speed grows with the depth ``e`` inside the safe distance, from 0
  at the boundary to ``v_max`` at depth ``h``: continuous in ``e``, a shallow
  entry gets a gentle push (the set-based avoidance's law under ANSB).

Each law is a small frozen dataclass (what a scenario configures) with an
engine ``code`` and one parameter; :func:`gain_value` is the compiled formula
the guidance engine evaluates per vessel and instance, and calling a law maps
it over arrays for NumPy callers (``(N, K)`` errors, ``v_max`` ``(N, 1)``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from musv.compiled import kernel
from musv.geometry import TINY, FloatArray

#: Engine codes of the gain laws.
CONSTANT, SOFT_SATURATION, ONSET, DEPTH = 0, 1, 2, 3


@kernel(inline="always")
def gain_value(code: int, parameter: float, error: float, onset_error: float,
               v_max: float) -> float:
    """``lambda`` [1/s] of one task instance under law ``code``.

    Args:
        code: :data:`CONSTANT`, :data:`SOFT_SATURATION` (eqs. 10 and 16),
            :data:`ONSET` (eq. 13) or :data:`DEPTH`.
        parameter: the gain [1/s] (CONSTANT), the radius ``r`` [m] (SOFT_SATURATION),
            unused (ONSET) or the depth ``h`` [m] (DEPTH).
        error: current error norm ``e = |sigma_d - sigma|``.
        onset_error: ``e0``, the error norm when the instance became active (NaN: now).
        v_max: [m/s] the vessel's maximum speed.
    """
    if code == CONSTANT:
        return parameter
    if code == SOFT_SATURATION:
        return v_max / math.sqrt(error * error + parameter * parameter)
    if code == DEPTH:
        return v_max / max(parameter, error, TINY)
    e0 = error if math.isnan(onset_error) else onset_error
    return v_max / max(max(e0, error), TINY)


_gain_array = np.vectorize(lambda code, parameter, e, e0, v: gain_value(code, parameter, e, e0, v),
                           otypes=[float])


class GainLaw(ABC):
    """A rule giving ``lambda`` [1/s] for every task instance."""

    #: Engine code (:func:`gain_value`).
    code: int

    @property
    @abstractmethod
    def parameter(self) -> float:
        """The law's one parameter, as :func:`gain_value` takes it."""

    @property
    def bounds_speed(self) -> bool:
        """Whether the law promises ``lambda e <= v_max`` (the ANSB laws do).

        A task adding a feed-forward rate then caps its total rate at ``v_max``.
        """
        return self.code != CONSTANT

    def __call__(self, error: FloatArray, onset_error: FloatArray, v_max: FloatArray) -> FloatArray:
        """Gain [1/s] shaped like ``error``.

        Args:
            error: (N, K) [task unit] current error norm ``|sigma_d - sigma|``.
            onset_error: (N, K) error norm when the instance became active
                (NaN where it is inactive).
            v_max: (N, 1) [m/s] each vessel's maximum speed.
        """
        return _gain_array(self.code, self.parameter, error, onset_error, v_max)


@dataclass(frozen=True)
class ConstantGain(GainLaw):
    """Traditional NSB: a constant ``lambda`` [1/s] (section IV.A)."""

    value: float
    code = CONSTANT

    @property
    def parameter(self) -> float:
        """The gain ``lambda`` [1/s]."""
        return self.value


@dataclass(frozen=True)
class SoftSaturationGain(GainLaw):
    """ANSB target reaching (eq. 10) and formation (eq. 16): ``v_max / sqrt(e^2 + r^2)``.

    Attributes:
        radius: regulation radius ``r_c`` (eq. 10) or formation threshold
            ``r_f`` (eq. 16) [m], > 0.
    """

    radius: float
    code = SOFT_SATURATION

    @property
    def parameter(self) -> float:
        """The radius ``r`` [m]."""
        return self.radius


@dataclass(frozen=True)
class OnsetGain(GainLaw):
    """ANSB collision avoidance (eq. 13): ``lambda = v_max / (d - D_a0)``.

    ``d - D_a0`` is the error norm when avoidance started. Eq. 13 also
    multiplies by ``J_a0``, the Jacobian at onset; a row vector cannot sit in a
    scalar gain, and the text's description (speed ``v_max`` at onset, zero at
    the safe distance) is what the scalar reading gives, so that is the reading
    here (docs/paper-reproduction.md).

    If the vessel is pushed deeper than where avoidance started (``e > e0``,
    e.g. by a higher-priority avoidance task), eq. 13 alone would ask for more
    than ``v_max``; the gain uses ``max(e0, e)`` so the avoidance speed never
    exceeds ``v_max`` (the paper's claim ``|v_a| <= v_max``).
    """

    code = ONSET

    @property
    def parameter(self) -> float:
        """Unused (0): the law needs only the onset error and ``v_max``."""
        return 0.0


@dataclass(frozen=True)
class DepthGain(GainLaw):
    """A push that grows with the depth inside the safe distance: ``lambda = v_max / max(h, e)``.

    Not the paper's law. The avoidance speed ``lambda e = v_max min(e / h, 1)``
    is 0 at the safe distance and ``v_max`` from depth ``h`` on: continuous in
    ``D_a``, where eq. 13 gives ``v_max`` at onset however shallow the entry.

    Attributes:
        depth: ``h`` [m], > 0.
    """

    depth: float
    code = DEPTH

    @property
    def parameter(self) -> float:
        """The depth ``h`` [m]."""
        return self.depth


def method_gain(method: str, constant: float, adaptive: GainLaw) -> GainLaw:
    """The gain law of a task under ``method``: ``constant`` [1/s] for NSB, ``adaptive`` for ANSB."""
    return ConstantGain(constant) if method == "nsb" else adaptive
