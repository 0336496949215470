"""Outer bounds of a QuadraticSet by the S-lemma (Shor SDP relaxation), verified exactly.

Coordinates: u = (x − c)/w ∈ [−1, 1]ⁿ on the box, x = (θ − o)/d the set's stored coordinates
(c, w the box's centre and half-width in them), ψ = (u, 1). Each stored row is ψᵀQᵢψ ≤ 0
and each box side ψᵀBⱼψ = uⱼ² − 1 ≤ 0.

* **Emptiness.** If λ ≥ 0, μ ≥ 0 make M = Σλᵢ Qᵢ + Σμⱼ Bⱼ positive definite, no ψ with last
  entry 1 satisfies every row and the box: ψᵀMψ would be both ≤ 0 and ≥ λ_min(M)‖ψ‖² > 0.
  An SDP (cvxpy) proposes λ, μ (normalised to Σλ + Σμ = 1); the proof is the eigenvalue of M
  recomputed here in NumPy, which must exceed a round-off bound. A wrong or inaccurate SDP
  solver can therefore only fail to prove emptiness, never prove it wrongly. Moreover
  max_i vᵢ ≥ λ_min(M) at every box point, so −λ_min(M) bounds the minimum normalised slack.
* **Outer box.** uⱼ ≤ β holds on the set if Σλᵢ Qᵢ + Σμⱼ Bⱼ − Lⱼ ⪰ −ε I with ψᵀLⱼψ = uⱼ − β;
  then uⱼ − β ≤ ε(n + 1) on the box, and β + ε(n + 1) with ε from the recomputed eigenvalue
  is a proven bound (likewise for −uⱼ). 2n SDPs.

The relaxation is exact for a single quadratic row (the S-lemma) and in general only a bound;
it is the second tool next to the convex–concave procedure, which finds points.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError, SolverBackendError, UnknownSolverError

MAX_ROWS = 200
"""The S-lemma SDP uses at most this many rows (the tightest ones): any subset gives a valid
bound, and SDP cost grows quickly with the number of multipliers."""

SDP_SOLVERS = ("clarabel", "scs")


@dataclass(frozen=True)
class OuterBound:
    """``empty``: emptiness proven (``certificate_margin`` = λ_min(M) > 0). Otherwise
    ``lower``/``upper`` is a proven outer box of the set in θ units (None if not computed)."""

    empty: bool
    certificate_margin: float
    lower: np.ndarray | None
    upper: np.ndarray | None
    rows: np.ndarray
    solver: str
    solve_time: float


def _unit_box_rows(S, rows):
    """Qᵢ in u coordinates (see the module docstring) for the chosen rows."""
    lo, hi = S.to_coordinates(S.lower), S.to_coordinates(S.upper)
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    n = S.n
    T = np.zeros((n + 1, n + 1))
    T[:n, :n] = np.diag(half)
    T[:n, n] = centre
    T[n, n] = 1.0
    Q, _ = S._live()
    return np.einsum("ji,mjk,kl->mil", T, Q[rows], T), centre, half


def _box_forms(n):
    B = np.zeros((n, n + 1, n + 1))
    for j in range(n):
        B[j, j, j] = 1.0
        B[j, n, n] = -1.0
    return B


def _roundoff(weights, forms):
    """A bound on the error of forming Σ wᵢ Fᵢ and of its eigenvalues in floating point."""
    size = float(np.sum(np.abs(weights) * np.sqrt(np.einsum("mij,mij->m", forms, forms))))
    return 64.0 * np.finfo(float).eps * (forms.shape[1] + len(weights)) * max(size, 1e-300)


def _choose_rows(S, rows):
    m = S.n_constraints
    if rows is not None:
        rows = np.unique(np.asarray(rows, dtype=np.int64))
        if rows.size and (rows[0] < 0 or rows[-1] >= m):
            raise InvalidInputError(f"rows must index stored rows 0..{m - 1}")
        return rows
    if m <= MAX_ROWS:
        return np.arange(m)
    centre = 0.5 * (S.lower + S.upper)
    return np.sort(np.argpartition(-S.values(centre), MAX_ROWS)[:MAX_ROWS])


def _sdp(forms, extra, solver):
    """max τ s.t. Σ λₖ formsₖ − extra ⪰ τ I, λ ≥ 0, Σλ = 1 (extra may be None). Returns λ."""
    import cvxpy as cp

    k = forms.shape[1]
    lam = cp.Variable(forms.shape[0], nonneg=True)
    tau = cp.Variable()
    M = sum(lam[i] * forms[i] for i in range(forms.shape[0]))
    if extra is not None:
        M = M - extra
    constraints = [0.5 * (M + M.T) - tau * np.eye(k) >> 0, cp.sum(lam) == 1]
    problem = cp.Problem(cp.Maximize(tau), constraints)
    try:
        problem.solve(solver=solver.upper())
    except cp.error.SolverError as exc:
        raise SolverBackendError(
            f"SDP solver {solver} failed on the S-lemma bound: {exc}. Try solver='scs'."
        ) from exc
    if lam.value is None:
        return None
    return np.maximum(np.asarray(lam.value, dtype=float), 0.0)


def outer_bound(S, *, solver=None, rows=None, box: bool = False) -> OuterBound:
    """Prove emptiness or (with ``box=True``) an outer box of the set (module docstring)."""
    started = time.perf_counter()
    solver = solver or "clarabel"
    if solver not in SDP_SOLVERS:
        raise UnknownSolverError(f"unknown SDP solver {solver!r}; available: "
                                 f"{', '.join(SDP_SOLVERS)}")
    rows = _choose_rows(S, rows)
    n = S.n
    Qu, centre, half = _unit_box_rows(S, rows)
    forms = np.concatenate([Qu, _box_forms(n)])
    margin = -np.inf
    if rows.size:
        lam = _sdp(forms, None, solver)
        if lam is not None:
            M = np.einsum("m,mij->ij", lam, forms)
            margin = float(np.linalg.eigvalsh(0.5 * (M + M.T))[0]) - _roundoff(lam, forms)
    if margin > 0:
        return OuterBound(True, margin, None, None, rows, solver,
                          time.perf_counter() - started)
    lower = upper = None
    if box:
        u_lo, u_hi = -np.ones(n), np.ones(n)
        for j in range(n):
            for sign in (1.0, -1.0):
                beta = _box_side(forms, j, sign, solver)
                if sign > 0:
                    u_hi[j] = min(u_hi[j], beta)
                else:
                    u_lo[j] = max(u_lo[j], -beta)
        lower = np.maximum(S.from_coordinates(centre + half * u_lo), S.lower)
        upper = np.minimum(S.from_coordinates(centre + half * u_hi), S.upper)
    return OuterBound(False, margin, lower, upper, rows, solver, time.perf_counter() - started)


def _box_side(forms, j, sign, solver):
    """A proven bound β with sign·uⱼ ≤ β on the set (module docstring), at most 1."""
    import cvxpy as cp

    k = forms.shape[1]
    n = k - 1
    lam = cp.Variable(forms.shape[0], nonneg=True)
    beta = cp.Variable()
    L = np.zeros((k, k))
    L[j, n] = L[n, j] = 0.5 * sign
    E = np.zeros((k, k))
    E[n, n] = 1.0
    M = sum(lam[i] * forms[i] for i in range(forms.shape[0])) - L + beta * E
    problem = cp.Problem(cp.Minimize(beta), [0.5 * (M + M.T) >> 0, beta <= 2.0])
    try:
        problem.solve(solver=solver.upper())
    except cp.error.SolverError:
        return 1.0
    if lam.value is None or beta.value is None:
        return 1.0
    lam_v = np.maximum(np.asarray(lam.value, dtype=float), 0.0)
    b = float(beta.value)
    Mv = np.einsum("m,mij->ij", lam_v, forms) - L + b * E
    eps = max(-float(np.linalg.eigvalsh(0.5 * (Mv + Mv.T))[0]), 0.0) + _roundoff(lam_v, forms)
    return min(b + eps * (n + 1), 1.0)


def upper_on_box(Q, lo, hi):
    """A proven upper bound of each row's value φᵀQφ, φ = (x, 1), over the box lo ≤ x ≤ hi.

    Interval arithmetic term by term (sound for any row); for convex rows the exact maximum
    over the 2ⁿ vertices is used when it is smaller (a convex function peaks at a vertex).
    """
    n = lo.shape[0]
    A = Q[:, :n, :n]
    b = Q[:, :n, n]
    c = Q[:, n, n]
    corners = np.stack([lo[:, None] * lo[None, :], lo[:, None] * hi[None, :],
                        hi[:, None] * lo[None, :], hi[:, None] * hi[None, :]])
    prod_hi = corners.max(axis=0)
    prod_lo = corners.min(axis=0)
    square_lo = np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(lo**2, hi**2))
    prod_lo[np.arange(n), np.arange(n)] = square_lo
    quad = np.sum(np.where(A > 0, A * prod_hi, A * prod_lo), axis=(1, 2))
    lin = 2.0 * np.sum(np.where(b > 0, b * hi, b * lo), axis=1)
    bound = quad + lin + c
    if n <= 10:
        vertices = np.array(np.meshgrid(*[(lo[j], hi[j]) for j in range(n)],
                                        indexing="ij")).reshape(n, -1).T
        phi = np.hstack([vertices, np.ones((vertices.shape[0], 1))])
        at_vertices = np.einsum("vi,mij,vj->mv", phi, Q, phi).max(axis=1)
        eig_min = np.linalg.eigvalsh(A)[:, 0] if n else np.zeros(Q.shape[0])
        convex = eig_min >= 0
        bound = np.where(convex, np.minimum(bound, at_vertices), bound)
    scale = np.sum(np.abs(Q), axis=(1, 2)) * max(1.0, float(np.max(np.abs(np.r_[lo, hi]))))**2
    return bound + 16.0 * np.finfo(float).eps * scale


PRUNE_LEVELS = 4
"""Stamp thresholds tried by ``prune``: +inf, then the stamps a quarter, a half and three
quarters of the way from the newest to the oldest data row."""


def _thresholds(stamps: np.ndarray) -> list[float]:
    """Thresholds τ, newest first: +inf and quantiles of the distinct finite stamps."""
    finite = np.unique(stamps[np.isfinite(stamps)])[::-1]
    picks = [float(finite[int(f * finite.size)]) for f in (0.25, 0.5, 0.75)] \
        if finite.size else []
    return sorted(set([np.inf, *picks][:PRUNE_LEVELS]), reverse=True)


def prune(S, *, solver=None, tol=1e-8) -> int:
    """Drop data rows that are proven redundant, in a way that no later ``forget_before``
    can undo; returns how many.

    Rule: a data row j stamped tⱼ (NaN: +inf, never forgotten) may be dropped only by a proof
    that uses the box, the prior rows and kept rows stamped ≥ tⱼ, since exactly those are
    still stored whenever row j would be. For each threshold τ, newest first, the proof
    rows are R_τ = prior ∪ {kept data rows with t ≥ τ} and the candidates the kept data rows
    with t < τ (disjoint from R_τ). An S-lemma outer box B_τ is proven for {box relaxed by
    tol · d, every row of R_τ relaxed to ≤ tol}; a candidate is dropped if its proven upper
    bound on B_τ (``upper_on_box``) is < 0.

    Why membership is unchanged, after any ``forget_before(t_f)`` and any later rows: take θ
    meeting the box and every stored row within tol' ≤ tol. Let j be a dropped row with
    tⱼ ≥ t_f (older ones are forgotten in both sets). Its proof rows have stamps ≥ τ > tⱼ ≥ t_f,
    so none is forgotten; each was kept here, and any later prune drops a row only by a proof
    from rows with larger stamps still, so by induction from the newest stamp down θ meets
    every proof row within tol. Then θ ∈ B_τ, where row j is < 0. Candidates at a later
    (smaller) τ never include rows used at an earlier one (those have t ≥ τ_earlier > τ).
    """
    p, m = S.n_prior, S.n_constraints
    if m == p:
        return 0
    stamps = np.where(np.isnan(S.rows().t), np.inf, S.rows().t)
    relaxed = _relaxed_copy(S, tol)
    Q, _ = S._live()
    dropped = np.zeros(m, dtype=bool)
    for tau in _thresholds(stamps[p:]):
        candidate = np.zeros(m, dtype=bool)
        candidate[p:] = (stamps[p:] < tau) & ~dropped[p:]
        if not candidate.any():
            continue
        proof_set = relaxed.copy()
        proof_set._drop(candidate | dropped)
        bound = outer_bound(proof_set, solver=solver, box=True)
        if bound.empty or bound.lower is None:
            continue  # an empty relaxed set: nothing is claimed redundant
        lo, hi = S.to_coordinates(bound.lower), S.to_coordinates(bound.upper)
        redundant = np.zeros(m, dtype=bool)
        redundant[candidate] = upper_on_box(Q[candidate], lo, hi) < 0
        dropped |= redundant
    count = int(np.count_nonzero(dropped))
    if count:
        S._drop(dropped)
    return count


def _relaxed_copy(S, tol):
    """The set with every row relaxed by ``tol`` (normalised) and the box by tol · d, in the
    same stored coordinates (same scale and origin). Built as ``type(S)``: this module sits
    below the set classes and does not import them."""
    d = S.scale
    relaxed = type(S)(S.lower - tol * d, S.upper + tol * d, scale=d, origin=S.origin)
    rows = S.rows()
    Q = rows.Q.copy()
    Q[:, -1, -1] -= tol
    relaxed._load_rows(type(rows)(Q, rows.rho, rows.kind, rows.t, rows.tag), S.n_prior)
    return relaxed
