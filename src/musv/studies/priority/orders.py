"""Which priority orders a scenario's behaviours admit, and the checks on them.

Pure Python on purpose (no NumPy): :mod:`musv.cli.priority` imports this module
to build its parser, and ``musv --help`` must stay fast.

A scenario's *behaviours* are the task kinds of its ``guidance.priority``
(section III: target reaching, collision avoidance, cooperative formation).
With ``k`` behaviours there are ``k!`` priority orders; the analysis runs
every one of them, so ``k`` is limited to :data:`MAX_BEHAVIOURS` (``5! = 120``
whole-run simulations; ``6!`` would be 720). Pinning a behaviour on top
(collision avoidance by default, see ``docs/priority.md``) leaves the
``(k - 1)!`` orders of the others.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

from musv.exceptions import MusvError, ScenarioError

#: At least two behaviours: one alone has a single order, nothing to rank.
MIN_BEHAVIOURS = 2
#: At most five: 5! = 120 orders is the largest set that is still worth simulating in full.
MAX_BEHAVIOURS = 5
#: The behaviour pinned on top unless ``--no-pin`` (safety first).
DEFAULT_PIN = "collision_avoidance"
#: Projections of the engine (musv.nsb.fusion) and which of them are priority fusions.
PRIORITY_PROJECTIONS = ("successive", "augmented")
WEIGHTED = "weighted"


class PriorityError(MusvError, ValueError):
    """A priority analysis was asked for something it cannot do (a bad option value)."""


def validate_behaviours(kinds: Sequence[str], *, source: str | None = None) -> tuple[str, ...]:
    """Check that ``kinds`` can be ranked: 2 to 5 distinct behaviours.

    Args:
        kinds: behaviour (task) kinds, as in ``guidance.priority``.
        source: the scenario file, named in the message.

    Returns:
        ``kinds`` as a tuple.

    Raises:
        ScenarioError: on ``guidance.priority``, with a one-line message, if
            there are fewer than two behaviours, more than five, or repeats.
    """
    kinds = tuple(kinds)
    k = len(kinds)
    listed = ", ".join(repr(x) for x in kinds)
    if k < MIN_BEHAVIOURS:
        raise ScenarioError(
            "guidance.priority",
            f"lists {k} behaviour{'' if k == 1 else 's'} ({listed or 'none'}); a priority analysis "
            f"needs {MIN_BEHAVIOURS} to {MAX_BEHAVIOURS} behaviours to order (one behaviour has a "
            "single order, nothing to rank)", source=source)
    if k > MAX_BEHAVIOURS:
        raise ScenarioError(
            "guidance.priority",
            f"lists {k} behaviours ({listed}); a priority analysis simulates every order and "
            f"takes at most {MAX_BEHAVIOURS} ({MAX_BEHAVIOURS}! = {_factorial(MAX_BEHAVIOURS)} "
            f"orders; {k}! = {_factorial(k)} is too many): rank a subset, or pin one with --pin",
            source=source)
    if len(set(kinds)) != k:
        raise ScenarioError("guidance.priority", f"each behaviour may appear once, got {listed}",
                            source=source)
    return kinds


def _factorial(n: int) -> int:
    out = 1
    for i in range(2, n + 1):
        out *= i
    return out


def candidate_orders(kinds: Sequence[str], pin: str | None = None) -> tuple[tuple[str, ...], ...]:
    """Every priority order of ``kinds``, highest priority first.

    The orders come in :func:`itertools.permutations` order of ``kinds`` as
    given, so the scenario's own order is the first one (when it is a candidate).

    Args:
        kinds: validated behaviours (:func:`validate_behaviours`).
        pin: a behaviour kept on top of every order, or ``None``.

    Returns:
        ``k!`` orders, or ``(k - 1)!`` with a pin.

    Raises:
        PriorityError: ``pin`` is not one of ``kinds``.
    """
    kinds = tuple(kinds)
    if pin is None:
        return tuple(itertools.permutations(kinds))
    if pin not in kinds:
        raise PriorityError(f"--pin {pin}: not one of the scenario's behaviours "
                            f"({', '.join(kinds)}); use --no-pin or name one of them")
    rest = tuple(x for x in kinds if x != pin)
    return tuple((pin, *perm) for perm in itertools.permutations(rest))


@dataclass(frozen=True)
class Candidate:
    """One entry of the ranking: a priority order, or the weighted-sum baseline.

    Attributes:
        order: behaviour kinds, highest priority first. For the baseline it is
            the scenario's order, which only the top-down speed bound reads
            (the sum itself has no order).
        projection: the engine's fusion (``guidance.projection``):
            ``"successive"`` (eq. 4) or ``"augmented"`` for a priority order,
            ``"weighted"`` for the baseline.
    """

    order: tuple[str, ...]
    projection: str

    @property
    def baseline(self) -> bool:
        """Whether this is the weighted-sum baseline (no null-space projection)."""
        return self.projection == WEIGHTED

    @property
    def label(self) -> str:
        """Readable name: ``"a > b > c"``, or ``"weighted sum (a + b + c)"``."""
        if self.baseline:
            return f"weighted sum ({' + '.join(self.order)})"
        return " > ".join(self.order)

    @property
    def slug(self) -> str:
        """File-name form: kinds joined by ``-`` (kinds use ``_``), or ``"weighted-sum"``."""
        return "weighted-sum" if self.baseline else "-".join(self.order)

    @property
    def fusion(self) -> str:
        """The fusion as named in the tables: ``"nsb-successive"``, ``"weighted-sum"``, ..."""
        return "weighted-sum" if self.baseline else f"nsb-{self.projection}"


def candidates(kinds: Sequence[str], pin: str | None, projection: str) -> tuple[Candidate, ...]:
    """The priority orders of ``kinds`` under ``projection``, then the weighted-sum baseline.

    Args:
        kinds: validated behaviours, in the scenario's order.
        pin: behaviour kept on top, or ``None``.
        projection: the scenario's ``guidance.projection`` (``"successive"`` or ``"augmented"``).

    Raises:
        PriorityError: the projection is not a priority fusion, or ``pin`` is unknown.
    """
    if projection not in PRIORITY_PROJECTIONS:
        raise PriorityError(
            f"guidance.projection = {projection!r} has no priority order to rank; "
            f"set it to one of {', '.join(repr(p) for p in PRIORITY_PROJECTIONS)} (the weighted-sum "
            "baseline is added to the table anyway)")
    orders = candidate_orders(kinds, pin)
    return (*(Candidate(o, projection) for o in orders), Candidate(tuple(kinds), WEIGHTED))
