"""Proofs that a HalfspaceSet is empty: LP duality (Farkas), checked in NumPy.

A backend's "infeasible" is a claim; what this module returns is a proof. For multipliers
y ≥ 0 on some stored rows R, write r = Ĝ_Rᵀy and V = min over the box of yᵀ(Ĝ_Rθ − ĥ_R)
(a sum over coordinates, since the box is a product of intervals). Then every θ ∈ ℝⁿ violates
a row of R or a box side by at least

    bound = V / (Σy + ‖r‖₁):

with θ_b the point of the box nearest θ and v the largest violation at θ,
Σy·v ≥ yᵀ(Ĝθ − ĥ) = yᵀ(Ĝθ_b − ĥ) + rᵀ(θ − θ_b) ≥ V − ‖r‖₁·v. So bound > 0 proves the set
empty, and −bound is an upper bound on the signed Chebyshev radius. V is computed from the
stored rows, not from the solver's numbers, and is padded twice: for the rounding of its own
arithmetic, and by Σ yᵢ·rᵢ(M) with rᵢ the set's rounding bound at the box's largest |θ| (the
distance between a stored row and the row as the user gave it), so the proof holds for the
rows as given. The multipliers come from the phase-I LP

    min s   s.t.   ĝᵢᵀθ − s ≤ ĥᵢ (i ∈ R),   θ in the box,

which is always feasible (s is free), solved by the working-set loop: at its optimum the
multipliers of the rows sum to one and V = s*. An inaccurate solver only weakens the bound.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _working_set as ws
from ._common import box_rows, lp_backend, scale_of

PAD = 1e-12
"""Least relative padding of a dual bound for the rounding of its own arithmetic; larger
problems get ``2(k + n + 4)·eps`` (k rows, n variables), the textbook bound for the sums."""

_EPS = float(np.finfo(float).eps)


def dual_bound(q, A, b, duals, lo, hi, b_error=None) -> float:
    """A proven lower bound on min qᵀu over {A u ≤ b, lo ≤ u ≤ hi} from multipliers y.

    For any y ≥ 0, qᵀu = rᵀu − yᵀAu ≥ min_{u ∈ box} rᵀu − yᵀb with r = q + Aᵀy, for every
    feasible u. The backend's multipliers, clipped at zero, are such a y: the bound holds however
    inaccurate the solver was (a poor y only makes it looser). ``b_error`` bounds, per row, how
    far the b handed in may lie from the exact right-hand side it stands for (it is charged at
    the multiplier's weight). NaN anywhere gives NaN, which proves nothing.
    """
    k, n = A.shape
    y = np.zeros(k) if duals is None else np.maximum(np.asarray(duals, dtype=float), 0.0)
    if y.shape != (k,):
        return float("nan")
    r = q + A.T @ y
    bound = float(np.sum(np.minimum(r * lo, r * hi)) - b @ y)
    reach = np.maximum(np.abs(lo), np.abs(hi))
    size = float((np.abs(q) + np.abs(A).T @ y) @ reach + np.abs(b) @ y)
    pad = max(PAD, 2.0 * (k + n + 4) * _EPS) * (1.0 + abs(bound) + size)
    if b_error is not None:
        pad += float(np.asarray(b_error, dtype=float) @ y)
    return bound - pad


@dataclass(frozen=True)
class EmptinessProof:
    """The outcome of ``prove_empty``: ``empty`` is True only when ``bound`` > 0 was proven.

    ``bound`` (θ units): every θ ∈ ℝⁿ violates one of ``rows`` or a box side by at least this
    much, so ``-bound`` is an upper bound on the signed Chebyshev radius. ``multipliers`` are the
    y on ``rows`` (stored-row indices) that give it; ``farkas_bound(S, rows, multipliers)``
    reproduces it.
    """

    empty: bool
    bound: float
    rows: np.ndarray
    multipliers: np.ndarray
    outcome: ws.Outcome | None = None
    """The phase-I run (solver, timings), or None when no LP was needed."""
    depth: float = float("nan")
    """The least slack of the rows and the box at the phase-I point, recomputed from the stored
    rows (θ units; NaN without a point): shrinking every row and box side by less than a
    non-negative depth leaves that point feasible, so it bounds the margin a rule may use."""


def farkas_bound(S, rows, multipliers) -> float:
    """The proven bound of the module docstring for multipliers y ≥ 0 on stored rows ``rows``
    (NaN in a row or a multiplier gives NaN; no multipliers give −inf)."""
    rows = np.asarray(rows, dtype=np.int64)
    y = np.maximum(np.asarray(multipliers, dtype=float), 0.0)
    total = float(np.sum(y))
    if rows.size == 0 or not total > 0:
        return float("nan") if np.isnan(total) else -np.inf
    live = S._arrays()
    G, h = live.G[rows], live.h[rows]
    lo, hi = S.lower, S.upper
    reach = np.maximum(np.abs(lo), np.abs(hi))
    rounding = S.rounding_bound(reach)[rows]
    value = dual_bound(np.zeros(S.n), G, h, y, lo, hi, b_error=rounding)
    r = G.T @ y
    scale = (total + float(np.sum(np.abs(r)))) * (1.0 + 2.0 * (rows.size + S.n) * _EPS)
    # A positive value is divided by an over-estimate of the denominator (weaker, still proven);
    # a non-positive one proves nothing, whatever it is divided by.
    return value / scale if value > 0 else value / total


def prove_empty(S, backend, rows=None, *, tol: float = 1e-8) -> EmptinessProof:
    """Try to prove that the stored rows selected by ``rows`` (a boolean mask over the stored
    rows; ``None`` for all) and the box have no common point; ``tol`` (relative) is the accuracy
    asked of the phase-I loop, not a slack granted to the proof."""
    live = S._arrays()
    m, n = live.G.shape[0], S.n
    chosen = np.arange(m) if rows is None else np.flatnonzero(np.asarray(rows, dtype=bool))
    if chosen.size == 0:
        lower, upper = S.lower, S.upper
        return EmptinessProof(False, -np.inf, chosen, np.zeros(0),
                              depth=0.5 * float(np.min(upper - lower)))
    G, h = live.G[chosen], live.h[chosen]
    lower, upper = S.lower, S.upper
    centre = 0.5 * (lower + upper)
    slack_c = h - G @ centre
    start = ws.initial_working_set(slack_c)
    sigma = scale_of(slack_c[start], upper - lower)
    box_A, box_b = box_rows(centre, lower, upper, sigma)
    q = np.zeros(n + 1)
    q[n] = 1.0

    def violation(x):
        return G @ (centre + sigma * x[:n]) - h - sigma * x[n]

    out = ws.solve(
        lp_backend(backend), q=q, P=None,
        fixed_A=np.hstack([box_A, np.zeros((2 * n, 1))]), fixed_b=box_b,
        rows_A=lambda idx: np.hstack([G[idx], -np.ones((idx.size, 1))]),
        rows_b=lambda idx: slack_c[idx] / sigma,
        violation=violation, working_set=start, tol=tol * S.length_scale,
    )
    depth = float("nan")
    if out.x is not None:
        theta = centre + sigma * out.x[:n]
        depth = float(np.min(np.concatenate([h - G @ theta, theta - lower, upper - theta])))
    if out.duals is None or out.duals_rows is None:
        return EmptinessProof(False, -np.inf, np.zeros(0, dtype=np.int64), np.zeros(0), out,
                              depth)
    y = np.maximum(np.asarray(out.duals, dtype=float)[2 * n:], 0.0)  # fixed (box) rows first
    proven_rows = chosen[out.duals_rows]
    bound = farkas_bound(S, proven_rows, y)
    return EmptinessProof(bool(bound > 0), float(bound), proven_rows, y, out, depth)
