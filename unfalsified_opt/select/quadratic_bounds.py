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


def _candidate_rounds(stamps: np.ndarray, p: int, dropped: np.ndarray):
    """For each forgetting threshold τ, the data rows (after the ``p`` prior rows) stamped
    before τ and not dropped yet; ``dropped`` is read afresh each round, as the caller updates
    it."""
    for tau in _thresholds(stamps[p:]):
        candidate = np.zeros(stamps.size, dtype=bool)
        candidate[p:] = (stamps[p:] < tau) & ~dropped[p:]
        if candidate.any():
            yield tau, candidate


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
    # contains(θ, tol′) compares *computed* values: the exact value of a row it accepts may
    # exceed tol′ by the rounding bound r(θ) ≤ r on the relaxed box, so the proof rows are
    # relaxed by tol + r, and a dropped row must be below −r on the proven box (its computed
    # value then stays negative there); ``prune_box`` argues the same way
    lo_x, hi_x = S.to_coordinates(S.lower) - tol, S.to_coordinates(S.upper) + tol
    relaxed = _relaxed_copy(S, tol, tol + _rounding_on_box(S.n, lo_x, hi_x))
    Q, _ = S._live()
    dropped = np.zeros(m, dtype=bool)
    for _tau, candidate in _candidate_rounds(stamps, p, dropped):
        proof_set = relaxed.copy()
        proof_set._drop(candidate | dropped)
        bound = outer_bound(proof_set, solver=solver, box=True)
        if bound.empty or bound.lower is None:
            continue  # an empty relaxed set: nothing is claimed redundant
        lo, hi = S.to_coordinates(bound.lower), S.to_coordinates(bound.upper)
        redundant = np.zeros(m, dtype=bool)
        redundant[candidate] = upper_on_box(Q[candidate], lo, hi) \
            < -_rounding_on_box(S.n, lo, hi)
        dropped |= redundant
    count = int(np.count_nonzero(dropped))
    if count:
        S._drop(dropped)
    return count


def _relaxed_copy(S, tol, rows_tol=None):
    """The set with every row relaxed by ``rows_tol`` (normalised; default ``tol``) and the
    box by tol · d (and its rounding), in the same stored coordinates (same scale and origin).
    Built as ``type(S)``: this module sits below the set classes and does not import them."""
    d = S.scale
    pad = tol * d + 4.0 * np.finfo(float).eps * np.maximum(np.abs(S.lower), np.abs(S.upper))
    relaxed = type(S)(S.lower - pad, S.upper + pad, scale=d, origin=S.origin)
    rows = S.rows()
    Q = rows.Q.copy()
    Q[:, -1, -1] -= tol if rows_tol is None else rows_tol
    relaxed._load_rows(type(rows)(Q, rows.rho, rows.kind, rows.t, rows.tag), S.n_prior)
    return relaxed


# ------------------------------------------------------------------ cheap pruning (outer boxes)
BOX_COND = 1e6
"""Convex rows whose scaled A has a condition number above this give no box (their centre and
radius would carry more than BOX_PAD of relative error)."""
BOX_PAD = 1e-6
"""Relative (and, times 1 + |centre|, absolute) padding of every computed ellipsoid box: about
1e3 times the error of the centre and radius computed from a matrix with cond ≤ BOX_COND."""
BOX_PASSES = 3
"""Shrinking passes per threshold: each pass relaxes the rows by tol plus the rounding bound
on the box of the previous pass (smaller boxes round less)."""


def _rounding_on_box(n, lo, hi):
    """``QuadraticSet.rounding_bound`` at the box point farthest from the origin."""
    far = np.maximum(np.abs(lo), np.abs(hi))
    k = n + 1
    return 2.0 * (k * k + 4) * np.finfo(float).eps * (1.0 + float(far @ far))


def _ellipsoids(Q, kind, n):
    """(rows, centre, diag(A⁻¹), ρ) of the well-conditioned convex rows: each
    {x : xᵀAx + 2bᵀx + c ≤ ε} is the ellipsoid (x − x₀)ᵀA(x − x₀) ≤ ρ + ε, x₀ = −A⁻¹b,
    ρ = bᵀA⁻¹b − c, whose box is x₀ ± √((ρ + ε)·diag(A⁻¹))."""
    rows = np.flatnonzero(kind == 1)
    if rows.size == 0:
        return rows, np.zeros((0, n)), np.zeros((0, n)), np.zeros(0)
    A = Q[rows, :n, :n]
    b = Q[rows, :n, n]
    c = Q[rows, n, n]
    eig = np.linalg.eigvalsh(A)
    good = (eig[:, 0] > 0) & (eig[:, -1] <= BOX_COND * eig[:, 0])
    rows, A, b, c = rows[good], A[good], b[good], c[good]
    inverse = np.linalg.inv(A) if rows.size else np.zeros((0, n, n))
    centre = -np.einsum("kij,kj->ki", inverse, b)
    rho = -np.einsum("ki,ki->k", b, centre) - c
    return rows, centre, np.einsum("kii->ki", inverse), rho


def _outer_box(lo, hi, centre, diag, rho, eps_rows):
    """The prior box ∩ the padded boxes of the given ellipsoids relaxed by eps_rows."""
    if centre.shape[0] == 0:
        return lo, hi
    half = np.sqrt(np.maximum(rho + eps_rows, 0.0)[:, None] * diag)
    pad = BOX_PAD * (half + 1.0 + np.abs(centre))
    return (np.maximum(lo, np.max(centre - half - pad, axis=0)),
            np.minimum(hi, np.min(centre + half + pad, axis=0)))


