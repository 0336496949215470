"""Constraint generation: solve on a working set of rows, check all rows, add the violated ones.

Every problem here has the form  min ½xᵀPx + qᵀx  s.t.  (fixed rows)  and  (stored rows i ∈ W),
where the fixed rows (the box) keep each relaxation bounded. Because the relaxation drops rows,
its optimum is at least as good as the full problem's; so a relaxed solution that satisfies
every stored row is optimal for the full problem, and an infeasible relaxation proves the full
problem infeasible. The all-row check is one matrix–vector product over the stored rows.

The fixed rows are clipped to a trust region of ``TRUST`` scaled units around the shift point
(the prior box is often three or more orders of magnitude larger than the set, and interior-point
tolerances are relative to the size of the data). A clipped row that is active at the solution
means the trust region was too small: it is enlarged a hundredfold and the round repeated, so
the answer is the same as without it.

The loop stops when the check adds no new row: either nothing is violated (converged), or only
rows already in the working set are, which means the backend's own tolerance is the limit
(reported as inaccurate rather than looping forever).

``Outcome.x`` is only ever a point whose violation of every stored row was evaluated: a round
whose answer is not checked (the trust region was enlarged) does not replace it, so a failure
in the next round hands back the last checked point or none, never an unchecked one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..solution import Status
from ..solvers import Backend, ConvexProblem, RawResult, WarmStart, accepts_warm_start
from ..solvers.fallback import FallbackChain

INITIAL_SIZE = 32
MAX_ADD = 16
MAX_ROUNDS = 100
MAX_REFINE = 2
TRUST = 1e3


@dataclass
class Outcome:
    status: Status
    x: np.ndarray | None
    working_set: np.ndarray
    converged: bool
    n_solves: int = 0
    setup_time: float = 0.0
    solve_time: float = 0.0
    iterations: int = 0
    objective: float = float("nan")
    backends: list[str] = field(default_factory=list)
    """The backend that answered each round (a fallback chain may change it)."""
    A: np.ndarray | None = None
    duals: np.ndarray | None = None
    """The last subproblem that reported multipliers (fixed rows first; ``b``: right-hand
    sides unclipped), its multipliers, and the stored rows behind its non-fixed rows."""
    duals_rows: np.ndarray | None = None
    b_parts: tuple | None = field(default=None, repr=False)
    """(fixed right-hand sides, working-set right-hand sides) of that subproblem: ``b`` is
    joined only when a caller reads it (the proofs do; an event does not)."""

    @property
    def b(self) -> np.ndarray | None:
        return None if self.b_parts is None else np.concatenate(self.b_parts)


def answered_by(*outcomes: Outcome) -> str:
    """The backends that answered, in order of first use: ``daqp``, ``daqp+clarabel``, ..."""
    names = dict.fromkeys(name for o in outcomes for name in o.backends)
    return "+".join(names) if names else "none"


def timing(*outcomes: Outcome) -> dict:
    """The Solution fields that add up over several working-set runs (solver names, times,
    iterations, solves)."""
    names: dict[str, None] = {}
    setup = solve_time = iterations = n_solves = 0  # summed in order, as sum() would
    for o in outcomes:
        names.update(dict.fromkeys(o.backends))
        setup += o.setup_time
        solve_time += o.solve_time
        iterations += o.iterations
        n_solves += o.n_solves
    return dict(solver="+".join(names) if names else "none", setup_time=setup,
                solve_time=solve_time, iterations=iterations, n_solves=n_solves)


def unproven(status: Status) -> Status:
    """A backend's status as a set query may report it without a proof: its "infeasible" is
    only a claim, so it becomes ``undecided`` (emptiness is proven in ``emptiness.py``)."""
    return Status.UNDECIDED if status == Status.INFEASIBLE else status


def initial_working_set(slack: np.ndarray, hint=None, size: int = INITIAL_SIZE) -> np.ndarray:
    """The ``size`` rows of smallest slack, plus a hint (e.g. the last event's working set)."""
    m = slack.shape[0]
    if m <= size:
        chosen = np.arange(m)
    else:
        chosen = np.argpartition(slack, size)[:size]
    if hint is not None and len(hint):
        hint = np.asarray(hint, dtype=np.int64)
        if hint.min() < 0 or hint.max() >= m:  # stale rows (the usual hint has none)
            hint = hint[(hint >= 0) & (hint < m)]
        chosen = np.concatenate((chosen, hint))
    return _sorted_unique(chosen)


def _sorted_unique(values: np.ndarray) -> np.ndarray:
    """``np.unique`` of an integer array (sort, then drop repeats): a few calls instead of
    NumPy's general path, at every event."""
    values = np.sort(values)
    if values.size < 2:
        return values
    keep = np.empty(values.size, dtype=bool)
    keep[0] = True
    np.not_equal(values[1:], values[:-1], out=keep[1:])
    return values[keep]


def solve(
    backend: Backend,
    *,
    q: np.ndarray,
    P: np.ndarray | None,
    fixed_A: np.ndarray,
    fixed_b: np.ndarray,
    rows_A: Callable[[np.ndarray], np.ndarray],
    rows_b: Callable[[np.ndarray], np.ndarray],
    violation: Callable[[np.ndarray], np.ndarray],
    working_set: np.ndarray,
    tol: float,
    max_add: int = MAX_ADD,
    max_rounds: int = MAX_ROUNDS,
    rhs_scale: float = 0.0,
    worst: Callable[[np.ndarray], float] | None = None,
) -> Outcome:
    """Run constraint generation; ``violation(x)`` returns the violation of every stored row.

    ``worst(x)``, if given, is ``violation(x).max()`` (NaN included; −inf without rows)
    computed without forming every violation: ``violation`` is then called only when it
    exceeds ``tol`` (at an event, once the loop has converged, never).

    ``rhs_scale`` converts a violation into the units of ``rows_b`` (1/σ for the shifted,
    scaled coordinates). When it is given and only working-set rows are violated (the backend's
    own tolerance, relative to the scaled data, exceeds ``tol``), those rows are tightened by
    their violation and the round repeated, up to ``MAX_REFINE`` times: iterative refinement,
    so that the answer meets ``tol`` instead of being reported inaccurate.
    """
    ws = np.asarray(working_set, dtype=np.int64)
    tighten: dict[int, float] = {}
    refinements = 0
    out = Outcome(Status.SOLVER_ERROR, None, ws, False)
    trust = TRUST
    warm_capable = accepts_warm_start(backend)
    warm = None
    n_fixed = fixed_A.shape[0]
    fixed_used, any_clipped, clipped_A, clipped_b = _clip(fixed_A, fixed_b, trust)
    for _ in range(max_rounds):
        if ws.size:
            A = np.concatenate((fixed_A, rows_A(ws)))
            b_true = rows_b(ws)
        else:
            A, b_true = fixed_A, _NO_ROWS
        b_rows = b_true
        if tighten:
            b_rows = b_true - rhs_scale * np.array([tighten.get(int(i), 0.0) for i in ws])
        b = np.concatenate((fixed_used, b_rows))
        problem = ConvexProblem(q=q, A=A, b=b, P=P)
        raw, answered = _solve_once(backend, problem, warm)
        out.n_solves += 1
        out.backends.append(answered)
        out.setup_time += raw.setup_time
        out.solve_time += raw.solve_time
        out.iterations += raw.iterations
        status = out.status = raw.status
        out.working_set = ws
        if raw.duals is not None:  # the real rows: unclipped, untightened
            out.A, out.b_parts, out.duals, out.duals_rows = A, (fixed_b, b_true), raw.duals, ws
        has_solution = status.has_solution
        if tighten and not has_solution:
            out.status = Status.OPTIMAL_INACCURATE  # the refinement, not the problem, failed:
            return out  # keep the last checked point (the callers certify it themselves)
        if status == Status.INFEASIBLE and any_clipped:
            trust *= 100.0  # the trust region, not the problem, may exclude every point
            fixed_used, any_clipped, clipped_A, clipped_b = _clip(fixed_A, fixed_b, trust)
            continue
        if not has_solution:
            out.x = None
            return out
        x = raw.x if P is None or raw.vertex else polish_qp(P, q, A, b, raw.x)
        if any_clipped and _clipped_active(clipped_A, clipped_b, x, trust):
            trust *= 100.0
            fixed_used, any_clipped, clipped_A, clipped_b = _clip(fixed_A, fixed_b, trust)
            if warm_capable:
                warm = _warm_start(raw, n_fixed, ws, ws)
            continue
        out.x, out.objective = x, raw.objective
        # one reduction decides the usual last round; NaN (max is NaN) takes the long way,
        # which counts only rows that compare > tol, as it always did
        if worst is not None:
            if worst(x) <= tol:
                out.converged = True
                return out
            v = violation(x)
        else:
            v = violation(x)
            if v.size == 0 or v.max() <= tol:
                out.converged = True
                return out
        violated = np.flatnonzero(v > tol)
        if violated.size == 0:
            out.converged = True
            return out
        fresh = np.setdiff1d(violated, ws, assume_unique=True)
        if fresh.size == 0:
            if rhs_scale > 0 and refinements < MAX_REFINE:
                refinements += 1
                for i in violated:
                    tighten[int(i)] = tighten.get(int(i), 0.0) + float(v[i]) + tol
                continue
            out.status = Status.OPTIMAL_INACCURATE
            return out
        if fresh.size > max_add:
            fresh = fresh[np.argpartition(-v[fresh], max_add)[:max_add]]
        grown = np.union1d(ws, fresh)
        if warm_capable:
            warm = _warm_start(raw, n_fixed, ws, grown)
        ws = grown
    out.status = Status.ITERATION_LIMIT
    return out


def _solve_once(backend: Backend, problem: ConvexProblem, warm) -> tuple[RawResult, str]:
    """``backend.solve`` and the name of the backend that answered.

    For a fallback chain without a warm start, its first capable member is asked directly and
    its optimal answer kept: what the chain itself returns in that case (it stops at the first
    optimal answer), without the chain's per-call copy of the result. Any other answer is
    left to the chain, which asks that member again and then the others."""
    if warm is None and type(backend) is FallbackChain:
        first = backend.first_for(problem.kind)
        if first is not None:
            raw = first.solve(problem)
            if raw.status == Status.OPTIMAL:
                return raw, first.name
    raw = backend.solve(problem, warm=warm) if warm is not None else backend.solve(problem)
    return raw, raw.backend or backend.name


_NO_ROWS = np.zeros(0)
_NO_ROWS.flags.writeable = False


def _clip(fixed_A: np.ndarray, fixed_b: np.ndarray, trust: float):
    """The right-hand sides clipped to the trust region, whether any row is clipped, and the
    clipped rows with their clipped right-hand sides (recomputed only when the trust region
    changes)."""
    if fixed_b.size and fixed_b.min() > trust:  # every row (the usual event: a far box)
        used = np.full(fixed_b.shape[0], float(trust))  # = min(b, trust), b > trust
        return used, True, fixed_A, used
    clipped = fixed_b > trust
    if not np.count_nonzero(clipped):  # min(b, trust) is b itself (NaN too): nothing to copy
        return fixed_b, False, None, None
    used = np.minimum(fixed_b, trust)
    return used, True, fixed_A[clipped], used[clipped]


def _clipped_active(clipped_A, clipped_b, x, trust: float) -> bool:
    """Whether a clipped row is within 1e-6·trust of its (clipped) bound at x. Every clipped
    right-hand side is ``trust`` itself, and rounding is monotone, so the least
    fl(trust − aⱼᵀx) is fl(trust − max aⱼᵀx): one reduction instead of an array of slacks.
    A NaN product takes the row-by-row count, which skips NaN rows as it always did."""
    top = (clipped_A @ x).max()
    if top == top:
        return bool(trust - top <= 1e-6 * trust)
    return bool(np.count_nonzero(clipped_b - clipped_A @ x <= 1e-6 * trust))


def _warm_start(raw, n_fixed: int, old_ws: np.ndarray, new_ws: np.ndarray) -> WarmStart | None:
    """The previous round's answer, with each row of the next subproblem mapped to its row in
    the previous one (fixed rows first, then the working set in sorted order)."""
    if raw.x is None:
        return None
    row_map = np.full(n_fixed + new_ws.size, -1, dtype=np.int64)
    row_map[:n_fixed] = np.arange(n_fixed)
    row_map[n_fixed + np.searchsorted(new_ws, old_ws)] = n_fixed + np.arange(old_ws.size)
    return WarmStart(x=raw.x, row_map=row_map, duals=raw.duals, state=raw.state)


def polish_qp(P, q, A, b, x):
    """Refine an interior-point QP solution by solving the KKT system on a guessed active set.

    Interior-point methods stop on a relative objective gap, which in a flat direction leaves
    the point off by about the square root of the tolerance (1e-4 for 1e-9). A guess of the
    active set (at most as many rows as variables, the tightest first) whose KKT point is
    primal feasible with non-negative multipliers is the exact optimum of the convex QP; if no
    guess passes, the unpolished point is returned.
    """
    n = x.shape[0]
    slack = b - A @ x
    order = np.argsort(slack)
    for threshold in (1e-3, 1e-5, 1e-7):
        tight = order[:n]
        active = tight[slack[tight] <= threshold * (1.0 + np.abs(b[tight]))]
        candidate = kkt_point(P, q, A, b, active)
        if candidate is not None:
            return candidate
    return x


def kkt_point(P, q, A, b, active):
    """The solution of the KKT system of min ½xᵀPx + qᵀx s.t. Ax ≤ b with the rows ``active``
    held as equalities, when it is primal feasible (to 1e-12 of the data) with non-negative
    multipliers (to −1e-9), i.e. the exact optimum of the convex QP; else None."""
    n, k = q.shape[0], active.size
    K = np.zeros((n + k, n + k))
    K[:n, :n] = P
    K[:n, n:] = A[active].T
    K[n:, :n] = A[active]
    try:
        sol = np.linalg.solve(K, np.concatenate([-q, b[active]]))
    except np.linalg.LinAlgError:
        return None
    candidate, multipliers = sol[:n], sol[n:]
    feas_tol = 1e-12 * (1.0 + float(np.max(np.abs(b))))
    if np.max(A @ candidate - b) <= feas_tol and np.all(multipliers >= -1e-9):
        return candidate
    return None


def trim(working_set: np.ndarray, slack: np.ndarray, keep: int = INITIAL_SIZE) -> np.ndarray:
    """The ``keep`` rows of a working set that are tightest at the solution: the hint for the
    next event. Without trimming the hint would grow with every event."""
    if working_set.size <= keep:
        return working_set
    return np.sort(working_set[np.argsort(slack[working_set])[:keep]])

