"""Exceptions. Each subclasses the builtin a user would already catch (``ValueError``, ...)."""

from __future__ import annotations


class InvalidInputError(ValueError):
    """Malformed data handed to a set or a rule: wrong shape, NaN/inf, negative width, ...

    A rejected update leaves the set exactly as it was before the call.
    """


class UnknownSolverError(ValueError):
    """A solver name that is not registered or whose package is not installed."""


class UnknownOptionError(KeyError):
    """A configuration key (``--set key=value``, a TOML entry) that the scenario does not have."""

    def __str__(self) -> str:  # KeyError quotes its message; we want it plain.
        return str(self.args[0]) if self.args else ""


class SolverBackendError(RuntimeError):
    """A backend crashed or returned garbage. The message names it and suggests another."""


class EmptySetError(RuntimeError):
    """Raised by the supervisor's ``empty_policy="raise"`` when the unfalsified set is empty."""


class PruningError(ValueError):
    """An operation that would make an earlier ``prune()`` unsound (raising the level)."""
