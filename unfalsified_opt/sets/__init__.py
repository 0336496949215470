"""Set representations, one module each."""

from .halfspace import DEFAULT_TOL, BoundingBox, Certificate, HalfspaceSet, Rows, Violation
from .quadratic import QuadraticRows, QuadraticSet, QuadraticViolation

__all__ = ["DEFAULT_TOL", "BoundingBox", "Certificate", "HalfspaceSet", "QuadraticRows",
           "QuadraticSet", "QuadraticViolation", "Rows", "Violation"]
