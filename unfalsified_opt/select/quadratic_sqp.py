"""Trust-region SQP for the deepest point of a QuadraticSet: the fast path of an event.

The deepest point minimises F(x) = maxᵢ vᵢ(x) over the box, vᵢ(x) = φᵀQ̂ᵢφ, φ = (x, 1), in the
set's scaled coordinates (``quadratic.py``). Around x each step solves, on a working set W of
rows, the quadratic program in z = (δ, γ)

    minimise  −γ + ½ δᵀBδ   s.t.   gᵢᵀδ + γ ≤ F_W(x) − vᵢ(x)  (i ∈ W),
              lo ≤ x + δ ≤ hi,  |δ|∞ ≤ Δ,

gᵢ = 2(Aᵢx + bᵢ), F_W the maximum over W, γ the gain. z = 0 is feasible, so the predicted gain
γ − ½δᵀBδ is never negative. B = Σλᵢ·2Aᵢ⁺ with the previous QP's multipliers: the rows' own
convex parts (A⁺, A without its negative eigen-part, as in the convex–concave procedure), the
Lagrangian's Hessian where the active rows are convex (Newton-like, quadratic convergence; a
trust-region Sℓ₁QP for a max of smooth functions, Fletcher). A step is taken when F_W falls by
at least ``ACCEPT`` of the predicted gain; the trust radius Δ grows after good steps that
reached it and shrinks after poor ones. Every stored row is evaluated at the point reached
after long steps (``CHECK``) and when the model predicts no more gain; rows at least as tight
as F_W join W (up to ``MAX_ADD`` at a time, the tightest first) and the step goes on with the
grown W. The QPs go to DAQP (dense, active set); the last one is solved exactly on its active
set (``_polish``: with γ's zero curvature DAQP answers by proximal-point iterations, about 1e-6
off).

It is only a fast path, for sets without nonconvex rows (``quadratic.deepest_point``), where
its converged answer is the global optimum as the procedure's is; on nonconvex rows it reaches
other local optima than the convex–concave procedure and is not used (docs/engine.md §6). It
reports whether it converged: the predicted gain below ``PRED_TOL`` of |F| at a point where the
all-row check adds no row. The caller certifies the point on all rows as for any other, and
otherwise goes on with the procedure from the better of the start and the point reached (a
crawl of tiny gains, ``STALL``; a failed QP; the step budget). It decides nothing about
emptiness. On the benchmark's convex events it takes 7–10 QPs and 1.2–1.4 times less CPU than
the procedure's one barrier solve at 5,000 rows, about the same at 50,000, with figures within
4e-11 (``python scripts/quadratic_fast_path.py``).
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import SolverBackendError
from ..solution import Status
from ..solvers import ConvexProblem, get_backend
from ._working_set import _sorted_unique, initial_working_set, kkt_point

MAX_STEPS = 40
MAX_ADD = 64
RADIUS = 0.1
"""The first trust radius, a fraction of 1 + |x|∞ (scaled units)."""
STALL, CRAWL_STEPS = 1e-7, 4
"""Accepted steps that together gain less than STALL·|F| over CRAWL_STEPS steps are a crawl
(a flat valley; the convex–concave procedure stops at a gain of 1e-9·|slack| per step): the
procedure goes on from there."""
POLISH, POLISH_ABS = 1e-4, 1e-6
"""QP answers predicting less than POLISH of |F|, or less than POLISH_ABS (DAQP's own tolerance
is 1e-9 in the units of the rows, about the size of a thin set's slack), are polished on their
active set."""
NEGLIGIBLE = 1e-14
"""Curvature entries below this are round-off (the rows are normalised: ‖Q̂ᵢ‖_F = 1)."""
CHEAP_CHECK = 100_000
"""An all-row check of at most this many multiply-adds (m·(n+1)²) costs less than a QP step
(measured: about 20 µs at 5,000 rows, n = 2, against 50–80 µs per step)."""
CHECK = 1e-2
"""An accepted step that gains more than this fraction of |F| is followed by the all-row check."""
PRED_TOL = 1e-12
"""Converged when the (polished) predicted gain is below this fraction of |F| (or of
1e-8·(1 + |x|²) where F is about 0)."""
ACCEPT, GOOD = 0.1, 0.5
GROW, SHRINK = 4.0, 0.25
"""Ratios of actual to predicted gain: a step is taken above ACCEPT, and the trust radius grows
above GOOD when the step reached it."""


def deepest_sqp(geo, x0: np.ndarray, hint, stats, tol: float):
    """(x, exact values at x, working set, converged) from x0 (inside the box)."""
    n = geo.n
    backend = get_backend("daqp")
    x = np.clip(x0, geo.lo, geo.hi)
    vals = geo.values(x)
    ws = initial_working_set(-vals, hint)
    rows = _Rows(geo, ws, None)
    v_ws = vals[ws]
    F = float(v_ws.max())
    radius = RADIUS * (1.0 + float(np.abs(x).max()))
    q = np.zeros(n + 1)
    q[n] = -1.0
    since = 0
    recent = [F]  # F after each accepted step
    gap = 1
    cheap = geo.flat.size <= CHEAP_CHECK
    for _ in range(MAX_STEPS):
        rows.gradients(x)
        P = rows.curvature()
        b = rows.b
        np.minimum(geo.hi - x, radius, out=b[:n])
        np.minimum(x - geo.lo, radius, out=b[n:2 * n])
        np.subtract(F, v_ws, out=b[2 * n:])
        started = time.perf_counter()
        try:
            raw = backend.solve(ConvexProblem(q=q, A=rows.A, b=b, P=P))
            if raw.status != Status.OPTIMAL and P.any():
                P[:] = 0.0  # the linear model, which DAQP solves as an LP (exact vertices)
                raw = backend.solve(ConvexProblem(q=q, A=rows.A, b=b, P=P))
        except SolverBackendError:
            break  # a fast path only: the convex–concave procedure answers the event
        stats.solve_time += time.perf_counter() - started
        stats.n_solves += 1
        stats.iterations += raw.iterations
        if raw.status != Status.OPTIMAL:
            break
        z = raw.x
        predicted = float(z[n]) - 0.5 * float(z @ P @ z)  # z = 0 is feasible: ≥ 0
        spread = max(abs(F), 1e-8 * (1.0 + float(x @ x)))
        if predicted <= max(POLISH * spread, POLISH_ABS):
            # DAQP's proximal-point answers (P is singular in γ) are about 1e-6 off; the
            # KKT system on their active set gives the exact optimum of the QP
            z = _polish(P, q, rows.A, b, z, raw.duals)
            predicted = float(z[n]) - 0.5 * float(z @ P @ z)
        done = predicted <= PRED_TOL * spread
        check = done
        if not done:
            rows.lam = raw.duals[2 * n:]
            x_new = np.minimum(np.maximum(x + z[:n], geo.lo), geo.hi)
            v_new = rows.values(x_new)
            ratio = (F - float(v_new.max())) / predicted
            step = float(np.abs(z[:n]).max())
            if ratio >= ACCEPT:
                x, v_ws, F = x_new, v_new, float(v_new.max())
                recent.append(F)
                if len(recent) > CRAWL_STEPS and recent[-1 - CRAWL_STEPS] - F <= STALL * spread:
                    break  # accepted steps that together gain next to nothing: a crawl
                if ratio >= GOOD and step >= 0.9 * radius:
                    radius *= GROW
                # a long step may leave the rows the working set stands for: check them all,
                # after every such step while a check costs less than a step, else while
                # checks find something, and then after every second, fourth, ... one
                if predicted > CHECK * spread:
                    since += 1
                    check = since >= gap
            else:  # a poor model: a smaller region
                radius = SHRINK * min(step, radius)
                if radius <= 1e-12 * (1.0 + float(np.abs(x).max())):
                    break  # no step the QP's tolerance can resolve: not converged
        if check:
            # every stored row at x: those at least as tight as the working set's tightest
            # join it, and the model is rebuilt on the grown working set
            vals = geo.values(x)
            near = vals > F - max(tol * 1e-3, 1e-9 * spread)
            near[ws] = False
            fresh = np.flatnonzero(near)
            since = 0
            gap = 1 if fresh.size or cheap else 2 * gap
            if fresh.size:
                if fresh.size > MAX_ADD:
                    fresh = fresh[np.argpartition(vals[fresh], -MAX_ADD)[-MAX_ADD:]]
                old, ws = ws, _sorted_unique(np.concatenate((ws, fresh)))
                rows = _Rows(geo, ws, (old, rows.lam))
                v_ws = vals[ws]
                F = float(v_ws.max())
                recent = [F]  # gains compare on the same rows
            elif done:
                return x, vals, ws, True
    return x, geo.values(x), ws, False


class _Rows:
    """The working set's data for the QPs: gradients, curvature, values, the constraint matrix
    (box rows first, then [gᵢ, 1]), gathered once per working set."""

    def __init__(self, geo, ws, lam):
        n, k = geo.n, ws.size
        self.n = n
        Q = geo.Q[ws]
        self.A2 = 2.0 * Q[:, :n, :n]
        self.b2 = 2.0 * Q[:, :n, n]
        self.flat = geo.flat[ws]
        self.geo, self.ws = geo, ws
        self.A = np.zeros((2 * n + k, n + 1))
        self.A[:n, :n] = np.eye(n)
        self.A[n:2 * n, :n] = -np.eye(n)
        self.A[2 * n:, n] = 1.0
        self.b = np.empty(2 * n + k)
        self.P = np.zeros((n + 1, n + 1))
        # 2Aᵢ⁺: 2Aᵢ itself for linear and convex rows, the others filled (eigen-decomposed)
        # as they get a multiplier
        self.plus = self.A2.reshape(k, n * n).copy()
        self.plus_ready = geo.kind[ws] <= 1
        self.phi = np.ones(n + 1)
        self.lam = None
        if lam is not None:  # the last multipliers of the rows that stay
            old, weights = lam
            self.lam = np.zeros(k)
            pos = np.searchsorted(ws, old)
            self.lam[pos] = weights  # the old rows are a subset of the new working set

    def gradients(self, x):
        """gᵢ = 2(Aᵢx + bᵢ), written into the constraint matrix."""
        np.matmul(self.A2, x, out=self.A[2 * self.n:, :self.n])
        self.A[2 * self.n:, :self.n] += self.b2

    def curvature(self):
        """The QP's Hessian in z = (δ, γ): Σλᵢ·2Aᵢ⁺ with the last multipliers (none before
        the first QP), the rows' own convex parts: positive semidefinite as a sum of such.
        For linear and convex rows (the sets this path serves) it is the Lagrangian's Hessian
        (quadratic convergence); a degenerate row's A⁺ drops only its round-off negative
        eigenvalues, computed for rows with a multiplier, once per event
        (``_Geometry.plus``). (Nonconvex rows, when the path was tried on them: docs/engine.md
        §6 says which Hessians were measured and why none was kept.)"""
        n = self.n
        P = self.P
        if self.lam is None:
            P[:n, :n] = 0.0
        else:
            active = np.flatnonzero(self.lam > 0.0)
            todo = active[~self.plus_ready[active]]
            if todo.size:
                self.plus[todo] = 2.0 * self.geo.plus(self.ws[todo]).reshape(todo.size, n * n)
                self.plus_ready[todo] = True
            H = (self.lam[active] @ self.plus[active]).reshape(n, n)
            H = 0.5 * (H + H.T)
            # A⁺ of a concave row is 0 up to the round-off of its eigen-decomposition, which
            # can be a negative diagonal of 1e-19: not PSD, and DAQP then fails (flag -2)
            P[:n, :n] = H if float(np.abs(H).max()) > NEGLIGIBLE else 0.0
        return P

    def values(self, x):
        """vᵢ(x) of the working-set rows, the same products as ``_Geometry.values``."""
        phi = self.phi
        phi[:-1] = x
        return self.flat @ np.outer(phi, phi).ravel()


def _polish(P, q, A, b, z, duals):
    """The exact optimum of the QP on the rows DAQP reports active (positive multipliers),
    when that KKT point is feasible with non-negative multipliers (``kkt_point``), else z."""
    active = np.flatnonzero(duals > 0.0)
    if active.size == 0 or active.size > z.shape[0]:
        return z
    candidate = kkt_point(P, q, A, b, active)
    return z if candidate is None else candidate
