"""Selection on a QuadraticSet: deepest point and projection, certified.

Both work in the set's stored coordinates x = (θ − o)/d (``QuadraticSet.to_coordinates``) and
combine two loops:

* **Constraint generation** (as for polytopes, ``_working_set.py``): the convex subproblem is
  posed on a working set of the rows tightest at the current point; at its solution every
  stored row is evaluated exactly (one matrix–vector product) and violated rows join the
  working set, until none does.
* **Convex–concave procedure** for nonconvex rows: around the current point x_c a row
  (x_c+δ)ᵀA(x_c+δ) + 2bᵀ(x_c+δ) + c = δᵀAδ + 2(Ax_c+b)ᵀδ + g(x_c) is replaced by the same with
  A⁺ (A without its negative eigen-part) in place of A. Since −δᵀA⁻δ ≤ 0 this overestimates
  the row everywhere and is exact at δ = 0: a convex inner restriction whose feasible points
  are feasible for the exact row, and which contains x_c. Re-centring at each answer makes the
  minimum slack non-decreasing (deepest point) or the distance non-increasing (projection).

For convex rows A⁺ = A, the subproblem is the problem itself, and one pass is globally
optimal. The subproblems are solved by the dense barrier method of ``_barrier.py``; its start
and its stopping target do not depend on how tight the start point is (a start on the boundary
of a row, where every value is 0, used to make t₀ = n/1e-300), and a solve that did not end
centred is repeated from the point it reached.

Every returned θ is certified by ``S.certify(θ, tol)`` on θ itself. ``infeasible`` is returned
only with a verified S-lemma certificate (``quadratic_bounds.outer_bound``, on the working-set
rows first: any subset of the rows gives a valid proof); the barrier's gap is never a proof of
emptiness. Without a point and without a proof the answer is ``undecided``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from .._validate import theta_vector, tolerance
from ..errors import SolverBackendError, UnknownSolverError
from ..solution import Solution, Status
from . import _barrier
from ._working_set import MAX_ADD, initial_working_set, trim
from .quadratic_sqp import deepest_sqp

SOLVERS = ("newton",)
"""Backends of the quadratic subproblems (the dense barrier method)."""

MAX_CCP = 60
MAX_ROUNDS = 50
MAX_STARTS = 6
REL_TOL = 1e-10
"""Relative accuracy of each convex subproblem (barrier gap / magnitude of the objective)."""
START_FLOOR = 1e-8
"""The deepest-point start s₀ lies at least START_FLOOR·(1 + ‖x‖²)/2 below the tightest slack
(normalised units): on a row's boundary the values are 0 and give no scale of their own. The
gap target is REL_TOL times the larger of that spread and |s| at the end."""
OPTIMAL_GAP = 1e-6
"""A convex subproblem's answer counts as the global optimum (no further starts) only with a
duality gap below this fraction of its slack (or 1e-3·tol)."""
INTERIOR = 1e-6
"""A start point is pulled this fraction of the box width inside the box."""


def _check_solver(solver) -> str:
    if solver is None or solver == "newton":
        return "newton"
    raise UnknownSolverError(
        f"unknown solver {solver!r} for quadratic sets; available: {', '.join(SOLVERS)}"
    )


@dataclass
class _Stats:
    n_solves: int = 0
    iterations: int = 0
    solve_time: float = 0.0


class _Geometry:
    """The set in scaled coordinates, with the exact all-row evaluation."""

    def __init__(self, S, margin: float = 0.0):
        self.S = S
        self.d = S.scale
        self.lo = S.to_coordinates(S.lower)
        self.hi = S.to_coordinates(S.upper)
        self.Q, self.kind = S._live()
        if margin > 0:
            # every row tightened to φ̃ᵀ(Q̂ + m I)φ̃ ≤ 0, i.e. v(x) ≤ −m (1 + |x|²): a margin on
            # the Rayleigh quotient of the homogeneous row, the same at every scale of θ. The
            # shift only raises eigenvalues, so a convex row stays convex.
            self.Q = self.Q + margin * np.eye(S.n + 1)
        self.flat = self.Q.reshape(self.Q.shape[0], (S.n + 1) ** 2)
        self.m = self.Q.shape[0]
        self.n = S.n
        self._plus = self._plus_ready = self._plus_modified = None

    def values(self, x):
        phi = np.append(x, 1.0)
        return self.S._rowdot(self.flat, np.outer(phi, phi).ravel())

    def interior(self, x):
        margin = INTERIOR * (self.hi - self.lo)
        return np.clip(x, self.lo + margin, self.hi - margin)

    def plus(self, rows):
        """A⁺ of the rows (A without its negative eigen-part), computed once per row."""
        if self._plus is None:
            self._plus = np.empty((self.m, self.n, self.n))
            self._plus_ready = np.zeros(self.m, dtype=bool)
            self._plus_modified = np.zeros(self.m, dtype=bool)
        todo = rows[~self._plus_ready[rows]]
        if todo.size:
            A_new = self.Q[todo, :-1, :-1]
            P_new = A_new.copy()
            maybe = np.flatnonzero(self.kind[todo] >= 2)  # degenerate or nonconvex: λ < 0?
            if maybe.size:
                lam, V = np.linalg.eigh(A_new[maybe])
                negative = np.minimum(lam, 0.0)
                has = np.any(negative < 0, axis=1)
                P_new[maybe] = A_new[maybe] - np.einsum("kij,kj,klj->kil", V, negative, V)
                self._plus_modified[todo[maybe]] = has
            self._plus[todo] = P_new
            self._plus_ready[todo] = True
        return self._plus[rows]

    def restricted(self, rows, x, vals):
        """(P, q, r, restricted?) of the rows' convex restrictions around x (see the module).

        A⁺ does not depend on x: it is computed once per row (the first time the row enters a
        working set) and kept for the rest of the call, which re-centres many times."""
        A = self.Q[rows, :-1, :-1]
        b = self.Q[rows, :-1, -1]
        plus = self.plus(rows)
        q = np.einsum("kij,j->ki", A, x) + b
        return (plus, q, vals[rows].copy(),
                bool(self._plus_modified[rows].any()))


SQP_MIN_SLACK = 1e-4
"""The SQP's answer is kept only at a slack of at least this (normalised units): DAQP solves
its QPs to 1e-9 in the rows' units, which left answers about 1e-11 short of the optimum, too
much on thinner sets (tests/test_sqp_review.py); there the procedure finishes from its point."""
INEXACT = 1e-3
"""Gap target of a nonconvex step, relative to the last gain of the procedure (see
``_deepest_from``)."""
EXTRAPOLATE_MIN, EXTRAPOLATE_MAX = 0.05, 0.95
"""Ratios of successive gains of the convex–concave procedure between which a jump along the
last step is tried (see ``_deepest_from``)."""


def _warm_start(n, r, ws, warm, gain, spread):
    """(z, λ) to start a subproblem from the previous answer: δ = 0 (the new centre), s just
    below the tightest row (by the last gain of the procedure: about what is still to be won)
    and the previous multipliers of the rows that stay (0 for new rows)."""
    rows, lam_prev = warm
    lam0 = np.zeros(ws.size)
    pos = np.minimum(np.searchsorted(ws, rows), ws.size - 1)
    present = ws[pos] == rows
    lam0[pos[present]] = lam_prev[present]
    margin = min(max(gain, 1e-6 * spread), 0.5 * spread)
    return np.append(np.zeros(n), float(np.min(-r)) - margin), lam0


def _deepest_from(geo: _Geometry, x0, hint, stats: _Stats, tol):
    """Convex–concave procedure with constraint generation from x0 (strictly inside the box).

    Returns (x, exact values at x, working set, optimal) where ``optimal`` says the last
    subproblem was the problem itself on its working set (convex rows) and was solved to its
    gap target with every centring step finished: x is then the global optimum, up to that
    target. It decides only when to stop trying starts, never emptiness.
    """
    n = geo.n
    x = x0
    vals = geo.values(x)
    ws = initial_working_set(-vals, hint)
    slack = -float(np.max(vals))
    optimal = False
    c = np.zeros(n + 1)
    c[n] = -1.0
    warm = None  # (rows, multipliers) of the last primal–dual answer
    gain = np.inf
    for _ in range(MAX_CCP):
        for _ in range(MAX_ROUNDS):
            P, q, r, modified = geo.restricted(ws, x, vals)
            spread = max(float(np.max(np.abs(r))), START_FLOOR * (1.0 + float(x @ x)))
            s0 = float(np.min(-r)) - 0.5 * spread
            z0 = np.append(np.zeros(n), s0)
            # t₀ centres the start along s: there ∂/∂s of the barrier, Σ 1/(−rᵢ − s₀), equals t
            t0 = float(np.sum(1.0 / (-r - s0)))
            # While the procedure still gains much per step, a subproblem solved to a gap
            # of INEXACT times the last gain moves about as far as an exact one; the exact
            # all-row slack decides progress either way, and near the end (small gains) the
            # target is REL_TOL again. A convex problem (one pass) is always solved exactly.
            gap_tol = REL_TOL * spread
            if modified and np.isfinite(gain):
                gap_tol = max(gap_tol, INEXACT * gain)
            started = time.perf_counter()
            out = _barrier.solve(c, None, P, q, r, np.ones(r.shape[0]), geo.lo - x, geo.hi - x,
                                 z0, gap_tol=gap_tol, gap_rel=REL_TOL, t0=t0,
                                 warm=None if warm is None
                                 else _warm_start(n, r, ws, warm, gain, spread))
            # the next subproblem starts from this one's multipliers (primal–dual answers)
            warm = (ws, out.lam) if isinstance(out, _barrier.PrimalDualResult) else None
            stats.solve_time += time.perf_counter() - started
            stats.n_solves += 1
            stats.iterations += out.newton_steps
            x_new = x + out.z[:n]
            s_ws = float(out.z[n])
            vals_new = geo.values(x_new)
            short = -vals_new < s_ws - max(tol * 1e-3, 4.0 * out.gap)
            short[ws] = False  # a mask, not setdiff1d: at 50,000 rows most may be short
            fresh = np.flatnonzero(short)
            if fresh.size == 0:
                break
            if fresh.size > MAX_ADD:
                fresh = fresh[np.argpartition(vals_new[fresh], -MAX_ADD)[-MAX_ADD:]]
            ws = np.union1d(ws, fresh)
        # The gap target is relative to the start's values, which are huge far from the set:
        # a converged solve from there bounds the optimum only loosely, so it is the global
        # answer only when its gap is also small against the slack it found.
        optimal = (not modified and out.converged
                   and out.gap <= max(1e-3 * tol, OPTIMAL_GAP * abs(s_ws)))
        new_slack = -float(np.max(vals_new))
        if new_slack < slack:  # round-off floor: the previous point is as good
            break
        previous_gain, gain = gain, new_slack - slack
        x_old = x
        x, vals, slack = x_new, vals_new, new_slack
        ratio = gain / previous_gain
        if EXTRAPOLATE_MIN < ratio < EXTRAPOLATE_MAX:
            # The procedure crawls (linear convergence, steps shrinking by `ratio`): try the
            # sum of the geometric series of the remaining steps. The jump is kept only when
            # the exact minimum slack over all rows is larger there, so the slack still never
            # decreases, and the next restriction is built around the point the jump reached.
            x_try = geo.interior(x + (ratio / (1.0 - ratio)) * (x - x_old))
            vals_try = geo.values(x_try)
            slack_try = -float(np.max(vals_try))
            if slack_try > slack:
                gain += slack_try - slack
                x, vals, slack = x_try, vals_try, slack_try
        # an unfinished solve (stopped at round-off, or far from the set, where the shifted
        # data lose digits) is repeated around the new point, as the convex–concave procedure
        # itself is
        if optimal or gain <= 1e-9 * max(abs(slack), 1e-300):
            break
    return x, vals, ws, optimal


def _halton(k: int, n: int) -> np.ndarray:
    """The k-th point of the n-dimensional Halton sequence in (0, 1)ⁿ: deterministic starts."""
    primes = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37)
    point = np.empty(n)
    for j in range(n):
        base, f, i, v = primes[j % len(primes)], 1.0, k, 0.0
        while i > 0:
            f /= base
            v += f * (i % base)
            i //= base
        point[j] = v
    return point


WIDE = 1e3
"""A box side [lo, hi] (scaled, lo ≥ 0) is *wide* when hi > WIDE · max(lo, FLOOR · hi), so every
side starting at 0 is: starts are then also spread geometrically along it (mixed scales,
θ₁ ∈ [5e-6, 1e4])."""
FLOOR = 1e-9
"""A wide side with lower bound ≤ 0 is spread geometrically from this fraction of its upper
bound."""


def _geometric_sides(lo, hi):
    """(wide?, geometric lower end) per coordinate of the scaled box."""
    floor = np.maximum(lo, FLOOR * hi)
    return (lo >= 0) & (hi > WIDE * floor), floor


def _starts(geo: _Geometry, previous, nonconvex: bool):
    """Start points of the convex–concave procedure: the previous point, the box centre and,
    for nonconvex rows, spread points. On wide sides half the spread points, and one more
    centre, are geometric, so that a feasible region a few decades below the upper bound is
    not left to luck: uniform points in [5e-6, 1e4] almost never fall below 1. Generated one
    at a time: an event usually ends at the first."""
    if previous is not None:
        yield geo.interior(geo.S.to_coordinates(previous))
    centre = 0.5 * (geo.lo + geo.hi)
    yield centre
    if not nonconvex:
        return
    wide, floor = _geometric_sides(geo.lo, geo.hi)
    if np.any(wide):
        yield geo.interior(np.where(wide, np.sqrt(floor * geo.hi), centre))
    for k in range(1, MAX_STARTS):
        h = _halton(k, geo.n)
        linear = geo.lo + (geo.hi - geo.lo) * h
        if k % 2 == 0 and np.any(wide):
            linear = np.where(wide, floor * (geo.hi / floor) ** h, linear)
        yield geo.interior(linear)


def deepest_point(S, *, solver=None, previous=None, working_set=None, tol=1e-8,
                  margin: float = 0.0) -> Solution:
    """See QuadraticSet.deepest_point; ``margin`` > 0 works on the tightened rows of
    _Geometry (used by ``project``), and ``figure`` is then the slack beyond that margin. The
    returned θ is certified against the set's own rows (not the tightened ones)."""
    started = time.perf_counter()
    name = _check_solver(solver)
    geo = _Geometry(S, margin)
    if geo.m == 0:
        theta = S.from_coordinates(0.5 * (geo.lo + geo.hi))
        check = S.certify(theta, tol)
        return Solution(Status.OPTIMAL if check.certified else Status.OPTIMAL_INACCURATE,
                        theta, float("inf"), "slack", "none", certified=check.certified,
                        max_violation=check.max_violation,
                        total_time=time.perf_counter() - started)
    nonconvex = bool(np.any(geo.kind == 3))
    starts = _starts(geo, previous, nonconvex)
    stats = _Stats()
    best = None
    answered = []
    for k, x0 in enumerate(starts):
        hint = working_set if k == 0 else None
        if k == 0 and not nonconvex:
            # convex rows: the SQP (quadratic_sqp) converges to the global optimum as well,
            # faster; kept when it converged inside the set, otherwise the procedure goes on
            # from the better of its point and the start, as before. Not for nonconvex rows:
            # there the SQP's trust region creeps where the procedure's restrictions jump
            # across the box, and the local optima they reach differ (on the spacecraft's
            # nearly flat valleys, slack about 1 over decades of θ₂, the default run's
            # elevation controller then failed the specification: docs/engine.md §6)
            x, vals, ws, converged = deepest_sqp(geo, x0, hint, stats, tol)
            slack = -float(np.max(vals))
            if stats.n_solves:
                answered = ["daqp"]  # the SQP's QPs (Solution.solver names who answered)
            if converged and slack >= SQP_MIN_SLACK:
                best = (x, slack, ws, vals)
                break
            if slack > -float(np.max(geo.values(x0))):
                x0, hint = geo.interior(x), ws
        x, vals, ws, optimal = _deepest_from(geo, x0, hint, stats, tol)
        if name not in answered:
            answered.append(name)
        slack = -float(np.max(vals))
        if best is None or slack > best[1]:
            best = (x, slack, ws, vals)
        if slack >= 0 or optimal:
            break  # a point inside, or the global answer of a convex problem
    x, slack, ws, vals = best
    # a point on a box face (the SQP's may be) maps back to θ = o + d·x, which can round one
    # ulp outside the box: θ is moved onto it (and certified as it is returned)
    theta = np.minimum(np.maximum(S.from_coordinates(x), S.lower), S.upper)
    common = dict(solver="+".join(answered), solve_time=stats.solve_time,
                  iterations=stats.iterations, n_solves=stats.n_solves)
    check = S.certify(theta, tol)
    if check.certified:
        message = "local optimum of the convex–concave procedure (nonconvex rows)" \
            if nonconvex else ""
        return Solution(Status.OPTIMAL, theta, slack, "slack", certified=True,
                        max_violation=check.max_violation,
                        working_set=trim(ws, -vals),
                        total_time=time.perf_counter() - started, message=message, **common)
    proof = _emptiness_proof(S, ws)
    if proof is not None:
        return Solution(Status.INFEASIBLE, None, -proof, "slack", working_set=ws,
                        total_time=time.perf_counter() - started,
                        message="empty: S-lemma certificate verified in NumPy (λ_min = "
                                f"{proof:.3g} > its rounding bound)", **common)
    if slack >= -tol:
        # inside up to tol as computed, but not within the rounding bound: a point, not ok
        return Solution(Status.OPTIMAL_INACCURATE, theta, slack, "slack", certified=False,
                        max_violation=check.max_violation,
                        working_set=trim(ws, -geo.values(x)),
                        total_time=time.perf_counter() - started,
                        message="point found but not certified (max violation "
                                f"{check.max_violation:.3g} > tol {tol:g})", **common)
    return Solution(Status.UNDECIDED, None, slack, "slack", working_set=ws,
                    total_time=time.perf_counter() - started,
                    message=f"no point of the set found (best minimum slack {slack:.3g}) and "
                            "no S-lemma certificate of emptiness", **common)