def _upper_on_box_flat(flat, convex, lo, hi, rowdot):
    """``upper_on_box`` for rows given flat ((n+1)² entries each) with their convexity known
    (linear, convex and degenerate rows: the class stored with the row, so no eigenvalues
    here): the same interval bound, and the vertex maximum for convex rows, both as one
    product each."""
    n = lo.shape[0]
    k = n + 1
    lo1, hi1 = np.append(lo, 1.0), np.append(hi, 1.0)
    corners = np.stack([np.outer(lo1, lo1), np.outer(lo1, hi1), np.outer(hi1, lo1),
                        np.outer(hi1, hi1)])
    prod_hi = corners.max(axis=0)
    prod_lo = corners.min(axis=0)
    square_lo = np.where((lo1 <= 0) & (hi1 >= 0), 0.0, np.minimum(lo1**2, hi1**2))
    prod_lo[np.arange(k), np.arange(k)] = square_lo
    bound = rowdot(np.maximum(flat, 0.0), prod_hi.ravel()) \
        + rowdot(np.minimum(flat, 0.0), prod_lo.ravel())
    if n <= 10 and convex.any():
        vertices = np.array(np.meshgrid(*[(lo[j], hi[j]) for j in range(n)],
                                        indexing="ij")).reshape(n, -1).T
        phi = np.hstack([vertices, np.ones((vertices.shape[0], 1))])
        outer = (phi[:, :, None] * phi[:, None, :]).reshape(phi.shape[0], -1)
        rows = flat[convex]
        at_vertices = np.max([rowdot(rows, vertex) for vertex in outer], axis=0)
        bound[convex] = np.minimum(bound[convex], at_vertices)
    scale = np.abs(flat).sum(axis=1) * max(1.0, float(np.max(np.abs(np.r_[lo, hi]))))**2
    return bound + 16.0 * np.finfo(float).eps * scale


def prune_box(S, *, tol=1e-8) -> int:
    """Drop data rows that hold everywhere on an outer box of the set (SPEC §2.4); cheap:
    O(rows) NumPy work, no solver, so it can run at every event. Returns how many.

    The box is the prior box (relaxed by tol and its rounding) intersected with the boxes of
    the convex rows (ellipsoids; the rows relaxed by tol plus the rounding bound on the box,
    so that every θ ``contains`` accepts with any tol′ ≤ tol lies in it, see below), shrunk in
    BOX_PASSES passes. A candidate row is dropped when its proven upper bound on the box
    (``upper_on_box``) is below minus the rounding bound there: its computed value is then
    negative at every such θ, so ``contains(θ, tol′)`` answers the same with or without it.

    Forgetting: as in ``prune``, a row stamped tⱼ is dropped only by a box built from the
    prior rows and kept rows stamped at or after the threshold τ > tⱼ (thresholds: +inf, then
    the stamps a quarter, a half and three quarters of the way from the newest), so no later
    ``forget_before`` removes a proof row while keeping the row it proved redundant.

    Why θ stays in the box: ``contains(θ, tol′)`` means (θ − upper)/d ≤ tol′ as computed and
    every computed row value ≤ tol′. The computed box comparison is off by at most
    2 eps·|value| (accounted for by relaxing the prior box); a row's exact value is then
    ≤ tol′ + r(θ) (``rounding_bound``), and θ in the box of pass k gives r(θ) ≤ r(box_k), so θ
    lies in the ellipsoid relaxed by tol + r(box_k), hence in box_{k+1}. By induction θ lies
    in the last box, where a dropped row's exact value is < −r(box), so its computed one < 0.
    """
    p, m = S.n_prior, S.n_constraints
    if m == p:
        return 0
    n = S.n
    Q, kind = S._live()
    flat = Q.reshape(m, (n + 1) ** 2)
    stamps = S._rows.live("t")
    stamps = np.where(np.isnan(stamps), np.inf, stamps)
    lo = S.to_coordinates(S.lower)
    hi = S.to_coordinates(S.upper)
    slack = tol + 4.0 * np.finfo(float).eps * (1.0 + np.maximum(np.abs(lo), np.abs(hi)))
    lo, hi = lo - slack, hi + slack
    rows, centre, diag, rho = _ellipsoids(Q, kind, n)
    dropped = np.zeros(m, dtype=bool)
    for tau, candidate in _candidate_rounds(stamps, p, dropped):
        proof = (rows < p) | ((stamps[rows] >= tau) & ~dropped[rows])
        b_lo, b_hi = lo, hi
        for _ in range(BOX_PASSES):
            eps_rows = tol + _rounding_on_box(n, b_lo, b_hi)
            b_lo, b_hi = _outer_box(lo, hi, centre[proof], diag[proof], rho[proof], eps_rows)
            if np.any(b_lo > b_hi):
                break  # the relaxed proof rows are empty together: nothing is claimed
        if np.any(b_lo > b_hi):
            continue
        margin = _rounding_on_box(n, b_lo, b_hi)
        index = np.flatnonzero(candidate)
        # linear and strictly convex rows peak at a vertex; "degenerate" ones may carry an
        # eigenvalue of −kind_tol, so they get the interval bound only
        bound = _upper_on_box_flat(flat[index], kind[index] <= 1, b_lo, b_hi, S._rowdot)
        dropped[index[bound < -margin]] = True
    count = int(np.count_nonzero(dropped))
    if count:
        S._drop(dropped)
    return count
