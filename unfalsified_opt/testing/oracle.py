"""An independent oracle for the fuzz campaign: exact rational checks on the *raw* rows.

It shares no code with ``sets/`` or ``select/``: it never reads a set's stored (normalised)
rows, slacks, ``contains`` or ``certify``. It keeps the rows exactly as the generator handed
them to the set and decides, in ``fractions.Fraction`` arithmetic on the float values,

* whether a returned θ violates a raw row beyond the documented tolerance (docs/engine.md,
  "Tolerance model"): a polytope row gᵀθ ≤ h + level·w may be exceeded by tol·L·‖g‖ (L the
  largest half-width of the box), a quadratic row by tol·ρ (ρ the Frobenius norm of the row in
  the set's coordinates x = (θ − o)/d), a box side by tol·L (polytope) or tol·d_j (quadratic);
* whether an "empty" answer is refuted: it looks for a point with SciPy (HiGHS LP on the raw
  rows, or a few seeded SLSQP minimisations of the largest raw violation for quadratic rows),
  repairs it in rational arithmetic when the set has no interior, and refutes emptiness only
  with a point that satisfies every raw row and the box *exactly*.

The float computations here only *find* candidates; every verdict is exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np
from scipy.optimize import linprog, minimize

Exact = list[Fraction]


def _frac_vector(x) -> Exact:
    return [Fraction(float(v)) for v in np.asarray(x, dtype=float).ravel()]


def _sqrt_float(value: Fraction) -> float:
    """√value as a float, for display and ranking only (float(value) can overflow)."""
    if value <= 0:
        return 0.0
    return math.exp(0.5 * (math.log(value.numerator) - math.log(value.denominator)))


def _pow2_scale(rows: np.ndarray) -> np.ndarray:
    """A power of two per row near its largest |entry| (dividing by it is exact), 1 for zeros."""
    size = np.max(np.abs(rows), axis=1) if rows.size else np.zeros(rows.shape[0])
    _, exponent = np.frexp(np.where(size > 0, size, 1.0))
    return np.ldexp(1.0, exponent - 1)


def length_scale(lower, upper) -> float:
    """L of the tolerance model: the largest half-width of the box (max|bound| if the box has
    no width, 1 if that is 0 too)."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    half = float(np.max(0.5 * (upper - lower)))
    if half > 0:
        return half
    bound = float(np.max(np.maximum(np.abs(lower), np.abs(upper))))
    return bound if bound > 0 else 1.0


