"""Outer bounds of a QuadraticSet by the S-lemma (Shor SDP relaxation), verified exactly.

Coordinates: u = (θ/d − c)/w ∈ [−1, 1]ⁿ on the box (c, w its centre and half-width in scaled
units), ψ = (u, 1). Each stored row is ψᵀQᵢψ ≤ 0 and each box side ψᵀBⱼψ = uⱼ² − 1 ≤ 0.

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

from ..errors import SolverBackendError, UnknownSolverError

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
    d = S.scale
    lo, hi = S.lower / d, S.upper / d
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
            raise ValueError(f"rows must index stored rows 0..{m - 1}")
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
        d = S.scale
        lower = np.maximum((centre + half * u_lo) * d, S.lower)
        upper = np.minimum((centre + half * u_hi) * d, S.upper)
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


def prune(S, *, solver=None, tol=1e-8) -> int:
    """Drop data rows that hold strictly on a proven outer box of the set relaxed by ``tol``.

    Soundness: the box B is proven (S-lemma) for {box + tol, every row ≤ tol}. A candidate row
    is dropped only if it is also < 0 on a second box B' proven for the same relaxed set built
    from the *kept* rows alone. Then any θ meeting the kept rows and the box within tol' ≤ tol
    lies in B', where the dropped rows hold: ``contains(θ, tol')`` is unchanged.
    """
    p, m = S.n_prior, S.n_constraints
    if m == p:
        return 0
    relaxed = _relaxed_copy(S, tol)
    first = outer_bound(relaxed, solver=solver, box=True)
    if first.empty or first.lower is None:
        return 0  # nothing can be proven redundant on an empty set
    d = S.scale
    Q, _ = S._live()
    candidate = np.zeros(m, dtype=bool)
    candidate[p:] = upper_on_box(Q[p:], first.lower / d, first.upper / d) < 0
    if not candidate.any():
        return 0
    kept = relaxed.copy()
    kept._drop(candidate)
    second = outer_bound(kept, solver=solver, box=True)
    if second.empty or second.lower is None:
        return 0
    verified = np.zeros(m, dtype=bool)
    verified[candidate] = upper_on_box(Q[candidate], second.lower / d, second.upper / d) < 0
    dropped = int(np.count_nonzero(verified))
    if dropped:
        S._drop(verified)
    return dropped


def _relaxed_copy(S, tol):
    """The set with every row relaxed by ``tol`` (normalised) and the box by tol · d."""
    from ..sets.quadratic import QuadraticSet

    d = S.scale
    relaxed = QuadraticSet(S.lower - tol * d, S.upper + tol * d, scale=d)
    rows = S.rows()
    Q = rows.Q.copy()
    Q[:, -1, -1] -= tol
    relaxed._load_rows(type(rows)(Q, rows.rho, rows.kind, rows.t, rows.tag), S.n_prior)
    return relaxed
