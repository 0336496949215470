"""Set representations, one module each."""

from .halfspace import DEFAULT_TOL, BoundingBox, HalfspaceSet, Rows, Violation

__all__ = ["DEFAULT_TOL", "BoundingBox", "HalfspaceSet", "Rows", "Violation"]
