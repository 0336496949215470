"""Quadratic unfalsified sets: a box prior intersected with streamed quadratic inequalities.

A data row is θᵀAθ − 2θᵀB + C ≤ 0 (SPEC §2.2, eq. 3.60–3.62). With φ = (θ, 1) it is φᵀQφ ≤ 0,
Q = [[A, −B], [−Bᵀ, C]]. Rows are stored in homogeneous form, in **centred, scaled
coordinates** x = (θ − o) / d (d = ``scale``: by default the half-widths of the box, so the box
is O(1) whatever the units of θ; o = ``origin``, see below) and **normalised** to unit
Frobenius norm:

    Q̂ = Tᵀ Q T / ρ,   T = [[diag(d), o], [0, 1]],   ρ = ‖Tᵀ Q T‖_F,

so the normalised value v(θ) = φ̃ᵀQ̂φ̃, φ̃ = (x, 1), is dimensionless and comparable between
rows; ρ (``describe_row``) turns it back into the row's own units. Before T is applied and
before the norm is taken, each row is divided by the power of two of its largest entry
(``np.frexp``/``np.ldexp``, exact), so rows of size 1e-170 or 1e200 neither underflow nor
overflow the norm; a row that is still not finite or all zero in the set's coordinates is
refused (a row that is exactly zero as given holds everywhere and is kept, with ρ = 1).

**Origin.** Per coordinate, o = 0 when the box side contains 0 or lies within one box width of
it, else the centre of the side. Centring keeps the normalised values meaningful on a box far
from 0 (θ ∈ [1e4 − 1, 1e4 + 1]: in θ/d a ball of radius 0.1 would be normalised by its
constant term ≈ 1e8, and its values would lose eight digits); keeping o = 0 near 0 leaves the
coordinates of boxes such as θ₁ ∈ [5e-6, 1e4] exactly θ/d. Linear rows gᵀθ ≤ h
(``add_halfspaces``) are stored the same way, Q = [[0, g/2], [gᵀ/2, −h]], so one matrix–vector
product evaluates every row: v = Q̂_flat @ vec(φ̃φ̃ᵀ).

Each row is classified once, when it arrives, from the eigenvalues of its scaled A block:
``convex`` (A ⪰ 0, an ellipsoid or elliptic cylinder), ``degenerate`` (A ⪰ 0 and singular),
``nonconvex`` (A has a negative eigenvalue beyond the tolerance, e.g. the *outside* of an
ellipsoid), or ``linear`` (rows given by ``add_halfspaces``). Definiteness is invariant under
the scaling (Sylvester's law of inertia); the tolerance is relative to the largest eigenvalue.
Membership never depends on the class: it is always the exact sign of v.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from .._validate import (
    TAG_LIMIT,
    finite_matrix,
    finite_vector,
    integer_tags,
    per_row,
    point,
    real_array,
    row_capacity,
    row_index,
    theta_vector,
    time_stamps,
    time_value,
    tolerance,
)
from ..errors import InvalidInputError
from ..solution import DEFAULT_TOL, Certificate, Solution
from ._box import BoxPrior
from ._storage import GrowableRows

SYMMETRY_TOL = 1e-9
"""A is accepted as symmetric when max|A − Aᵀ| ≤ SYMMETRY_TOL · max|A| (it is then symmetrised)."""

KIND_TOL = 1e-9
"""Eigenvalues of the scaled A within KIND_TOL · max|λ| of zero count as zero."""

KINDS = ("linear", "convex", "degenerate", "nonconvex")
_LINEAR, _CONVEX, _DEGENERATE, _NONCONVEX = range(4)

_FORMAT = "unfalsified_opt.QuadraticSet"
_FORMAT_VERSION = 2
"""Version 2 stores the origin; version-1 files (origin 0) still load."""

ROWDOT_MULTIPLY_ADDS = 2**17
"""Multiply-adds per block of an all-row product (``QuadraticSet._rowdot``)."""

_EPS = np.finfo(float).eps
_SAFE_LOW, _SAFE_HIGH = 2.0**-500, 2.0**500


def _two_sum(a, b):
    """(s, e) with s = fl(a + b) and s + e = a + b exactly (Knuth)."""
    s = a + b
    v = s - a
    return s, (a - (s - v)) + (b - v)


def _split(a):
    c = 134217729.0 * a  # 2²⁷ + 1
    hi = c - (c - a)
    return hi, a - hi


def _two_product(a, b):
    """(p, e) with p = fl(a·b) and p + e = a·b exactly (Dekker; no overflow below 1e300)."""
    p = a * b
    a_hi, a_lo = _split(a)
    b_hi, b_lo = _split(b)
    return p, ((a_hi * b_hi - p) + a_hi * b_lo + a_lo * b_hi) + a_lo * b_lo


def default_origin(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """o per coordinate: 0 when [lower, upper] contains 0 or lies within one box width of it,
    else the centre of the side (see the module docstring)."""
    width = upper - lower
    distance = np.maximum(np.maximum(lower, -upper), 0.0)
    return np.where(distance <= width, 0.0, 0.5 * (lower + upper))


@dataclass(frozen=True)
class QuadraticViolation:
    """One violated constraint at a point.

    ``value`` is the normalised value (> 0 violated); ``amount`` the same in the row's own
    units (value · ρ). Box sides have ``row = -1``, ``coordinate`` set, ``amount`` in θ units
    and ``value`` in scaled units (θ/d).
    """

    row: int
    t: float
    tag: int
    amount: float
    value: float
    coordinate: int = -1


@dataclass(frozen=True)
class QuadraticRows:
    """A copy of the stored rows (normalised homogeneous matrices, see the module docstring)."""

    Q: np.ndarray
    rho: np.ndarray
    kind: np.ndarray
    t: np.ndarray
    tag: np.ndarray


class QuadraticSet(BoxPrior):
    """Θ = {θ : lower ≤ θ ≤ upper, φ̃ᵀQ̂ᵢφ̃ ≤ 0 for every stored row i}, φ̃ = ((θ − o)/d, 1)."""

    def __init__(self, lower, upper, *, scale=None, origin=None, capacity: int = 256,
                 kind_tol: float = KIND_TOL):
        lower = finite_vector(lower, "lower")
        upper = finite_vector(upper, "upper", length=lower.shape[0])
        if np.any(lower >= upper):
            bad = np.flatnonzero(lower >= upper).tolist()
            raise InvalidInputError(
                f"box lower bound must be below the upper bound at every coordinate; not at "
                f"{bad} (fix a coordinate by substituting it into the constraints instead)"
            )
        n = lower.shape[0]
        if scale is None:
            scale = 0.5 * (upper - lower)
        scale = finite_vector(scale, "scale", length=n)
        if np.any(scale <= 0):
            raise InvalidInputError(f"scale must be positive, got {scale.tolist()}")
        too_large = scale > upper - lower
        if np.any(too_large):
            # rows normalised in units far larger than the box make every tolerance vacuous:
            # with scale 1e10 on [−1, 1], θ = 50 certified against θ² ≤ 0.25
            raise InvalidInputError(
                f"scale must not exceed the box width (it is the unit rows are normalised in); "
                f"coordinates {np.flatnonzero(too_large).tolist()} have scale "
                f"{scale[too_large].tolist()} > width {(upper - lower)[too_large].tolist()}")
        origin = default_origin(lower, upper) if origin is None \
            else finite_vector(origin, "origin", length=n)
        if isinstance(kind_tol, bool) or not isinstance(kind_tol, int | float | np.integer
                                                        | np.floating):
            raise InvalidInputError(f"kind_tol must be a number in [0, 1), got {kind_tol!r}")
        kind_tol = float(kind_tol)
        if not (np.isfinite(kind_tol) and 0 <= kind_tol < 1):
            raise InvalidInputError(f"kind_tol must lie in [0, 1), got {kind_tol}")
        self._lower, self._upper, self._scale, self._origin = lower, upper, scale, origin
        self._n = n
        self._n_prior = 0
        self._kind_tol = kind_tol
        k = n + 1
        # φ = T φ̃ maps the stored coordinates back to (θ, 1)
        self._T = np.zeros((k, k))
        self._T[np.arange(n), np.arange(n)] = scale
        self._T[:n, n] = origin
        self._T[n, n] = 1.0
        self._centred = bool(np.any(origin != 0))
        self._d_homogeneous = np.append(scale, 1.0)
        with np.errstate(over="ignore"):  # d ≳ 1e154: rows then take the scaled path
            self._d_outer = self._d_homogeneous[:, None] * self._d_homogeneous[None, :]
        self._rows = GrowableRows({"Q": ((k, k), float), "rho": ((), float),
                                   "kind": ((), np.int8), "t": ((), float),
                                   "tag": ((), np.int64)}, max(row_capacity(capacity), 16))

    @classmethod
    def box(cls, lower, upper, *, scale=None, origin=None, capacity: int = 256,
            kind_tol: float = KIND_TOL) -> QuadraticSet:
        """The prior Θ₀ = [lower, upper] (vectors, or scalars broadcast against each other)."""
        lower_arr = np.atleast_1d(real_array(lower, "lower"))
        upper_arr = np.atleast_1d(real_array(upper, "upper"))
        try:
            lower_arr, upper_arr = np.broadcast_arrays(lower_arr, upper_arr)
        except ValueError as exc:
            raise InvalidInputError(
                f"box lower and upper must be numeric vectors of one length (or scalars): {exc}"
            ) from exc
        return cls(lower_arr.copy(), upper_arr.copy(), scale=scale, origin=origin,
                   capacity=capacity, kind_tol=kind_tol)

    # ------------------------------------------------------------------ properties
    @property
    def scale(self) -> np.ndarray:
        """d: the coordinate scale (x = (θ − o)/d) in which rows are normalised and problems
        solved."""
        return self._scale.copy()

    @property
    def origin(self) -> np.ndarray:
        """o: the centre of the stored coordinates x = (θ − o)/d (see the module docstring)."""
        return self._origin.copy()

    def to_coordinates(self, theta) -> np.ndarray:
        """x = (θ − o)/d for one point (n,) or many (..., n): the coordinates of the rows."""
        return (np.asarray(theta, dtype=float) - self._origin) / self._scale

    def from_coordinates(self, x) -> np.ndarray:
        """θ = o + d·x, the inverse of ``to_coordinates``."""
        return self._origin + self._scale * np.asarray(x, dtype=float)

    @property
    def n_constraints(self) -> int:
        """Stored rows (prior and data, linear and quadratic), not counting the box."""
        return self._rows.m

    # ------------------------------------------------------------------ streaming updates
    def add_quadratic(self, A, B, C, t=None, *, tag=None, prior: bool = False) -> slice:
        """Append rows θᵀAθ − 2θᵀB + C ≤ 0; returns their index range.

        ``A`` is (n, n) or (m, n, n) and symmetric, ``B`` (n,) or (m, n), ``C`` a scalar or
        (m,). O(n³) per row (normalisation and classification), no solver. A rejected update
        raises InvalidInputError and leaves the set unchanged.
        """
        A, B, C = self._validate_quadratic(A, B, C)
        m = A.shape[0]
        k = self._n + 1
        Q = np.empty((m, k, k))
        Q[:, :-1, :-1] = A
        Q[:, :-1, -1] = -B
        Q[:, -1, :-1] = -B
        Q[:, -1, -1] = C
        return self._append(Q, None, time_stamps(t, m), integer_tags(tag, m), prior)

    def add_quadratic_lean(self, A, B, C, t=None, tag=None) -> slice:
        """The loop's append: the rows ``add_quadratic`` would store, with cheaper checks.

        The fast path takes what a loop passes every sample: float64 arrays A (m, n, n),
        B (m, n), C (m,), a float (or None) ``t`` and an integer array (or None) ``tag``. It
        checks their shapes, the finiteness of the new numbers, A's symmetry and the tags'
        range, and then runs the same normalisation and classification as ``add_quadratic``,
        so the stored rows are bit for bit the same. Anything else (lists, scalars, other
        dtypes, a bad value) is handed to ``add_quadratic``, which raises the same
        InvalidInputError it always does; a rejected update leaves the set unchanged.
        """
        n = self._n
        if not (type(A) is np.ndarray and type(B) is np.ndarray and type(C) is np.ndarray
                and A.dtype == np.float64 and B.dtype == np.float64 and C.dtype == np.float64
                and A.ndim == 3 and A.shape[1:] == (n, n) and B.shape == (A.shape[0], n)
                and C.shape == (A.shape[0],)):
            return self.add_quadratic(A, B, C, t, tag=tag)
        m = A.shape[0]
        if t is not None and not (isinstance(t, float) and np.isfinite(t)):
            return self.add_quadratic(A, B, C, t, tag=tag)
        if tag is not None and not (type(tag) is np.ndarray and tag.dtype == np.int64
                                    and tag.shape == (m,)):
            return self.add_quadratic(A, B, C, t, tag=tag)
        if not (np.isfinite(A).all() and np.isfinite(B).all() and np.isfinite(C).all()):
            return self.add_quadratic(A, B, C, t, tag=tag)  # raises, naming the entry
        if m and n > 1:
            asym = np.abs(A - A.transpose(0, 2, 1)).max(axis=(1, 2))
            if (asym > SYMMETRY_TOL * np.abs(A).max(axis=(1, 2))).any():
                return self.add_quadratic(A, B, C, t, tag=tag)  # raises, naming the row
        if tag is not None and m and not (tag.max() < TAG_LIMIT and tag.min() > -TAG_LIMIT):
            return self.add_quadratic(A, B, C, t, tag=tag)
        k = n + 1
        Q = np.empty((m, k, k))
        Q[:, :-1, :-1] = A
        Q[:, :-1, -1] = -B
        Q[:, -1, :-1] = -B
        Q[:, -1, -1] = C
        stamps = np.full(m, np.nan if t is None else float(t))
        tags = np.full(m, -1, dtype=np.int64) if tag is None else tag.copy()
        return self._append(Q, None, stamps, tags, False)

    def add_halfspaces_lean(self, G, h, t=None, *, tag=None) -> slice:
        """The loop's name for ``add_halfspaces`` (``Supervisor.observe_halfspaces`` streams
        through it): linear rows in a quadratic set are not the per-sample path, so this is the
        validating append itself."""
        return self.add_halfspaces(G, h, t, tag=tag)

    def add_halfspaces(self, G, h, t=None, *, tag=None, prior: bool = False) -> slice:
        """Append linear rows Gθ ≤ h (as in HalfspaceSet); returns their index range.

        ``prior=True`` marks rows of Θ₀; they survive ``reset()`` and must come before data.
        """
        G = finite_matrix(G, "G", self._n)
        m = G.shape[0]
        h = per_row(h, "h", m)
        k = self._n + 1
        Q = np.zeros((m, k, k))
        Q[:, :-1, -1] = 0.5 * G
        Q[:, -1, :-1] = 0.5 * G
        Q[:, -1, -1] = -h
        return self._append(Q, _LINEAR, time_stamps(t, m), integer_tags(tag, m), prior)

    def _validate_quadratic(self, A, B, C):
        n = self._n
        A, B, C = real_array(A, "A"), real_array(B, "B"), real_array(C, "C")
        if A.ndim == 2:
            A = A[None]
        if A.ndim != 3 or A.shape[1:] != (n, n):
            raise InvalidInputError(
                f"A must have shape ({n}, {n}) or (m, {n}, {n}) for a {n}-parameter set, "
                f"got {A.shape}"
            )
        m = A.shape[0]
        if B.ndim == 1:
            B = B[None]
        if B.shape != (m, n):
            raise InvalidInputError(f"B must have shape ({n},) or ({m}, {n}), got {B.shape}")
        if C.ndim == 0:
            C = np.full(m, float(C))
        if C.shape != (m,):
            raise InvalidInputError(f"C must be a scalar or have shape ({m},), got {C.shape}")
        for name, arr in (("A", A), ("B", B), ("C", C)):
            if not np.isfinite(arr).all():
                bad = np.argwhere(~np.isfinite(arr))[:3].tolist()
                raise InvalidInputError(f"{name} contains NaN or inf at {bad}")
        asym = np.max(np.abs(A - A.transpose(0, 2, 1)), axis=(1, 2))
        size = np.max(np.abs(A), axis=(1, 2))
        bad = np.flatnonzero(asym > SYMMETRY_TOL * size)
        if bad.size:
            i = int(bad[0])
            raise InvalidInputError(
                f"A is not symmetric at row {i}: max|A − Aᵀ| = {asym[i]:.3g} exceeds "
                f"{SYMMETRY_TOL:g} · max|A| = {SYMMETRY_TOL * size[i]:.3g}; pass the "
                "symmetric part (A + Aᵀ)/2 if that is what you mean"
            )
        # not symmetrised here: (A + Aᵀ)/2 rounds, and on a box far from 0 that rounding of
        # the cross terms times θᵢθⱼ ≈ 1e13 would move the row; _normalise keeps the given
        # quadratic form exact where it matters (the centred constant and linear terms)
        return A, B, C

    def _append(self, Q, kind, t, tag, prior: bool) -> slice:
        if prior and self._rows.m > self._n_prior:
            raise InvalidInputError("prior rows must be added before any data row")
        if Q.shape[0] == 0:  # a sample that gave no constraint: nothing to store
            return slice(self._rows.m, self._rows.m)
        Q, rho = self._normalise(Q)
        kinds = np.full(Q.shape[0], _LINEAR, dtype=np.int8) if kind is not None \
            else self._classify(Q[:, :-1, :-1])
        sl = self._rows.append({"Q": Q, "rho": rho, "kind": kinds, "t": t, "tag": tag})
        if prior:
            self._n_prior = sl.stop
        return sl

    def _normalise(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Q̂, ρ) of rows given in θ units: Q̂ = TᵀQT/ρ with ‖Q̂‖_F = 1.

        Each row is first divided by the power of two of its largest entry, then again after
        T is applied: both divisions are exact, so the norm is taken of entries of size
        about 1 and neither overflows (1e200) nor underflows (1e-170). ρ is the product of the
        three factors; a row whose transformed entries are not finite, or all underflow to
        zero, or whose ρ leaves the floating-point range, is refused by its index.
        """
        m = Q.shape[0]
        if not self._centred:
            # the common case in a few NumPy calls: when every transformed row's largest entry
            # lies in [2⁻⁵⁰⁰, 2⁵⁰⁰] its norm can neither overflow nor underflow unscaled
            with np.errstate(over="ignore", invalid="ignore", under="ignore"):
                direct = Q * self._d_outer
                direct = 0.5 * (direct + direct.transpose(0, 2, 1))
                size = np.max(np.abs(direct.reshape(m, -1)), axis=1)
            if np.all((size >= _SAFE_LOW) & (size <= _SAFE_HIGH)):
                rho = np.sqrt(np.einsum("mij,mij->m", direct, direct))
                direct /= rho[:, None, None]
                return direct, rho
        given = np.max(np.abs(Q.reshape(m, -1)), axis=1)
        zero = given == 0
        _, e_given = np.frexp(np.where(zero, 1.0, given))
        Q = np.ldexp(Q, -e_given[:, None, None])
        with np.errstate(over="ignore", invalid="ignore", under="ignore"):
            if self._centred:
                Q = self._centre(Q)
            else:  # T is diagonal: no cancellation; d applied twice, as d² may overflow
                Q = Q * self._d_homogeneous[None, :, None] * self._d_homogeneous[None, None, :]
            Q = 0.5 * (Q + Q.transpose(0, 2, 1))
            size = np.max(np.abs(Q.reshape(m, -1)), axis=1)
            degenerate = ~zero & ~(np.isfinite(size) & (size > 0))
            _, e_coord = np.frexp(np.where(degenerate | zero, 1.0, size))
            Q = np.ldexp(Q, -e_coord[:, None, None])
            norm = np.sqrt(np.einsum("mij,mij->m", Q, Q))
            rho = np.ldexp(norm, e_given + e_coord)
        degenerate |= ~zero & ~(np.isfinite(rho) & (rho > 0))
        if degenerate.any():
            i = int(np.flatnonzero(degenerate)[0])
            raise InvalidInputError(
                f"row {i} of this update cannot be represented in the set's coordinates "
                f"x = (θ − origin)/scale: after exact power-of-two scaling its entries or its "
                f"norm leave the floating-point range (scale {self._scale.tolist()}); rescale "
                "θ (a box of a more moderate size) or the row"
            )
        Q /= np.where(zero, 1.0, norm)[:, None, None]
        rho[zero] = 1.0  # an exactly zero row holds everywhere; kept, with value 0
        return Q, rho

    def _centre(self, Q: np.ndarray) -> np.ndarray:
        """TᵀQT for a nonzero origin, with the last row and column in double-double (the A
        block is symmetrised by the caller).

        Shifting the origin is where the digits go: on a box near 1e9 the constant term
        oᵀAo + 2qᵀo + c of a row cancels from about 1e18 down to the box's own size, and in
        plain floating point the stored row would no longer be the row given (a proven
        "empty" about the stored row would then be wrong about the user's). With
        u = Ao + q and c' = oᵀu + qᵀo + c accumulated as error-free sums and products
        (TwoSum, Dekker's TwoProduct) the error is about eps·|result| + eps²·Σ|terms|. The
        loops run over the n + 1 entries of a row, vectorised over the rows.
        """
        n = self._n
        o, d = self._origin, self._scale
        A, q, c = Q[:, :n, :n], Q[:, :n, n], Q[:, n, n]
        out = np.empty_like(Q)
        out[:, :n, :n] = A * d[None, :, None] * d[None, None, :]
        # u = ½(A + Aᵀ)o + q, from both triangles as given (halving is exact), so that
        # oᵀu = oᵀAo exactly even when A is symmetric only up to round-off
        u_hi, u_lo = q.copy(), np.zeros_like(q)
        for j in range(n):
            for column in (A[:, :, j], A[:, j, :]):
                p, e = _two_product(column, o[j])
                u_hi, s = _two_sum(u_hi, 0.5 * p)
                u_lo += s + 0.5 * e
        c_hi, c_lo = c.copy(), np.zeros_like(c)
        for i in range(n):
            p, e = _two_product(u_hi[:, i], o[i])
            c_hi, s = _two_sum(c_hi, p)
            c_lo += s + e + u_lo[:, i] * o[i]
            p, e = _two_product(q[:, i], o[i])
            c_hi, s = _two_sum(c_hi, p)
            c_lo += s + e
        b = (u_hi + u_lo) * d[None, :]
        out[:, :n, n] = b
        out[:, n, :n] = b
        out[:, n, n] = c_hi + c_lo
        return out

    def _classify(self, A_scaled: np.ndarray) -> np.ndarray:
        eig = np.linalg.eigvalsh(A_scaled)
        size = np.max(np.abs(eig), axis=1)
        zero = self._kind_tol * size
        kinds = np.full(eig.shape[0], _CONVEX, dtype=np.int8)
        kinds[eig[:, 0] <= zero] = _DEGENERATE
        kinds[eig[:, 0] < -zero] = _NONCONVEX
        kinds[size == 0] = _DEGENERATE
        return kinds

    # ------------------------------------------------------------------ forgetting
    def reset(self) -> None:
        """Discard every data row (prior rows stay)."""
        self._rows.truncate(self._n_prior)

    def forget_before(self, t: float) -> int:
        """Drop data rows stamped earlier than ``t`` (a sliding window). Returns how many."""
        t = time_value(t, "forget_before's t")
        p = self._n_prior
        keep = np.ones(self._rows.m, dtype=bool)
        keep[p:] = ~(self._rows.live("t")[p:] < t)
        dropped = int(keep.size - np.count_nonzero(keep))
        if dropped:
            self._rows.compact(keep)
        return dropped

    def _drop(self, drop: np.ndarray) -> None:
        """Remove the data rows flagged in ``drop`` (a mask over all live rows)."""
        keep = ~drop
        keep[: self._n_prior] = True
        self._rows.compact(keep)

    # ------------------------------------------------------------------ exact queries
    def _lift(self, theta: np.ndarray) -> np.ndarray:
        return np.append((theta - self._origin) / self._scale, 1.0)

    @staticmethod
    def _rowdot(flat: np.ndarray, vec: np.ndarray) -> np.ndarray:
        """flat @ vec in blocks of ROWDOT_BLOCK rows. One product over more than about 2¹⁸
        multiply-adds goes to OpenBLAS's threaded path, which on 2 cores shared with other
        work measured 24 ms at 57,000 rows (n = 2) against 0.22 ms in blocks: every all-row
        check (values, certify, contains) and every selection round pays it. Blocks of the
        same rows give the same kernel per row whatever the set's size."""
        m = flat.shape[0]
        block = max(1024, ROWDOT_MULTIPLY_ADDS // max(flat.shape[1], 1))
        if m <= block:
            return flat @ vec
        out = np.empty(m)
        for start in range(0, m, block):
            np.matmul(flat[start:start + block], vec, out=out[start:start + block])
        return out

    def _flat(self) -> np.ndarray:
        Q = self._rows.live("Q")
        return Q.reshape(Q.shape[0], (self._n + 1) ** 2)

    def values(self, theta) -> np.ndarray:
        """Normalised value φ̃ᵀQ̂ᵢφ̃ of every stored row at θ (≤ 0 satisfied). O(n² m)."""
        theta = theta_vector(theta, self._n)
        phi = self._lift(theta)
        return self._rowdot(self._flat(), np.outer(phi, phi).ravel())

    def worst_violation(self, theta, start: int = 0) -> tuple[float, int]:
        """Largest normalised value among rows ``start:`` and its row; (−inf, −1) if none.

        The per-sample check: O(n² × new rows), no solver. A NaN value (only from a NaN θ)
        is reported as the worst, so it never passes for satisfied.
        """
        if isinstance(start, bool) or not isinstance(start, int | np.integer) or start < 0:
            raise InvalidInputError(f"start must be a non-negative integer row index, got "
                                    f"{start!r}")
        m = self._rows.m
        if start >= m:
            return -np.inf, -1
        phi = self._lift(point(theta, self._n))
        Q = self._rows.live("Q")[start:]
        v = self._rowdot(Q.reshape(Q.shape[0], -1), np.outer(phi, phi).ravel())
        i = int(np.argmax(v))  # np.argmax returns the first NaN, if any
        return float(v[i]), int(start) + i

    def box_violation(self, theta) -> float:
        """Largest box violation at θ in scaled units (θ/d); negative inside, NaN for NaN."""
        theta = point(theta, self._n)
        return float(np.max(np.concatenate([(self._lower - theta) / self._scale,
                                            (theta - self._upper) / self._scale])))

    def max_violation(self, theta) -> float:
        """max(box violation, largest row value) at θ: ≤ 0 means θ is in the set."""
        worst, _ = self.worst_violation(theta)
        return float(np.max([self.box_violation(theta), worst]))  # NumPy: NaN propagates

    def rounding_bound(self, theta) -> float:
        """r(θ) = 2((n+1)² + 4)·eps·(1 + ‖x‖²), x = (θ − o)/d: a bound on |computed − exact|
        of every stored row's normalised value at θ.

        Derivation (eps = unit round-off · 2, ``np.finfo(float).eps``; k = n + 1, N = k²).
        x_j = (θ_j − o_j)/d_j takes two roundings, so each computed φ̃_iφ̃_j carries a relative
        error of at most 5 roundings. The value is a dot product of N terms Q̂_ij·φ̃_iφ̃_j,
        whose floating-point sum errs by at most γ_N Σ|Q̂_ij||φ̃_iφ̃_j| (γ_N = N·eps/(1−N·eps)).
        By Cauchy–Schwarz Σ|Q̂_ij||φ̃_iφ̃_j| ≤ ‖Q̂‖_F‖φ̃φ̃ᵀ‖_F = ‖φ̃‖² = 1 + ‖x‖² (‖Q̂‖_F = 1).
        Together: |error| ≤ (N + 5)·eps·(1 + ‖x‖²) to first order. Storing a row rounds each
        entry of Q̂ at most about 4 times relative to itself (d_i·A_ij·d_j, the symmetrisation,
        the division by the norm; the centred last row and column are accumulated in
        double-double, see ``_centre``), which adds at most 4·eps·(1 + ‖x‖²) by the same
        Cauchy–Schwarz step. 2(N + 4) ≥ N + 9 for every n ≥ 1, so r(θ) bounds the difference
        between the computed value and the exact value of the row *as given*, divided by its
        ρ, up to second-order terms (eps²·Σ|terms| of the centring, negligible unless
        ‖o/d‖² approaches 1/eps: a box narrower than 1e-8 of its distance from 0).
        """
        x = (np.asarray(theta, dtype=float) - self._origin) / self._scale
        k = self._n + 1
        return float(2.0 * (k * k + 4) * _EPS * (1.0 + x @ x))

    def certify(self, theta, tol: float = DEFAULT_TOL) -> Certificate:
        """Check θ itself against every stored row and the box, with a rounding bound.

        ``max_violation`` = max(0, max over rows of the computed value plus ``rounding_bound``,
        max over box sides of the computed violation in units of d plus its rounding); it is a
        proven upper bound on every stored row's value and on the box violation at θ.
        ``certified`` ⇔ ``max_violation ≤ tol`` (normalised units). NaN anywhere (θ or a
        row) gives ``certified=False`` and NaN. ``slack`` = −values at θ. O(n² m).
        """
        tol = tolerance(tol)
        theta = real_array(theta, "theta")
        if theta.shape != (self._n,):
            raise InvalidInputError(f"theta must have length {self._n}, got shape {theta.shape}")
        phi = self._lift(theta)
        v = self._rowdot(self._flat(), np.outer(phi, phi).ravel())
        row_bound = np.max(v, initial=-np.inf) + self.rounding_bound(theta)
        # the box sides are compared in θ itself: a difference and a division, each exactly
        # signed and at most one rounding off
        box = np.concatenate([(self._lower - theta) / self._scale,
                              (theta - self._upper) / self._scale])
        box_bound = np.max(box + 2.0 * _EPS * np.abs(box))
        worst = float(np.max([row_bound, box_bound, 0.0]))  # np.max propagates NaN
        return Certificate(bool(worst <= tol), worst, -v)

    def contains(self, theta, tol: float = DEFAULT_TOL) -> bool:
        """Whether θ satisfies the box and every stored row within ``tol`` (normalised units
        for rows, units of d for the box), exactly for the stored rows: rows whose computed
        value lies within ``rounding_bound`` of ``tol`` are re-decided in rational arithmetic,
        so the answer does not depend on where a row sits in storage (pruning and forgetting
        move rows) or on the BLAS kernel. A NaN row never passes. ``certify`` adds the rounding
        bound, so a certified point is always contained."""
        tol = tolerance(tol)
        theta = theta_vector(theta, self._n)
        return not self._violated(theta, tol)[0].size and not self._box_violated(theta, tol)

    def _violated(self, theta: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
        """The rows violated at θ beyond ``tol``, exactly (see ``contains``), and the computed
        values."""
        v = self.values(theta)
        r = self.rounding_bound(theta)
        surely = ~(v <= tol + r)  # NaN included
        near = np.flatnonzero((v > tol - r) & ~surely)
        if near.size:
            exact = self._exact_values(theta, near)
            limit = Fraction(tol)
            surely[near[[e > limit for e in exact]]] = True
        return np.flatnonzero(surely), v

    def _exact_values(self, theta: np.ndarray, rows: np.ndarray) -> list[Fraction]:
        """φ̃ᵀQ̂φ̃ of the given stored rows at θ in rational arithmetic (φ̃ = ((θ − o)/d, 1)
        exactly; the stored entries are exact rationals)."""
        phi = [(Fraction(float(t)) - Fraction(float(o))) / Fraction(float(d))
               for t, o, d in zip(theta, self._origin, self._scale, strict=True)] + [Fraction(1)]
        Q = self._rows.live("Q")
        k = len(phi)
        out = []
        for i in rows:
            q = Q[i]
            out.append(sum(Fraction(float(q[a, b])) * phi[a] * phi[b]
                           for a in range(k) for b in range(k)))
        return out

    def _box_violated(self, theta: np.ndarray, tol: float) -> bool:
        """lower − tol·d ≤ θ ≤ upper + tol·d, decided exactly."""
        t = Fraction(tol)
        for j in range(self._n):
            x, d = Fraction(float(theta[j])), Fraction(float(self._scale[j]))
            if x < Fraction(float(self._lower[j])) - t * d or (
                    x > Fraction(float(self._upper[j])) + t * d):
                return True
        return False

    def violations(self, theta, tol: float = 0.0) -> list[QuadraticViolation]:
        """Every violated row and box side at θ, worst (largest normalised value) first: the
        rows ``contains`` finds violated (exactly, near the threshold)."""
        tol = tolerance(tol)
        theta = theta_vector(theta, self._n)
        records: list[QuadraticViolation] = []
        for j in np.flatnonzero((self._lower - theta) / self._scale > tol):
            d = float(self._lower[j] - theta[j])
            records.append(QuadraticViolation(-1, float("nan"), -1, d, d / self._scale[j], int(j)))
        for j in np.flatnonzero((theta - self._upper) / self._scale > tol):
            d = float(theta[j] - self._upper[j])
            records.append(QuadraticViolation(-1, float("nan"), -1, d, d / self._scale[j], int(j)))
        violated, v = self._violated(theta, tol)  # the rows ``contains`` finds violated
        rho, t, tag = self._rows.live("rho"), self._rows.live("t"), self._rows.live("tag")
        for i in violated:  # a NaN value is reported, not skipped
            records.append(QuadraticViolation(int(i), float(t[i]), int(tag[i]),
                                              float(v[i] * rho[i]), float(v[i])))
        records.sort(key=lambda r: -r.value)
        return records

    def describe_row(self, i: int) -> tuple[float, int, float]:
        """(time stamp, tag, ρ) of row i; ρ · (normalised value) is the value in row units."""
        i = row_index(i, self._rows.m)
        return (float(self._rows.live("t")[i]), int(self._rows.live("tag")[i]),
                float(self._rows.live("rho")[i]))

    def kinds(self) -> np.ndarray:
        """Class of every stored row: "linear", "convex", "degenerate" or "nonconvex"."""
        return np.asarray(KINDS)[self._rows.live("kind")]

    def original(self, i: int) -> tuple[np.ndarray, np.ndarray, float]:
        """(A, B, C) of row i in θ units, divided by ρ (the row as stored, back-transformed)."""
        i = row_index(i, self._rows.m)
        T_inv = np.linalg.inv(self._T)
        Q = T_inv.T @ self._rows.live("Q")[i] @ T_inv
        return Q[:-1, :-1], -Q[:-1, -1], float(Q[-1, -1])

    def rows(self) -> QuadraticRows:
        r = self._rows
        return QuadraticRows(r.live("Q").copy(), r.live("rho").copy(), r.live("kind").copy(),
                             r.live("t").copy(), r.live("tag").copy())

    def _live(self):
        """Live views (Q̂, kind) for the selection code (read-only use)."""
        return self._rows.live("Q"), self._rows.live("kind")

    def copy(self) -> QuadraticSet:
        other = QuadraticSet(self._lower, self._upper, scale=self._scale, origin=self._origin,
                             capacity=max(self._rows.m, 16), kind_tol=self._kind_tol)
        other._load_rows(self.rows(), self._n_prior)
        return other

    def _load_rows(self, rows: QuadraticRows, n_prior: int) -> None:
        self._rows.truncate(0)
        self._rows.append({"Q": rows.Q, "rho": rows.rho, "kind": rows.kind, "t": rows.t,
                           "tag": rows.tag})
        self._n_prior = n_prior

    # ------------------------------------------------------------------ solver-backed queries
    def deepest_point(self, solver=None, *, previous=None, working_set=None,
                      tol: float = DEFAULT_TOL) -> Solution:
        """The point of largest minimum normalised slack (SPEC §2.3), certified.

        Convex rows: one convex problem, solved to global optimality from any start by
        constraint generation. Nonconvex rows: the convex–concave procedure from ``previous``
        (then from a few deterministic starts), each step a convex inner restriction.
        ``figure`` is the minimum normalised slack at the returned θ (≥ 0: inside), which is
        certified by ``certify(θ, tol)``. Status ``infeasible`` only with a verified S-lemma
        certificate (``outer_bound``, eigenvalue recomputed in NumPy); otherwise a point that
        does not certify is ``optimal_inaccurate`` (``certified`` False) and no point at all
        ``undecided``.
        """
        from ..select.quadratic import deepest_point

        tol = tolerance(tol)
        if previous is not None:
            previous = theta_vector(previous, self._n)
        if working_set is not None:
            working_set = _row_hint(working_set)
        return deepest_point(self, solver=solver, previous=previous, working_set=working_set,
                             tol=tol)

    def project(self, theta, solver=None, *, tol: float = DEFAULT_TOL,
                margin: float = 0.0) -> Solution:
        """Nearest point (in scaled units θ/d) of the set to θ, certified; ``figure`` = that
        distance. With nonconvex rows: nearest point of a convex inner restriction, refined by
        the convex–concave procedure (a local answer). ``margin`` ≥ 0: nearest point with every
        row tightened to v(θ) ≤ −margin·(1 + |x|²), a margin on the rows' Rayleigh quotient
        that is the same at every scale of θ (plain projection when no such point exists)."""
        from ..select.quadratic import project

        theta = theta_vector(theta, self._n)
        return project(self, theta, solver=solver, tol=tolerance(tol),
                       margin=tolerance(margin, "margin"))

    def outer_bound(self, solver=None, *, rows=None, box: bool = True):
        """A convex outer bound by the S-lemma (Shor SDP, cvxpy with ``solver`` "clarabel" or
        "scs"), verified in NumPy: either a proof of emptiness or (``box=True``) a proven outer
        box of the set. ``rows`` restricts it to some rows (still a valid bound). See
        ``select/quadratic_bounds.py``."""
        from ..select.quadratic_bounds import outer_bound

        return outer_bound(self, solver=solver, rows=rows, box=box)

    def is_empty(self, solver=None, tol: float = DEFAULT_TOL) -> bool:
        """True when emptiness is proven; False when a certified point is found.

        Raises SolverBackendError when neither happens (no certified point found and no
        S-lemma certificate): that is an open question, not an answer.
        """
        result = self.deepest_point(solver, tol=tolerance(tol))
        if result.status == "infeasible":
            return True
        if result.ok:
            return False
        from ..errors import SolverBackendError

        raise SolverBackendError(
            f"emptiness undecided ({result.status}: {result.message}); no certified point was "
            "found and the S-lemma bound proves nothing"
        )

    def prune(self, solver=None, *, tol: float = DEFAULT_TOL, method: str = "sdp") -> int:
        """Drop data rows proven redundant by rows at least as new (so that no later
        ``forget_before`` changes a membership answer); returns how many.

        ``method="sdp"``: S-lemma outer boxes (up to 4(1 + 2n) small SDPs through cvxpy; tight,
        slow: ``select/quadratic_bounds.prune``). ``method="box"``: the prior box intersected
        with the convex rows' ellipsoid boxes (NumPy only, O(rows), cheap enough for every
        event: ``select/quadratic_bounds.prune_box``). Either never changes a membership
        answer of ``contains(θ, tol′)`` for tol′ ≤ tol."""
        from ..select.quadratic_bounds import prune, prune_box

        tol = tolerance(tol)
        if method == "box":
            return prune_box(self, tol=tol)
        if method == "sdp":
            return prune(self, solver=solver, tol=tol)
        raise InvalidInputError(f"unknown prune method {method!r}; choose 'sdp' or 'box'")

    # ------------------------------------------------------------------ persistence
    def save(self, path) -> None:
        """Write an ``.npz`` file (NumPy arrays plus a JSON header; no pickle), format
        version 2 (with the origin)."""
        rows = self.rows()
        header = {"format": _FORMAT, "version": _FORMAT_VERSION, "n": self._n,
                  "n_prior": self._n_prior, "kind_tol": self._kind_tol}
        with open(Path(path), "wb") as fh:
            np.savez(fh, header=np.array(json.dumps(header)), lower=self._lower,
                     upper=self._upper, scale=self._scale, origin=self._origin, Q=rows.Q,
                     rho=rows.rho, kind=rows.kind, t=rows.t, tag=rows.tag)

    @classmethod
    def load(cls, path) -> QuadraticSet:
        """Read a file written by ``save`` (version 1 or 2), checking every field: a file
        that is truncated, inconsistent or not normalised raises InvalidInputError naming the
        field, and nothing of it is trusted before it is checked."""
        arrays, header = _read_archive(path)
        version = header["version"]
        fail = _field_error(path)
        n = header["n"]
        k = n + 1
        for name in ("lower", "upper", "scale") + (("origin",) if version >= 2 else ()):
            arr = arrays[name]
            if arr.dtype.kind != "f" or arr.shape != (n,) or not np.isfinite(arr).all():
                raise fail(name, f"must be {n} finite floats, got {arr.dtype} {arr.shape}")
        Q = arrays["Q"]
        if Q.dtype.kind != "f" or Q.ndim != 3 or Q.shape[1:] != (k, k):
            raise fail("Q", f"must be floats of shape (m, {k}, {k}), got {Q.dtype} {Q.shape}")
        m = Q.shape[0]
        for name, kinds in (("rho", "f"), ("kind", "iu"), ("t", "f"), ("tag", "iu")):
            arr = arrays[name]
            if arr.dtype.kind not in kinds or arr.shape != (m,):
                expected = "floats" if kinds == "f" else "integers"
                raise fail(name, f"must be {m} {expected} (one per row), got {arr.dtype} "
                                 f"{arr.shape}")
        if not 0 <= header["n_prior"] <= m:
            raise fail("n_prior", f"must lie in 0..{m} (the row count), got {header['n_prior']}")
        if not np.isfinite(Q).all():
            raise fail("Q", f"holds NaN or inf in rows "
                            f"{np.flatnonzero(~np.isfinite(Q).all(axis=(1, 2)))[:5].tolist()}")
        # version 1 scaled the two triangles in different orders: symmetric up to round-off
        asymmetric = np.max(np.abs(Q - Q.transpose(0, 2, 1)), axis=(1, 2), initial=0.0) \
            > 4.0 * _EPS * np.max(np.abs(Q), axis=(1, 2), initial=0.0)
        if asymmetric.any():
            raise fail("Q", f"is not symmetric in rows {np.flatnonzero(asymmetric)[:5].tolist()}")
        norm = np.sqrt(np.einsum("mij,mij->m", Q, Q))
        zero = ~np.any(Q != 0, axis=(1, 2))
        bad = ~zero & (np.abs(norm - 1.0) > 4.0 * k * k * _EPS)
        if bad.any():
            raise fail("Q", f"rows {np.flatnonzero(bad)[:5].tolist()} are not normalised "
                            "(Frobenius norm 1 up to round-off)")
        rho = arrays["rho"]
        if not (np.isfinite(rho).all() and np.all(rho > 0)):
            raise fail("rho", "must be finite and positive in every row")
        kind = arrays["kind"]
        if np.any((kind < 0) | (kind >= len(KINDS))):
            raise fail("kind", f"must lie in 0..{len(KINDS) - 1} ({', '.join(KINDS)})")
        if np.isinf(arrays["t"]).any():
            raise fail("t", "time stamps must be finite or NaN (unstamped)")
        try:
            tag = integer_tags(arrays["tag"], m)  # refuses values int64 cannot hold
        except InvalidInputError as exc:
            raise fail("tag", str(exc)) from exc
        try:
            S = cls(arrays["lower"], arrays["upper"], scale=arrays["scale"],
                    origin=arrays["origin"] if version >= 2 else np.zeros(n),
                    capacity=max(m, 16), kind_tol=header["kind_tol"])
        except InvalidInputError as exc:
            raise InvalidInputError(f"{path}: box, scale, origin or kind_tol: {exc}") from exc
        S._load_rows(QuadraticRows(Q, rho, kind.astype(np.int8), arrays["t"],
                                   tag), header["n_prior"])
        return S

    def __repr__(self) -> str:
        counts = {k: int(np.count_nonzero(self._rows.live("kind") == i))
                  for i, k in enumerate(KINDS)}
        return (f"QuadraticSet(n={self._n}, rows={self._rows.m}, prior_rows={self._n_prior}, "
                + ", ".join(f"{k}={v}" for k, v in counts.items()) + ")")


_ARRAYS = ("lower", "upper", "scale", "Q", "rho", "kind", "t", "tag")
_HEADER = {"format": str, "version": int, "n": int, "n_prior": int, "kind_tol": float}


def _row_hint(working_set) -> np.ndarray:
    """A working-set hint: a 1-D array of integer row indices (indices that no longer exist,
    e.g. after forgetting, are ignored by the solver)."""
    arr = np.asarray(working_set)
    if arr.ndim != 1 or (arr.size and arr.dtype.kind not in "iu"):
        raise InvalidInputError(
            "working_set must be a 1-D array of integer row indices (e.g. a previous "
            f"Solution.working_set), got {np.asarray(working_set).dtype} of shape {arr.shape}"
        )
    return arr.astype(np.int64)


def _field_error(path):
    def fail(name, problem):
        return InvalidInputError(f"{path}: not a valid saved QuadraticSet: field {name!r} "
                                 f"{problem}")
    return fail


def _read_fields(data, fail) -> tuple[dict, dict[str, np.ndarray]]:
    """The header and the arrays of an open archive, after checking which fields it holds."""
    stored = set(data.files)
    if "header" not in stored:
        raise fail("header", "is missing")
    raw_header = data["header"]
    if raw_header.dtype.kind != "U" or raw_header.shape != ():
        raise fail("header", "must be one JSON string")
    header = json.loads(str(raw_header))
    version = header.get("version") if isinstance(header, dict) else None
    if version not in (1, _FORMAT_VERSION):
        raise fail("version", f"must be 1 or {_FORMAT_VERSION}, got {version!r:.40}")
    names = _ARRAYS + (("origin",) if version == 2 else ())
    missing = [k for k in names if k not in stored]
    if missing:
        raise fail(missing[0], "is missing")
    extra = sorted(stored - set(names) - {"header"})
    if extra:
        raise fail(extra[0], "is not a field of this format")
    return header, {k: data[k] for k in names}


def _read_archive(path) -> tuple[dict[str, np.ndarray], dict]:
    """The arrays and the checked header of a saved file (see ``QuadraticSet.load``)."""
    import zipfile

    fail = _field_error(path)
    try:
        # the file is opened here, not by np.load, which leaves it open when the archive is
        # truncated
        with open(Path(path), "rb") as fh:
            loaded = np.load(fh, allow_pickle=False)
            if not isinstance(loaded, np.lib.npyio.NpzFile):
                raise InvalidInputError(
                    f"{path}: not a saved QuadraticSet (not an .npz archive)")
            with loaded as data:
                header, arrays = _read_fields(data, fail)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        if isinstance(exc, InvalidInputError):
            raise
        raise InvalidInputError(f"{path}: not a saved QuadraticSet (truncated or corrupt: "
                                f"{exc})") from exc
    if not isinstance(header, dict):
        raise fail("header", f"must be a JSON object, got {header!r:.80}")
    unknown = sorted(set(header) - set(_HEADER))
    if unknown:
        raise fail(unknown[0], "is not a header key of this format")
    for key, kind in _HEADER.items():
        if key not in header:
            raise fail(key, "is missing from the header")
        value = header[key]
        ok = isinstance(value, kind) and not isinstance(value, bool)
        if kind is float:
            ok = isinstance(value, int | float) and not isinstance(value, bool)
        if not ok:
            raise fail(key, f"must be a JSON {kind.__name__}, got {value!r:.40}")
    if header["format"] != _FORMAT:
        raise fail("format", f"must be {_FORMAT!r}, got {header['format']!r:.80}")
    if header["n"] < 1:
        raise fail("n", f"must be a positive dimension, got {header['n']}")
    return arrays, header
