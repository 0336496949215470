"""A small dense log-barrier interior-point method for convex quadratic constraints.

Solves, for a handful of variables z = (δ, [s]) and tens of rows,

    minimise  cᵀz + ½ zᵀHz   s.t.   δᵀPᵢδ + 2qᵢᵀδ + rᵢ + eᵢ s ≤ 0,   lo < δ < hi,

with every Pᵢ ⪰ 0 (the caller passes convex restrictions), by damped Newton steps on
t·objective − Σ log(slacks), t growing geometrically (Boyd & Vandenberghe §11.3). The Newton
system is (n+1)×(n+1); it is solved after a Jacobi (diagonal) scaling so that coordinates of
very different size (θ₁ ∈ [5e-6, 1e4] next to θ₂ ∈ [0, 1e4]) do not ruin its conditioning; the
Newton direction itself is invariant under such scalings. Everything is vectorised NumPy:
for n ≤ 6 this is faster than any solver call (SPEC §5 anchors).

The start must be strictly feasible; the callers construct one (the slack variable s of the
deepest-point problem makes δ = 0 feasible, and the projection starts from a deep point).
At the end of a centring step at parameter t the duality gap of the convex problem is at most
about (number of barrier terms)/t: ``gap`` reports that bound. A centring step that ends
because the decrement fell below the round-off of the barrier value, or because the line search
made no progress, is *not* centred: the bound does not hold there, and the result says
``converged=False`` (the callers then restart from the point reached, with fresh data).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GROWTH = 16.0
MAX_NEWTON = 400
CENTRING_TOL = 1e-7
"""Newton decrement²/2 at which a centring step stops: the gap bound is then within a factor of
about 1 + 1e-3 of (number of terms)/t, and the caller applies a safety factor of 2 or more."""
ROUNDOFF = 1e-13
"""Decrements below this fraction of |barrier value| are below its round-off: stop there."""


@dataclass
class BarrierResult:
    z: np.ndarray
    gap: float
    newton_steps: int
    converged: bool
    """The gap target was reached with every centring step finished by the Newton-decrement
    test (not stopped by the step cap or a failed line search): only then is ``gap`` a bound."""


def _constraint_values(z, P, q, r, e, n):
    d = z[:n]
    g = np.einsum("i,kij,j->k", d, P, d) + 2.0 * (q @ d) + r
    if e is not None:
        g = g + e * z[n]
    return g


def solve(c, H, P, q, r, e, lo, hi, z0, *, gap_tol: float, t0: float,
          gap_rel: float = 0.0, warm=None):
    """Minimise cᵀz + ½zᵀHz over the rows (P, q, r, e) and the box lo < δ < hi, from z0.

    ``e`` is the coefficient of the last variable s in each row (``None``: no s variable).
    The run stops once the gap bound is at most max(gap_tol, gap_rel·|cᵀz|): a target relative
    to the objective reached, which the caller cannot know before the solve.

    The deepest-point form (H None, every eᵢ = 1, c = −e_s) goes to the primal–dual method
    (``solve_pd``): first from ``warm`` = (z, λ) when given (at most WARM_ITER iterations),
    then from z0; only when neither reaches the gap target does the barrier method run, from
    z0. Other problems (the projection) use the barrier method.
    """
    if H is None and e is not None and np.all(e == 1.0) and np.all(c[:-1] == 0) \
            and c[-1] == -1.0:
        steps = 0
        z0 = _strictly_inside(z0, P, q, r, lo, hi)
        if warm is not None:
            out = solve_pd(c, P, q, r, lo, hi, _strictly_inside(warm[0], P, q, r, lo, hi),
                           warm[1], gap_tol=gap_tol, gap_rel=gap_rel, max_iter=WARM_ITER)
            if out.converged:
                return out
            steps = out.newton_steps
        out = solve_pd(c, P, q, r, lo, hi, z0, gap_tol=gap_tol, gap_rel=gap_rel, t0=t0)
        out.newton_steps += steps
        if out.converged:
            return out
        steps = out.newton_steps
    else:
        steps = 0
    result = _solve_barrier(c, H, P, q, r, e, lo, hi, z0, gap_tol=gap_tol, t0=t0,
                            gap_rel=gap_rel)
    result.newton_steps += steps
    return result


INSET = 1e-9
"""A start δ on a box face (the centre of the convex–concave procedure may reach one to
round-off) is moved this fraction of the box width inside."""


def _strictly_inside(z, P, q, r, lo, hi):
    """z = (δ, s) moved strictly inside the deepest-point subproblem: δ off the box faces by
    INSET of the width, then, if a row no longer holds there, s lowered to as far below the
    tightest row as it was before (s is free, so this always succeeds)."""
    d = z[:-1]
    if np.all(d > lo) and np.all(d < hi):
        return z
    inset = INSET * (hi - lo)
    d = np.minimum(np.maximum(d, lo + inset), hi - inset)
    tightest = float(np.min(-(np.einsum("i,kij,j->k", d, P, d) + 2.0 * (q @ d) + r)))
    s = float(z[-1])
    if not s < tightest:
        s = tightest - (float(np.min(-r)) - s)
    return np.append(d, s)


def _solve_barrier(c, H, P, q, r, e, lo, hi, z0, *, gap_tol: float, t0: float,
                   gap_rel: float = 0.0) -> BarrierResult:
    """The log-barrier method of the module docstring."""
    n = lo.shape[0]
    dim = z0.shape[0]
    n_terms = r.shape[0] + 2 * n
    z = z0.copy()
    t = t0
    steps = 0
    twoP = 2.0 * P

    def barrier(zz):
        g = _constraint_values(zz, P, q, r, e, n)
        d = zz[:n]
        up, down = hi - d, d - lo
        if np.any(g >= 0) or np.any(up <= 0) or np.any(down <= 0):
            return np.inf, g, up, down
        obj = c @ zz + (0.5 * zz @ H @ zz if H is not None else 0.0)
        return (t * obj - np.sum(np.log(-g)) - np.sum(np.log(up)) - np.sum(np.log(down)),
                g, up, down)

    value, g, up, down = barrier(z)
    if not np.isfinite(value):
        raise ValueError("barrier start is not strictly feasible")
    clean = True
    while True:
        centred = False
        for _ in range(MAX_NEWTON):
            d = z[:n]
            grad_rows = np.zeros((r.shape[0], dim))
            grad_rows[:, :n] = np.einsum("kij,j->ki", twoP, d) + 2.0 * q
            if e is not None:
                grad_rows[:, n] = e
            inv = -1.0 / g  # positive
            grad = t * (c + (H @ z if H is not None else 0.0)) + grad_rows.T @ inv
            grad[:n] += 1.0 / up - 1.0 / down
            hess = (grad_rows * (inv**2)[:, None]).T @ grad_rows
            hess[:n, :n] += np.einsum("k,kij->ij", inv, twoP)
            hess[np.arange(n), np.arange(n)] += 1.0 / up**2 + 1.0 / down**2
            if H is not None:
                hess += t * H
            scaling = 1.0 / np.sqrt(np.maximum(np.diag(hess), 1e-300))
            try:
                y = np.linalg.solve(hess * scaling[:, None] * scaling[None, :], -grad * scaling)
            except np.linalg.LinAlgError:
                y = np.linalg.lstsq(hess * scaling[:, None] * scaling[None, :],
                                    -grad * scaling, rcond=None)[0]
            step = y * scaling
            decrement = -grad @ step
            steps += 1
            if decrement <= 2.0 * CENTRING_TOL:
                centred = True
                break
            if decrement <= ROUNDOFF * abs(value):
                break  # below the round-off of the barrier value: stuck, not centred
            alpha = 1.0
            for _ in range(80):
                trial = z + alpha * step
                new_value, new_g, new_up, new_down = barrier(trial)
                if new_value <= value - 0.25 * alpha * decrement:
                    break
                alpha *= 0.5
            else:
                break  # no progress possible at this t: round-off floor
            z, value, g, up, down = trial, new_value, new_g, new_up, new_down
        clean = clean and centred
        target = max(gap_tol, gap_rel * abs(float(c @ z)))
        if n_terms / t <= target or steps >= MAX_NEWTON:
            return BarrierResult(z, n_terms / t, steps, clean and n_terms / t <= target)
        t *= GROWTH
        value, g, up, down = barrier(z)


# ---------------------------------------------------------------------------------------------
# Primal–dual interior point (Boyd & Vandenberghe §11.7) for the same problems
# ---------------------------------------------------------------------------------------------
PD_MU = 10.0
"""Centring parameter: each iteration aims at the central point of surrogate gap η/PD_MU."""
PD_MAX_ITER = 100
PD_DUAL_TOL = 1e-9
WARM_ITER = 30
"""Iterations a warm-started primal–dual solve may take before it is started again from cold."""
PD_BETA = 0.5


@dataclass
class PrimalDualResult:
    z: np.ndarray
    lam: np.ndarray
    """Multipliers of the rows (the box's are not returned)."""
    gap: float
    """The surrogate duality gap η = −fᵀλ at z, with the dual residual below PD_DUAL_TOL
    (``solve_pd``): objective(z) − optimum ≤ η up to residual × distance, for convex rows."""
    newton_steps: int
    converged: bool


def _longest(lam, d_lam) -> float:
    """The longest step in [0, 1] that keeps λ + step·Δλ ≥ 0."""
    neg = d_lam < 0
    return min(1.0, float((-lam[neg] / d_lam[neg]).min())) if neg.any() else 1.0


def solve_pd(c, P, q, r, lo, hi, z0, lam0=None, *, gap_tol: float, gap_rel: float = 0.0,
             t0: float | None = None, max_iter: int = PD_MAX_ITER) -> PrimalDualResult:
    """Minimise cᵀz over δᵀPᵢδ + 2qᵢᵀδ + rᵢ + s ≤ 0 and lo < δ < hi, z = (δ, s), from z0.

    The deepest-point subproblem (c = −e_s). Each iteration is one Newton step on the
    perturbed KKT conditions (λᵢfᵢ = −1/t, t = μK/η, η = −fᵀλ the surrogate gap, K the number
    of rows and box sides), reduced to the (n+1)×(n+1) system
    (Σλᵢ∇²fᵢ − Dfᵀdiag(λ/f)Df) Δz = −r_dual − Dfᵀ(r_cent/f), then the longest step (up to
    0.99 of the distance to λ = 0) that keeps every f < 0. μ = PD_MU, or 1.5 (more centring)
    after a step shorter than ½. 10–25 iterations where the barrier method takes 50–90 Newton
    steps. The box sides are rows with P = 0 and no s, so one product evaluates everything.
    ``lam0`` warm-starts the row multipliers; None gives λᵢ = −1/(t₀fᵢ).

    Gap: for convex rows and any feasible z′, cᵀz′ ≥ cᵀz − η + r_dualᵀ(z′ − z) (the Lagrangian
    is convex in z). The run counts as converged when η is at most the target and the dual
    residual is at most PD_DUAL_TOL of the size of the terms it sums; ``gap`` is then η. That
    is a bound up to the residual times the distance to the optimum; a bound with the distance
    to the far box side instead was rigorous but useless on the mixed-scale boxes (10⁷ wide in
    stored units), as the barrier's (terms)/t is a bound only at a centred point.
    """
    n = lo.shape[0]
    k = r.shape[0]
    dim = n + 1
    K = k + 2 * n
    # rows, then δ − hi ≤ 0, then lo − δ ≤ 0, all as δᵀPδ + 2qᵀδ + r + e·s
    PP = np.zeros((K, n, n))
    PP[:k] = P
    qq = np.zeros((K, n))
    qq[:k] = q
    qq[k + np.arange(n), np.arange(n)] = 0.5
    qq[k + n + np.arange(n), np.arange(n)] = -0.5
    rr = np.concatenate([r, -hi, lo])
    e = np.zeros(K)
    e[:k] = 1.0
    Pk = PP.reshape(K * n, n)
    Pflat2 = 2.0 * PP.reshape(K, n * n)
    q2 = 2.0 * qq
    Df = np.empty((K, dim))
    Df[:, n] = e
    DfT = Df.T
    neg_c = -c
    z = z0.astype(float, copy=True)

    def evaluate(zz):
        """u = −f at zz (positive inside) and P·δ, reused for the gradients."""
        d = zz[:n]
        Pd = (Pk @ d).reshape(K, n)
        return -((Pd + q2) @ d) - rr - e * zz[n], Pd

    u, Pd = evaluate(z)
    if not u.min() > 0:
        raise ValueError("primal-dual start is not strictly feasible")
    if lam0 is None:
        t_start = t0 if t0 is not None else K / max(float(u.sum()), 1e-300)
        lam = 1.0 / (t_start * u)
    else:
        # warm row multipliers; the box's and any zero ones on the central path of their mean
        mean = max(float(u[:k] @ lam0) / k, 1e-300)
        lam = mean / u
        lam[:k] = np.where(lam0 > 0, lam0, lam[:k])
    steps = 0
    converged = False
    gap = np.inf
    last_step = 1.0
    target = gap_tol
    while True:
        Df[:, :n] = 2.0 * Pd + q2
        eta = float(u @ lam)
        if eta <= target:
            r_dual = c + DfT @ lam
            gap = eta
            target = max(gap_tol, gap_rel * abs(float(c @ z)))
            # the dual residual relative to the size of the terms it sums (λ-weighted row
            # gradients; c has norm 1): the Lagrangian bound holds up to residual × distance
            scale = 1.0 + float(np.abs(DfT) @ lam @ np.ones(dim)) / dim
            if eta <= target and float(np.max(np.abs(r_dual))) <= PD_DUAL_TOL * scale:
                converged = True
                break
        if steps >= max_iter:
            break
        # Newton on r_dual = c + Dfᵀλ = 0 and λᵢuᵢ = μ (u = −f), reduced to Δz:
        # (Σλᵢ∇²fᵢ + Dfᵀdiag(λ/u)Df) Δz = −c − Dfᵀ v, Δλ = (λ/u)·(DfΔz) − λ + v, where
        # v = (μ + correction)/u. The matrix is Jacobi-scaled before it is inverted (θ of mixed
        # scales), and its inverse serves both of Mehrotra's directions: the predictor (μ = 0,
        # no correction: v = 0) says how far the gap can fall along the linearised rows,
        # σ = (η_aff/η)³ sets μ = ση/K, and the corrector adds Δλ_aff·Δu_aff.
        w = lam / u
        hess = (DfT * w) @ Df
        hess[:n, :n] += (lam @ Pflat2).reshape(n, n)
        sc = 1.0 / np.sqrt(hess.diagonal())
        outer = np.outer(sc, sc)
        try:
            inverse = np.linalg.inv(hess * outer) * outer
        except np.linalg.LinAlgError:
            inverse = np.linalg.pinv(hess * outer) * outer
        dz = inverse @ neg_c
        df = Df @ dz
        d_lam = w * df - lam
        alpha = _longest(lam, d_lam)
        rising = df > u * alpha  # rows whose linearised slack u − α·df would turn negative
        if rising.any():
            alpha = float((u[rising] / df[rising]).min())
        eta_aff = float((u - alpha * df) @ (lam + alpha * d_lam))
        sigma = min(max(eta_aff / max(eta, 1e-300), 0.0), 1.0) ** 3
        if last_step < 0.5:
            sigma = max(sigma, 0.5)  # far from the central path: centre more
        v = (sigma * eta / K + d_lam * df) / u
        dz = inverse @ (neg_c - DfT @ v)
        d_lam = w * (Df @ dz) - lam + v
        steps += 1
        step = 0.99 * _longest(lam, d_lam)
        for _ in range(60):
            trial = z + step * dz
            tu, tPd = evaluate(trial)
            if tu.min() > 0:
                break
            step *= PD_BETA
        else:
            break  # no feasible progress at all: round-off floor
        z, u, Pd = trial, tu, tPd
        lam = lam + step * d_lam
        last_step = step
    return PrimalDualResult(z, lam[:k].copy(), float(gap), steps, converged)
