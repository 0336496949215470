"""Selection rules: which θ to pick from an unfalsified set, each certified before use."""

from .rules import ChebyshevRule, ProjectionRule, SelectionRule

__all__ = ["ChebyshevRule", "ProjectionRule", "SelectionRule"]
