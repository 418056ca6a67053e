"""Errors and warnings raised by musv.

Every error a user can cause derives from :class:`MusvError`; the command-line
interface prints its message and exits with status 2 instead of a traceback.
Leaf errors also derive from the matching built-in, so ``except ValueError``
keeps working for library users.
"""

from __future__ import annotations


class MusvError(Exception):
    """Root of every error musv raises on purpose."""


class ScenarioError(MusvError, ValueError):
    """A scenario file or scenario object is malformed.

    The message names the file, the field (as a dotted TOML path) and what was
    expected, e.g. ``cond1.toml: guidance.method: expected one of 'ansb',
    'nsb', got 'ansbb'``.
    """

    def __init__(self, field: str, message: str, *, source: str | None = None) -> None:
        """Record where the error is and what was expected.

        Args:
            field: dotted TOML path of the field, e.g. ``guidance.method``.
            message: what was expected and what was found.
            source: the file's name, if the scenario came from one.
        """
        self.field = field
        self.source = source
        self.detail = message
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{field}: {message}")


class ModelParameterError(MusvError, ValueError):
    """A vessel model or controller was given parameters it cannot work with."""


class MusvWarning(UserWarning):
    """Something was adjusted on the user's behalf (for example re-centred offsets)."""