def _emptiness_proof(S, ws):
    """λ_min > 0 of a verified S-lemma certificate (working-set rows first, then the tightest
    rows of the set), or None when there is none or no SDP solver is usable."""
    from .quadratic_bounds import outer_bound

    candidates = [np.asarray(ws, dtype=np.int64)]
    if candidates[0].size < S.n_constraints:
        candidates.append(None)
    for rows in candidates:
        try:
            bound = outer_bound(S, rows=rows)
        except (ImportError, SolverBackendError):
            return None  # no proof available: the caller reports an honest non-optimal status
        if bound.empty:
            return bound.certificate_margin
    return None


def project(S, theta, *, solver=None, tol=1e-8, margin: float = 0.0) -> Solution:
    """Nearest point to θ (scaled units) of the set with every row tightened by ``margin``
    (see _Geometry): 0 is the plain projection, which lands on the boundary, where the next
    streamed row (a slightly larger running integral) falsifies it again at once."""
    started = time.perf_counter()
    name = _check_solver(solver)
    margin = tolerance(margin, "margin")
    tol = tolerance(tol)
    point = theta_vector(theta, S.n)
    geo = _Geometry(S, margin)
    if np.max(geo.values(S.to_coordinates(point)), initial=-np.inf) <= 0:
        check = S.certify(point, tol)
        if check.certified:
            return Solution(Status.OPTIMAL, point, 0.0, "distance", "none", certified=True,
                            max_violation=check.max_violation,
                            total_time=time.perf_counter() - started)
    deep = deepest_point(S, previous=point, tol=tol, margin=margin)
    if margin > 0 and (not deep.ok or deep.figure <= 0):
        # the tightened set has no interior point (it may be empty while the set is not):
        # the plain projection then decides, with its own emptiness proof
        plain = project(S, point, solver=solver, tol=tol)
        note = f"margin {margin:g} infeasible, plain projection used"
        return dataclasses.replace(plain, message=f"{plain.message}; {note}" if plain.message
                                   else note)
    if deep.status == Status.INFEASIBLE:
        return Solution(Status.INFEASIBLE, None, float("nan"), "distance", name,
                        total_time=time.perf_counter() - started, message=deep.message)
    if deep.ok and deep.figure <= 0:
        return _not_nearest(S, point, deep, name, started,
                            "the set has no interior point to start the projection from", tol)
    if not deep.ok:
        return Solution(Status.UNDECIDED, None, float("nan"), "distance", name,
                        total_time=time.perf_counter() - started,
                        message="no strictly interior point found to start from, and no "
                                f"proof of emptiness ({deep.status}: {deep.message})")
    n = geo.n
    target = S.to_coordinates(point)
    # The barrier needs a start strictly inside the box too; the deepest point maximises the row
    # slacks and may sit on a box face (e.g. θ₂ = 0), so move it inward by a hair and re-check.
    inset = 1e-9 * (geo.hi - geo.lo)
    x = np.clip(S.to_coordinates(deep.theta), geo.lo + inset, geo.hi - inset)
    vals = geo.values(x)
    if np.max(vals, initial=-np.inf) >= 0:
        return _not_nearest(S, point, deep, name, started,
                            "the deepest point lies on the box and no interior start exists",
                            tol)
    ws = initial_working_set(-vals, deep.working_set)
    stats = _Stats(n_solves=deep.n_solves, iterations=deep.iterations,
                   solve_time=deep.solve_time)
    distance2 = float(np.sum((x - target) ** 2))
    for _ in range(MAX_CCP):
        for _ in range(MAX_ROUNDS):
            P, q, r, modified = geo.restricted(ws, x, vals)
            # minimise ‖x + δ − target‖² = δᵀδ + 2(x − target)ᵀδ + const
            c = 2.0 * (x - target)
            H = 2.0 * np.eye(n)
            started_solve = time.perf_counter()
            try:
                out = _barrier.solve(c, H, P, q, r, None, geo.lo - x, geo.hi - x, np.zeros(n),
                                     gap_tol=REL_TOL * max(distance2, 1e-300),
                                     t0=(r.shape[0] + 2 * n) / max(distance2, 1e-300))
            except ValueError:  # x reached a box face: no strictly interior restart from it
                x_new, vals_new = x, vals
                break
            stats.solve_time += time.perf_counter() - started_solve
            stats.n_solves += 1
            stats.iterations += out.newton_steps
            x_new = x + out.z
            vals_new = geo.values(x_new)
            fresh = np.setdiff1d(np.flatnonzero(vals_new >= 0), ws, assume_unique=True)
            if fresh.size == 0:
                break
            if fresh.size > MAX_ADD:
                fresh = fresh[np.argpartition(vals_new[fresh], -MAX_ADD)[-MAX_ADD:]]
            ws = np.union1d(ws, fresh)
        new_distance2 = float(np.sum((x_new - target) ** 2))
        if np.max(vals_new) > 0 or new_distance2 > distance2:
            break  # round-off floor: keep the last certified point
        gain = distance2 - new_distance2
        x, vals, distance2 = x_new, vals_new, new_distance2
        if not modified or gain <= 1e-9 * distance2:
            break
    theta_out = S.from_coordinates(x)
    check = S.certify(theta_out, tol)
    status = Status.OPTIMAL if check.certified else Status.OPTIMAL_INACCURATE
    return Solution(status, theta_out, float(np.sqrt(distance2)), "distance", name,
                    solve_time=stats.solve_time, iterations=stats.iterations,
                    n_solves=stats.n_solves, certified=check.certified,
                    max_violation=check.max_violation, working_set=trim(ws, -vals),
                    total_time=time.perf_counter() - started,
                    message="local (convex–concave procedure)" if np.any(geo.kind == 3) else "")


def _not_nearest(S, point, deep, name, started, why, tol) -> Solution:
    """The certified deepest point in place of the projection, when the barrier has no
    strictly interior start (a set with empty interior): a point of the set, certified on
    itself, but not proven nearest, hence ``optimal_inaccurate``."""
    check = S.certify(deep.theta, tol)
    distance = float(np.linalg.norm(S.to_coordinates(deep.theta) - S.to_coordinates(point)))
    return Solution(Status.OPTIMAL_INACCURATE, deep.theta, distance, "distance", name,
                    solve_time=deep.solve_time, iterations=deep.iterations,
                    n_solves=deep.n_solves, certified=check.certified,
                    max_violation=check.max_violation, working_set=deep.working_set,
                    total_time=time.perf_counter() - started,
                    message=f"{why}: the certified deepest point is returned (a point of the "
                            "set, not proven nearest)")
