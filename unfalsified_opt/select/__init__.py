"""Selection rules: which θ to pick from an unfalsified set, each certified before use."""

from .rules import (
    ChebyshevRule,
    DeepestPointRule,
    DeepProjectionRule,
    ProjectionRule,
    QuadraticProjectionRule,
    SelectionRule,
    make_rule,
)

__all__ = ["ChebyshevRule", "DeepProjectionRule", "DeepestPointRule", "ProjectionRule",
           "QuadraticProjectionRule", "SelectionRule", "make_rule"]
