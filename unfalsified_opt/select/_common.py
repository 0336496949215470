"""Pieces shared by the selection rules."""

from __future__ import annotations

import functools

import numpy as np

from ..errors import UnknownSolverError
from ..solvers import Backend, get_backend


def resolve_backend(solver) -> Backend:
    """A backend from a name, ``None`` (the default) or an instance."""
    if solver is None or isinstance(solver, str):
        return get_backend(solver)
    if hasattr(solver, "solve") and hasattr(solver, "capabilities"):
        return solver
    raise UnknownSolverError(f"solver must be a name or a backend instance, got {solver!r}")


def qp_backend(backend: Backend) -> Backend:
    """The backend itself if it solves QPs, else the default QP backend (Clarabel)."""
    return backend if "qp" in backend.capabilities else get_backend("clarabel")


def lp_backend(backend: Backend) -> Backend:
    """The backend itself if it solves LPs, else the default chain (a QP-only backend such as
    OSQP still answers the QP stages)."""
    return backend if "lp" in backend.capabilities else get_backend(None)


@functools.lru_cache(maxsize=32)
def _box_matrix(n: int) -> np.ndarray:
    A = np.vstack([np.eye(n), -np.eye(n)])
    A.flags.writeable = False
    return A


def box_rows(centre, lower, upper, sigma):
    """Rows [I; −I] u ≤ [(upper − c)/σ; (c − lower)/σ] of the box in coordinates θ = c + σu."""
    b = np.concatenate([(upper - centre) / sigma, (centre - lower) / sigma])
    return _box_matrix(centre.shape[0]), b


def scale_of(slacks: np.ndarray, span: np.ndarray) -> float:
    """σ for the shifted, scaled coordinates: the size of the working-set slacks."""
    width = float(np.max(span)) if span.size else 1.0
    sigma = float(np.max(np.abs(slacks))) if slacks.size else 0.5 * width
    return max(sigma, 1e-6 * width, 1e-12)
