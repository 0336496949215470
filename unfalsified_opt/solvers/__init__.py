"""Solver backends behind one protocol, found by name in a small registry.

Adding a backend is one file and one entry in ``_REGISTRY``. Availability is detected with
``importlib.util.find_spec`` so listing backends imports no heavy module. ``"cvxpy:NAME"``
routes through cvxpy to any solver cvxpy has installed (``"cvxpy"`` alone uses Clarabel).
"""

from __future__ import annotations

import importlib
import importlib.util

from ..errors import UnknownSolverError
from .base import Backend, ConvexProblem, RawResult, WarmStart, accepts_warm_start

# name -> (module, class or factory, package that must be importable)
_REGISTRY: dict[str, tuple[str, str, str]] = {
    "daqp": ("unfalsified_opt.solvers.daqp_", "DaqpBackend", "daqp"),
    "clarabel": ("unfalsified_opt.solvers.clarabel_", "ClarabelBackend", "clarabel"),
    "highs": ("unfalsified_opt.solvers.highs_", "HighsBackend", "highspy"),
    "osqp": ("unfalsified_opt.solvers.osqp_", "with_clarabel_fallback", "osqp"),
    "cvxpy": ("unfalsified_opt.solvers.cvxpy_", "CvxpyBackend", "cvxpy"),
}

DEFAULT_CHAIN = ("daqp", "clarabel")
"""The default: DAQP, because the working-set subproblems are small and dense, which is what it
is built for; Clarabel (interior point) when DAQP gives no definite answer (it can cycle on
degenerate LPs). A name given explicitly selects that backend alone."""


def available_solvers() -> list[str]:
    """Names of the registered backends whose packages are installed."""
    return [name for name, (_, _, pkg) in _REGISTRY.items()
            if importlib.util.find_spec(pkg) is not None]


def get_backend(name: str | None = None) -> Backend:
    """A fresh backend instance by name; ``None`` gives the default fallback chain."""
    if name is None:
        from .fallback import FallbackChain

        installed = [n for n in DEFAULT_CHAIN if importlib.util.find_spec(_REGISTRY[n][2])]
        if not installed:
            packages = " ".join(_REGISTRY[n][2] for n in DEFAULT_CHAIN)
            raise UnknownSolverError(
                f"the default solver chain needs {' or '.join(DEFAULT_CHAIN)}, and neither is "
                f"installed: pip install {packages}; available: "
                f"{', '.join(available_solvers()) or 'none'} (pass solver=NAME to use one)")
        return FallbackChain([get_backend(n) for n in installed])
    routed = None
    if isinstance(name, str) and name.startswith("cvxpy:"):
        name, routed = "cvxpy", name.partition(":")[2]
    if not isinstance(name, str) or name not in _REGISTRY:
        raise UnknownSolverError(
            f"unknown solver {name!r}; available: {', '.join(available_solvers())}"
        )
    module_name, class_name, package = _REGISTRY[name]
    if importlib.util.find_spec(package) is None:
        raise UnknownSolverError(
            f"solver {name!r} needs the package {package!r}, which is not installed; "
            f"available: {', '.join(available_solvers())}"
        )
    backend_class = getattr(importlib.import_module(module_name), class_name)
    return backend_class() if routed is None else backend_class(inner_solver=routed)


__all__ = ["DEFAULT_CHAIN", "Backend", "ConvexProblem", "RawResult", "WarmStart",
           "accepts_warm_start", "available_solvers", "get_backend"]