def quadratic_coordinates(lower, upper) -> tuple[np.ndarray, np.ndarray]:
    """(origin o, scale d) of the quadratic tolerance model: d the half-widths; o_j = 0 when
    side j contains 0 or lies within one box width of it, else the centre of the side."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    d = 0.5 * (upper - lower)
    width = upper - lower
    near = (lower <= 0) & (upper >= 0) | (np.minimum(np.abs(lower), np.abs(upper)) <= width)
    o = np.where(near, 0.0, 0.5 * (lower + upper))
    return o, d


# ---------------------------------------------------------------------------- polytopes
@dataclass
class RawPolytope:
    """Box lower ≤ θ ≤ upper and raw rows gᵢᵀθ ≤ hᵢ + level·wᵢ (a slab |aᵀθ − b| ≤ w given to
    the set is the two rows (a, b, w) and (−a, −b, w); a hard row has w = 0)."""

    lower: np.ndarray
    upper: np.ndarray
    G: np.ndarray
    h: np.ndarray
    w: np.ndarray
    L: float = field(init=False)

    def __post_init__(self):
        self.lower = np.asarray(self.lower, float)
        self.upper = np.asarray(self.upper, float)
        n = self.lower.shape[0]
        self.G = np.asarray(self.G, float).reshape(-1, n)
        self.h = np.asarray(self.h, float).ravel()
        self.w = np.asarray(self.w, float).ravel()
        self.L = length_scale(self.lower, self.upper)
        self._G = [_frac_vector(g) for g in self.G]
        self._h = _frac_vector(self.h)
        self._w = _frac_vector(self.w)
        self._norm2 = [sum(x * x for x in g) for g in self._G]
        self._lo, self._up = _frac_vector(self.lower), _frac_vector(self.upper)

    @property
    def n(self) -> int:
        return self.lower.shape[0]

    def _exact_violation(self, i: int, theta: Exact, level: Fraction) -> Fraction:
        return sum(g * t for g, t in zip(self._G[i], theta, strict=True)) - self._h[i] \
            - level * self._w[i]

    def _candidates(self, theta: np.ndarray, level: float) -> np.ndarray:
        """Rows that float arithmetic cannot clear: computed violation above −(rounding bound),
        rows scaled by powers of two first so that no product over- or underflows."""
        if not self.G.shape[0]:
            return np.zeros(0, dtype=int)
        s = _pow2_scale(np.hstack([self.G, self.h[:, None], self.w[:, None]]))
        G, h, w = self.G / s[:, None], self.h / s, self.w / s
        with np.errstate(over="ignore", invalid="ignore"):
            terms = G * theta[None, :]
            v = terms.sum(axis=1) - h - level * w
            bound = 4 * (self.n + 3) * np.finfo(float).eps * (
                np.abs(terms).sum(axis=1) + np.abs(h) + level * np.abs(w)) + 1e-300
        return np.flatnonzero(~(v + bound <= 0))

    def worst_excess(self, theta, tol: float, level: float = 1.0) -> tuple[bool, str]:
        """(violated beyond tolerance?, description of the first such row or box side)."""
        theta = np.asarray(theta, float)
        if theta.shape != (self.n,) or not np.isfinite(theta).all():
            return True, f"theta is not a finite {self.n}-vector: {theta!r}"
        x = _frac_vector(theta)
        slack = Fraction(tol) * Fraction(self.L)
        for j in range(self.n):
            if x[j] < self._lo[j] - slack or x[j] > self._up[j] + slack:
                return True, f"box side {j} exceeded by more than tol*L at theta[{j}]={theta[j]!r}"
        lev = Fraction(level)
        for i in self._candidates(theta, level):
            v = self._exact_violation(int(i), x, lev)
            if v > 0 and v * v > slack * slack * self._norm2[i]:
                rel = _sqrt_float(v * v / self._norm2[i]) / self.L \
                    if self._norm2[i] else float("inf")
                return True, f"raw row {int(i)} exceeded by {rel:.3g} (relative to L*|g|)"
        return False, ""

    def membership(self, theta, tol: float, level: float = 1.0) -> str:
        """What ``contains(θ, tol)`` must answer: "in" when every raw row and box side holds
        with the tolerance minus the documented rounding bound r(θ) to spare, "out" when one
        is exceeded by the tolerance plus r(θ), else "near" (either answer is allowed)."""
        theta = np.asarray(theta, float)
        n, eps = self.n, np.finfo(float).eps
        x = _frac_vector(theta)
        slack = Fraction(tol) * Fraction(self.L)
        verdict = "in"
        for j in range(n):
            r = Fraction(4 * eps * (abs(theta[j]) + max(abs(self.lower[j]), abs(self.upper[j]))))
            excess = max(self._lo[j] - x[j], x[j] - self._up[j])
            if excess > slack + r:
                return "out"
            if excess > slack - r:
                verdict = "near"
        if not self.G.shape[0]:
            return verdict
        s = _pow2_scale(np.hstack([self.G, self.h[:, None], self.w[:, None]]))
        G, h, w = self.G / s[:, None], self.h / s, self.w / s
        norm = np.linalg.norm(G, axis=1)
        safe = np.where(norm > 0, norm, 1.0)
        bound = 4 * (n + 2) * eps * (np.sqrt(n) * np.max(np.abs(theta))
                                     + np.abs(h) / safe + level * np.abs(w) / safe)
        lev = Fraction(level)
        for i in range(len(self._G)):
            v = self._exact_violation(i, x, lev)
            r = Fraction(float(bound[i]))
            if _exceeds(v, slack + r, self._norm2[i]):
                return "out"
            if _exceeds(v, slack - r, self._norm2[i]):
                verdict = "near"
        return verdict

    def satisfies_exactly(self, x: Exact, level: Fraction = Fraction(1)) -> bool:
        if any(x[j] < self._lo[j] or x[j] > self._up[j] for j in range(self.n)):
            return False
        return all(self._exact_violation(i, x, level) <= 0 for i in range(len(self._G)))

    # -------------------------------------------------------------- finding exact points
    def _lp_point(self, level: float, objective=None) -> np.ndarray | None:
        """HiGHS on the raw rows (each scaled by a power of two), in box coordinates
        θ = c + L·u: minimise the largest row violation per unit ‖g‖ (objective None) or a
        linear objective of θ subject to the rows."""
        n, L = self.n, self.L
        c = 0.5 * (self.lower + self.upper)
        s = _pow2_scale(np.hstack([self.G, self.h[:, None], self.w[:, None]])) \
            if self.G.shape[0] else np.ones(0)
        G = self.G / s[:, None] if self.G.shape[0] else np.zeros((0, n))
        rhs = ((self.h + level * self.w) / s - G @ c) / L if self.G.shape[0] else np.zeros(0)
        bounds = [((lo - cj) / L, (up - cj) / L) for lo, up, cj in zip(self.lower, self.upper, c,
                                                                      strict=True)]
        if objective is None:
            norms = np.linalg.norm(G, axis=1)
            A = np.hstack([G, -norms[:, None]])
            cost = np.r_[np.zeros(n), 1.0]
            bounds = bounds + [(-2.0, None)]
        else:
            A, cost = G, np.asarray(objective, float)
        res = linprog(cost, A_ub=A if A.shape[0] else None, b_ub=rhs if A.shape[0] else None,
                      bounds=bounds, method="highs")
        if res.status != 0 or res.x is None:
            return None
        return c + L * res.x[:n]

    def _repair(self, theta: np.ndarray, level: Fraction) -> Exact | None:
        """Project θ exactly onto the rows (box sides included) it nearly meets, so that a set
        without interior (a zero-width slab) still gets an exact point."""
        n = self.n
        rows = [(g, self._h[i] + level * self._w[i]) for i, g in enumerate(self._G)]
        eye = [[Fraction(int(j == k)) for k in range(n)] for j in range(n)]
        rows += [(eye[j], self._up[j]) for j in range(n)]
        rows += [([-e for e in eye[j]], -self._lo[j]) for j in range(n)]
        x0 = _frac_vector(theta)
        violation = [sum(g * t for g, t in zip(gi, x0, strict=True)) - hi for gi, hi in rows]
        scale = Fraction(self.L)
        for delta in (Fraction(0), Fraction(1, 10**12), Fraction(1, 10**9), Fraction(1, 10**6)):
            order = sorted((i for i, v in enumerate(violation)
                            if v >= -delta * scale * _norm1(rows[i][0])),
                           key=lambda i: -_per_unit(violation[i], rows[i][0]))
            basis = _independent([rows[i][0] for i in order], n)
            if not basis:
                continue
            A = [rows[order[k]][0] for k in basis]
            b = [rows[order[k]][1] for k in basis]
            x = _project_exact(x0, A, b)
            if x is not None and self.satisfies_exactly(x, level):
                return x
        return None

    def exact_point(self, level: float = 1.0, hints=()) -> Exact | None:
        """A point satisfying every raw row and the box exactly, or None if none was found
        (None proves nothing)."""
        lev = Fraction(level)
        candidates = [np.asarray(h, float) for h in hints if h is not None]
        lp = self._lp_point(level)
        if lp is not None:
            candidates.insert(0, lp)
        for theta in candidates:
            if theta.shape != (self.n,) or not np.isfinite(theta).all():
                continue
            theta = np.clip(theta, self.lower, self.upper)
            x = _frac_vector(theta)
            if self.satisfies_exactly(x, lev):
                return x
            x = self._repair(theta, lev)
            if x is not None:
                return x
        return None

    def extreme_points(self, level: float = 1.0) -> list[tuple[int, int, Exact]]:
        """Exact points of the set found at the min and max of each coordinate:
        (coordinate, sign, point) with sign +1 for the maximum."""
        found = []
        lev = Fraction(level)
        for j in range(self.n):
            for sign in (1, -1):
                cost = np.zeros(self.n)
                cost[j] = -sign
                theta = self._lp_point(level, cost)
                if theta is None:
                    continue
                theta = np.clip(theta, self.lower, self.upper)
                x = _frac_vector(theta)
                if not self.satisfies_exactly(x, lev):
                    x = self._repair(theta, lev)
                if x is not None:
                    found.append((j, sign, x))
        return found


def _exceeds(v: Fraction, threshold: Fraction, norm2: Fraction) -> bool:
    """v > threshold·√norm2, exactly (squares instead of the square root)."""
    if norm2 == 0:
        return v > 0
    if threshold >= 0:
        return v > 0 and v * v > threshold * threshold * norm2
    return v >= 0 or v * v < threshold * threshold * norm2


def _norm1(g) -> Fraction:
    return sum(abs(v) for v in g)


def _per_unit(violation: Fraction, g) -> Fraction:
    size = _norm1(g)
    return violation / size if size else violation


def _independent(rows: list[Exact], n: int) -> list[int]:
    """Indices of a maximal linearly independent subset of ``rows`` (greedy, in order), exact."""
    basis: list[Exact] = []
    pivots: list[int] = []
    chosen: list[int] = []
    for k, row in enumerate(rows):
        r = list(row)
        for b, p in zip(basis, pivots, strict=True):
            if r[p]:
                f = r[p] / b[p]
                r = [ri - f * bi for ri, bi in zip(r, b, strict=True)]
        nz = next((j for j in range(n) if r[j]), None)
        if nz is None:
            continue
        basis.append(r)
        pivots.append(nz)
        chosen.append(k)
        if len(chosen) == n:
            break
    return chosen


def _solve_exact(M: list[Exact], rhs: Exact) -> Exact | None:
    k = len(M)
    A = [list(row) + [r] for row, r in zip(M, rhs, strict=True)]
    for col in range(k):
        piv = next((r for r in range(col, k) if A[r][col]), None)
        if piv is None:
            return None
        A[col], A[piv] = A[piv], A[col]
        for r in range(k):
            if r != col and A[r][col]:
                f = A[r][col] / A[col][col]
                A[r] = [a - f * c for a, c in zip(A[r], A[col], strict=True)]
    return [A[i][k] / A[i][i] for i in range(k)]


def _project_exact(x0: Exact, A: list[Exact], b: Exact) -> Exact | None:
    """x0 + Aᵀy with (A Aᵀ) y = b − A x0: the nearest point of {x : A x = b} to x0, exact."""
    gram = [[sum(p * q for p, q in zip(ai, aj, strict=True)) for aj in A] for ai in A]
    resid = [bi - sum(p * q for p, q in zip(ai, x0, strict=True)) for ai, bi in zip(A, b,
                                                                                    strict=True)]
    y = _solve_exact(gram, resid)
    if y is None:
        return None
    return [x0[j] + sum(y[k] * A[k][j] for k in range(len(A))) for j in range(len(x0))]


# ---------------------------------------------------------------------------- quadratic sets
@dataclass
class RawQuadratic:
    """Box lower < θ < upper and raw rows θᵀAθ − 2θᵀB + C ≤ 0 (a linear row gᵀθ ≤ h given to
    the set is A = 0, B = −g/2, C = −h)."""

    lower: np.ndarray
    upper: np.ndarray
    rows: list  # of (A, B, C)

    def __post_init__(self):
        self.lower = np.asarray(self.lower, float)
        self.upper = np.asarray(self.upper, float)
        n = self.lower.shape[0]
        self.rows = [(np.asarray(A, float).reshape(n, n), np.asarray(B, float).reshape(n),
                      float(C)) for A, B, C in self.rows]
        self.origin, self.scale = quadratic_coordinates(self.lower, self.upper)
        self._exact = [([_frac_vector(r) for r in A], _frac_vector(B), Fraction(C))
                       for A, B, C in self.rows]
        self._rho2 = [self._frobenius2(r) for r in self._exact]
        self._lo, self._up = _frac_vector(self.lower), _frac_vector(self.upper)
        self._d = _frac_vector(self.scale)
        # float ρ only to rank candidates and to scale the minimisation
        self._rho = np.array([max(_sqrt_float(r), 1e-300) for r in self._rho2])

    @property
    def n(self) -> int:
        return self.lower.shape[0]

    def _frobenius2(self, row) -> Fraction:
        """‖TᵀQT‖²_F, Q = [[A, −B], [−Bᵀ, C]], T = [[diag d, o], [0, 1]] (θ = o + d·x)."""
        A, B, C = row
        n = self.n
        o, d = _frac_vector(self.origin), _frac_vector(self.scale)
        Q = [[A[i][j] for j in range(n)] + [-B[i]] for i in range(n)] + [[-b for b in B] + [C]]
        T = [[(d[i] if i == j else Fraction(0)) for j in range(n)] + [o[i]] for i in range(n)]
        T.append([Fraction(0)] * n + [Fraction(1)])
        k = n + 1
        QT = [[sum(Q[i][m] * T[m][j] for m in range(k)) for j in range(k)] for i in range(k)]
        Qx = [[sum(T[m][i] * QT[m][j] for m in range(k)) for j in range(k)] for i in range(k)]
        return sum(v * v for r in Qx for v in r)

    @staticmethod
    def _value(row, x: Exact) -> Fraction:
        A, B, C = row
        n = len(x)
        quad = sum(x[i] * sum(A[i][j] * x[j] for j in range(n)) for i in range(n))
        return quad - 2 * sum(b * t for b, t in zip(B, x, strict=True)) + C

    def worst_excess(self, theta, tol: float) -> tuple[bool, str]:
        theta = np.asarray(theta, float)
        if theta.shape != (self.n,) or not np.isfinite(theta).all():
            return True, f"theta is not a finite {self.n}-vector: {theta!r}"
        x = _frac_vector(theta)
        t = Fraction(tol)
        for j in range(self.n):
            if x[j] < self._lo[j] - t * self._d[j] or x[j] > self._up[j] + t * self._d[j]:
                return True, f"box side {j} exceeded by more than tol*d at theta[{j}]={theta[j]!r}"
        for i, row in enumerate(self._exact):
            v = self._value(row, x)
            if v > 0 and v * v > t * t * self._rho2[i]:
                return True, (f"raw row {i} exceeded by {_sqrt_float(v * v / self._rho2[i]):.3g}"
                              " (relative to rho)")
        return False, ""

    def membership(self, theta, tol: float) -> str:
        """As RawPolytope.membership, with the quadratic rounding bound
        r(θ) = 2((n+1)² + 4)·eps·(1 + ‖x‖²), x = (θ − o)/d, on values divided by ρ."""
        theta = np.asarray(theta, float)
        n, eps = self.n, np.finfo(float).eps
        x = _frac_vector(theta)
        xs = (theta - self.origin) / self.scale
        t = Fraction(tol)
        verdict = "in"
        for j in range(n):
            r = Fraction(4 * eps * (abs(xs[j]) + 1 + abs(self.origin[j]) / self.scale[j]))
            excess = max(self._lo[j] - x[j], x[j] - self._up[j]) / self._d[j]
            if excess > t + r:
                return "out"
            if excess > t - r:
                verdict = "near"
        r = Fraction(2 * ((n + 1) ** 2 + 4) * eps * (1 + float(xs @ xs)))
        for i, row in enumerate(self._exact):
            v = self._value(row, x)
            if _exceeds(v, t + r, self._rho2[i]):
                return "out"
            if _exceeds(v, t - r, self._rho2[i]):
                verdict = "near"
        return verdict

    def satisfies_exactly(self, x: Exact) -> bool:
        if any(x[j] < self._lo[j] or x[j] > self._up[j] for j in range(self.n)):
            return False
        return all(self._value(row, x) <= 0 for row in self._exact)

    def _normalised_values(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values v_i/ρ_i and their gradients in x, θ = o + d·x (float, for the search)."""
        theta = self.origin + self.scale * x
        vals, grads = [], []
        for (A, B, C), rho in zip(self.rows, self._rho, strict=True):
            As, Bs = A / rho, B / rho
            vals.append(theta @ As @ theta - 2 * theta @ Bs + C / rho)
            grads.append((2 * As @ theta - 2 * Bs) * self.scale)
        return np.array(vals), np.array(grads).reshape(-1, self.n)

    def exact_point(self, rng: np.random.Generator, starts: int = 4, hints=()) -> Exact | None:
        """Seeded SLSQP minimisations of the largest normalised raw violation over the box,
        each end point checked exactly; None if none satisfies every row (proves nothing)."""
        n = self.n
        lo = (self.lower - self.origin) / self.scale
        hi = (self.upper - self.origin) / self.scale
        xs = [0.5 * (lo + hi)] + [rng.uniform(lo, hi) for _ in range(starts - 1)]
        xs += [(np.asarray(h, float) - self.origin) / self.scale for h in hints
               if h is not None and np.shape(h) == (n,) and np.isfinite(h).all()]
        for x0 in xs:
            x0 = np.clip(x0, lo, hi)
            if not self.rows:
                return _frac_vector(self.origin + self.scale * x0)
            z0 = np.r_[x0, np.max(self._normalised_values(x0)[0])]

            def cons(z):
                v, _ = self._normalised_values(z[:n])
                return z[n] - v

            def jac(z):
                _, g = self._normalised_values(z[:n])
                return np.hstack([-g, np.ones((g.shape[0], 1))])

            with np.errstate(all="ignore"):
                res = minimize(lambda z: z[n], z0, jac=lambda z: np.r_[np.zeros(n), 1.0],
                               constraints=[{"type": "ineq", "fun": cons, "jac": jac}],
                               bounds=[(a, b) for a, b in zip(lo, hi, strict=True)]
                               + [(-10.0, None)], method="SLSQP",
                               options={"maxiter": 200, "ftol": 1e-14})
            for z in (res.x, z0):
                theta = np.clip(self.origin + self.scale * z[:n], self.lower, self.upper)
                if np.isfinite(theta).all():
                    x = _frac_vector(theta)
                    if self.satisfies_exactly(x):
                        return x
        return None
