"""Pieces shared by the selection rules."""

from __future__ import annotations

import functools

import numpy as np

from .._validate import tolerance
from ..errors import InvalidInputError, UnknownSolverError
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
    b = np.concatenate((upper - centre, centre - lower))
    b /= sigma  # elementwise: the floats of dividing each half, one call fewer
    return _box_matrix(centre.shape[0]), b


def scale_of(slacks: np.ndarray, span: np.ndarray | None = None, *,
             width: float | None = None) -> float:
    """σ for the shifted, scaled coordinates: the size of the working-set slacks. ``span`` is
    the box's upper − lower, or ``width`` its ``max()`` when the caller already knows it (a
    set's box never changes)."""
    # the ndarray methods, not np.max: the same reduction without NumPy's Python dispatch
    if width is None:
        width = float(span.max()) if span.size else 1.0
    sigma = float(np.abs(slacks).max()) if slacks.size else 0.5 * width
    return max(sigma, 1e-6 * width, 1e-12)


def row_hint(working_set) -> np.ndarray | None:
    """A working-set hint as row indices (stale indices are dropped later, not refused here)."""
    if working_set is None:
        return None
    if type(working_set) is np.ndarray and working_set.dtype == np.int64 \
            and working_set.ndim == 1:
        return working_set  # an earlier Solution's working_set; read, never written
    try:
        hint = np.asarray(working_set)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"working_set must be an array of row indices: {exc}") from exc
    if hint.size == 0:
        return np.zeros(0, dtype=np.int64)
    if hint.ndim != 1 or hint.dtype.kind not in "iu":
        raise InvalidInputError(
            "working_set must be a 1-D array of integer row indices (the working_set of an "
            f"earlier Solution), got {working_set!r:.60}")
    return hint.astype(np.int64)


def fraction(value, name: str) -> float:
    """A real number in [0, 1]."""
    if type(value) is float and 0.0 <= value <= 1.0:  # the usual case, decided in one step
        return value
    value = tolerance(value, name)
    if value > 1.0:
        raise InvalidInputError(f"{name} must lie in [0, 1], got {value!r}")
    return value


def retry_backends(backend: Backend) -> list[Backend]:
    """The backends to ask again when ``backend`` gave neither a certified point nor a proof of
    emptiness: for a fallback chain (the default), its later members alone and then HiGHS (a
    chain stops at its first member's "infeasible", which is a claim, not a proof). A backend
    chosen by the caller is not second-guessed."""
    from ..solvers import available_solvers
    from ..solvers.fallback import FallbackChain

    if not isinstance(backend, FallbackChain):
        return []
    later = list(backend.backends[1:])
    names = {b.name for b in backend.backends}
    if "highs" not in names and "highs" in available_solvers():
        later.append(get_backend("highs"))
    return later
