"""Quadratic unfalsified sets: a box prior intersected with streamed quadratic inequalities.

A data row is θᵀAθ − 2θᵀB + C ≤ 0 (SPEC §2.2, eq. 3.60–3.62). With φ = (θ, 1) it is φᵀQφ ≤ 0,
Q = [[A, −B], [−Bᵀ, C]]. Rows are stored in homogeneous form, in **scaled coordinates**
x = θ / d (d = ``scale``: by default the half-widths of the box, so the box is O(1) whatever
the units of θ) and **normalised** to unit Frobenius norm:

    Q̂ = D Q D / ρ,   D = diag(d, 1),   ρ = ‖D Q D‖_F,

so the normalised value v(θ) = φ̃ᵀQ̂φ̃, φ̃ = (θ/d, 1), is dimensionless and comparable between
rows; ρ (``describe_row``) turns it back into the row's own units. Linear rows gᵀθ ≤ h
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
from pathlib import Path

import numpy as np

from .._validate import (
    finite_matrix,
    finite_vector,
    integer_tags,
    per_row,
    theta_vector,
    time_stamps,
)
from ..errors import InvalidInputError
from ..solution import Solution
from ._box import BoxPrior
from ._storage import GrowableRows

DEFAULT_TOL = 1e-8
"""Membership tolerance in normalised units (rows) and scaled units θ/d (box)."""

SYMMETRY_TOL = 1e-9
"""A is accepted as symmetric when max|A − Aᵀ| ≤ SYMMETRY_TOL · max|A| (it is then symmetrised)."""

KIND_TOL = 1e-9
"""Eigenvalues of the scaled A within KIND_TOL · max|λ| of zero count as zero."""

KINDS = ("linear", "convex", "degenerate", "nonconvex")
_LINEAR, _CONVEX, _DEGENERATE, _NONCONVEX = range(4)

_FORMAT = "unfalsified_opt.QuadraticSet"
_FORMAT_VERSION = 1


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
    """Θ = {θ : lower ≤ θ ≤ upper, φ̃ᵀQ̂ᵢφ̃ ≤ 0 for every stored row i}, φ̃ = (θ/d, 1)."""

    def __init__(self, lower, upper, *, scale=None, capacity: int = 256,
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
        kind_tol = float(kind_tol)
        if not (np.isfinite(kind_tol) and 0 <= kind_tol < 1):
            raise InvalidInputError(f"kind_tol must lie in [0, 1), got {kind_tol}")
        self._lower, self._upper, self._scale = lower, upper, scale
        self._n = n
        self._n_prior = 0
        self._kind_tol = kind_tol
        k = n + 1
        self._rows = GrowableRows({"Q": ((k, k), float), "rho": ((), float),
                                   "kind": ((), np.int8), "t": ((), float),
                                   "tag": ((), np.int64)}, max(int(capacity), 16))

    @classmethod
    def box(cls, lower, upper, *, scale=None, capacity: int = 256,
            kind_tol: float = KIND_TOL) -> QuadraticSet:
        """The prior Θ₀ = [lower, upper] (vectors, or scalars broadcast against each other)."""
        try:
            lower_arr, upper_arr = np.broadcast_arrays(np.atleast_1d(np.asarray(lower, float)),
                                                       np.atleast_1d(np.asarray(upper, float)))
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"box lower and upper must be numeric vectors of one length (or scalars): {exc}"
            ) from exc
        return cls(lower_arr.copy(), upper_arr.copy(), scale=scale, capacity=capacity,
                   kind_tol=kind_tol)

    # ------------------------------------------------------------------ properties
    @property
    def scale(self) -> np.ndarray:
        """d: the coordinate scale (x = θ/d) in which rows are normalised and problems solved."""
        return self._scale.copy()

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
        try:
            A = np.asarray(A, dtype=float)
            B = np.asarray(B, dtype=float)
            C = np.asarray(C, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"A, B, C must be numeric: {exc}") from exc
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
        return 0.5 * (A + A.transpose(0, 2, 1)), B, C

    def _append(self, Q, kind, t, tag, prior: bool) -> slice:
        if prior and self._rows.m > self._n_prior:
            raise InvalidInputError("prior rows must be added before any data row")
        d = np.append(self._scale, 1.0)
        Q = Q * d[None, :, None] * d[None, None, :]
        rho = np.sqrt(np.einsum("mij,mij->m", Q, Q))
        rho = np.where(rho > 0, rho, 1.0)  # Q = 0 holds everywhere; keep it with ρ := 1
        Q /= rho[:, None, None]
        kinds = np.full(Q.shape[0], _LINEAR, dtype=np.int8) if kind is not None \
            else self._classify(Q[:, :-1, :-1])
        sl = self._rows.append({"Q": Q, "rho": rho, "kind": kinds, "t": t, "tag": tag})
        if prior:
            self._n_prior = sl.stop
        return sl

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
        t = float(t)
        if np.isnan(t):
            raise InvalidInputError("forget_before needs a time, got NaN (±inf are allowed)")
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
        return np.append(theta / self._scale, 1.0)

    def _flat(self) -> np.ndarray:
        Q = self._rows.live("Q")
        return Q.reshape(Q.shape[0], (self._n + 1) ** 2)

    def values(self, theta) -> np.ndarray:
        """Normalised value φ̃ᵀQ̂ᵢφ̃ of every stored row at θ (≤ 0 satisfied). Exact, O(n² m)."""
        theta = theta_vector(theta, self._n)
        phi = self._lift(theta)
        return self._flat() @ np.outer(phi, phi).ravel()

    def worst_violation(self, theta, start: int = 0) -> tuple[float, int]:
        """Largest normalised value among rows ``start:`` and its row; (−inf, −1) if none.

        The per-sample check: O(n² × new rows), no solver.
        """
        m = self._rows.m
        if start >= m:
            return -np.inf, -1
        phi = self._lift(np.asarray(theta, dtype=float))
        Q = self._rows.live("Q")[start:]
        v = Q.reshape(Q.shape[0], -1) @ np.outer(phi, phi).ravel()
        i = int(np.argmax(v))
        return float(v[i]), start + i

    def box_violation(self, theta) -> float:
        """Largest box violation at θ in scaled units (θ/d); negative inside."""
        theta = np.asarray(theta, dtype=float)
        return float(max(np.max((self._lower - theta) / self._scale),
                         np.max((theta - self._upper) / self._scale)))

    def max_violation(self, theta) -> float:
        """max(box violation, largest row value) at θ: ≤ 0 means θ is in the set."""
        worst, _ = self.worst_violation(theta)
        return max(self.box_violation(theta), worst)

    def contains(self, theta, tol: float = DEFAULT_TOL) -> bool:
        """Whether θ satisfies the box and every stored row within ``tol`` (normalised)."""
        theta = theta_vector(theta, self._n)
        return self.max_violation(theta) <= tol

    def violations(self, theta, tol: float = 0.0) -> list[QuadraticViolation]:
        """Every violated row and box side at θ, worst (largest normalised value) first."""
        theta = theta_vector(theta, self._n)
        records: list[QuadraticViolation] = []
        for j in np.flatnonzero((self._lower - theta) / self._scale > tol):
            d = float(self._lower[j] - theta[j])
            records.append(QuadraticViolation(-1, float("nan"), -1, d, d / self._scale[j], int(j)))
        for j in np.flatnonzero((theta - self._upper) / self._scale > tol):
            d = float(theta[j] - self._upper[j])
            records.append(QuadraticViolation(-1, float("nan"), -1, d, d / self._scale[j], int(j)))
        v = self.values(theta)
        rho, t, tag = self._rows.live("rho"), self._rows.live("t"), self._rows.live("tag")
        for i in np.flatnonzero(v > tol):
            records.append(QuadraticViolation(int(i), float(t[i]), int(tag[i]),
                                              float(v[i] * rho[i]), float(v[i])))
        records.sort(key=lambda r: -r.value)
        return records

    def describe_row(self, i: int) -> tuple[float, int, float]:
        """(time stamp, tag, ρ) of row i; ρ · (normalised value) is the value in row units."""
        if not 0 <= i < self._rows.m:
            raise InvalidInputError(f"row {i} out of range 0..{self._rows.m - 1}")
        return (float(self._rows.live("t")[i]), int(self._rows.live("tag")[i]),
                float(self._rows.live("rho")[i]))

    def kinds(self) -> np.ndarray:
        """Class of every stored row: "linear", "convex", "degenerate" or "nonconvex"."""
        return np.asarray(KINDS)[self._rows.live("kind")]

    def original(self, i: int) -> tuple[np.ndarray, np.ndarray, float]:
        """(A, B, C) of row i in θ units, divided by ρ (the row as stored, unscaled)."""
        if not 0 <= i < self._rows.m:
            raise InvalidInputError(f"row {i} out of range 0..{self._rows.m - 1}")
        Q = self._rows.live("Q")[i]
        inv = 1.0 / self._scale
        A = Q[:-1, :-1] * inv[:, None] * inv[None, :]
        return A, -Q[:-1, -1] * inv, float(Q[-1, -1])

    def rows(self) -> QuadraticRows:
        r = self._rows
        return QuadraticRows(r.live("Q").copy(), r.live("rho").copy(), r.live("kind").copy(),
                             r.live("t").copy(), r.live("tag").copy())

    def _live(self):
        """Live views (Q̂, kind) for the selection code (read-only use)."""
        return self._rows.live("Q"), self._rows.live("kind")

    def copy(self) -> QuadraticSet:
        other = QuadraticSet(self._lower, self._upper, scale=self._scale,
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

        Convex rows: one convex problem (an SOCP), solved to global optimality by constraint
        generation. Nonconvex rows: the convex–concave procedure from ``previous`` (then from
        a few deterministic starts), each step a convex inner restriction. ``figure`` is the
        certified minimum normalised slack at the returned θ (≥ 0: inside). Status
        ``infeasible`` only when emptiness is proven (by the convex bound or the S-lemma
        certificate of ``outer_bound``); otherwise a point not in the set is reported
        ``optimal_inaccurate`` and uncertified.
        """
        from ..select.quadratic import deepest_point

        return deepest_point(self, solver=solver, previous=previous, working_set=working_set,
                             tol=tol)

    def project(self, theta, solver=None, *, tol: float = DEFAULT_TOL,
                margin: float = 0.0) -> Solution:
        """Nearest point (in scaled units θ/d) of the set to θ, certified; ``figure`` = that
        distance. With nonconvex rows: nearest point of a convex inner restriction, refined by
        the convex–concave procedure (a local answer). ``margin`` ≥ 0: nearest point with every
        row tightened to v(θ) ≤ −margin·(1 + |θ/d|²), a margin on the rows' Rayleigh quotient
        that is the same at every scale of θ (plain projection when no such point exists)."""
        from ..select.quadratic import project

        return project(self, theta, solver=solver, tol=tol, margin=margin)

    def outer_bound(self, solver=None, *, rows=None, box: bool = True):
        """A convex outer bound by the S-lemma (Shor SDP, cvxpy with ``solver`` "clarabel" or
        "scs"), verified in NumPy: either a proof of emptiness or (``box=True``) a proven outer
        box of the set. ``rows`` restricts it to some rows (still a valid bound). See
        ``select/quadratic_bounds.py``."""
        from ..select.quadratic_bounds import outer_bound

        return outer_bound(self, solver=solver, rows=rows, box=box)

    def is_empty(self, solver=None, tol: float = DEFAULT_TOL) -> bool:
        """True when emptiness is proven; False when a certified point is found.

        Raises SolverBackendError when neither happens (nonconvex rows, no point found and no
        certificate): that is an open question, not an answer.
        """
        result = self.deepest_point(solver, tol=tol)
        if result.status == "infeasible":
            return True
        if result.ok:
            return False
        from ..errors import SolverBackendError

        raise SolverBackendError(
            f"emptiness undecided ({result.status}: {result.message}); the convex–concave "
            "procedure found no point and the S-lemma bound proves nothing"
        )

    def prune(self, solver=None, *, tol: float = DEFAULT_TOL) -> int:
        """Drop data rows that hold strictly on an outer box of the set; returns how many."""
        from ..select.quadratic_bounds import prune

        return prune(self, solver=solver, tol=tol)

    # ------------------------------------------------------------------ persistence
    def save(self, path) -> None:
        """Write an ``.npz`` file (NumPy arrays plus a JSON header; no pickle)."""
        rows = self.rows()
        header = {"format": _FORMAT, "version": _FORMAT_VERSION, "n": self._n,
                  "n_prior": self._n_prior, "kind_tol": self._kind_tol}
        with open(Path(path), "wb") as fh:
            np.savez(fh, header=np.array(json.dumps(header)), lower=self._lower,
                     upper=self._upper, scale=self._scale, Q=rows.Q, rho=rows.rho,
                     kind=rows.kind, t=rows.t, tag=rows.tag)

    @classmethod
    def load(cls, path) -> QuadraticSet:
        names = ("lower", "upper", "scale", "Q", "rho", "kind", "t", "tag")
        try:
            loaded = np.load(Path(path), allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InvalidInputError(f"{path}: not a saved QuadraticSet ({exc})") from exc
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise InvalidInputError(f"{path}: not a saved QuadraticSet (not an .npz archive)")
        try:
            with loaded as data:
                header = json.loads(str(data["header"]))
                arrays = {k: data[k] for k in names}
        except (OSError, KeyError, ValueError) as exc:
            raise InvalidInputError(f"{path}: not a saved QuadraticSet ({exc})") from exc
        if not isinstance(header, dict) or header.get("format") != _FORMAT \
                or header.get("version") != _FORMAT_VERSION:
            raise InvalidInputError(f"{path}: not a saved QuadraticSet version "
                                    f"{_FORMAT_VERSION} (header {header!r:.80})")
        n = int(header["n"])
        Q = arrays["Q"]
        if Q.ndim != 3 or Q.shape[1:] != (n + 1, n + 1):
            raise InvalidInputError(f"{path}: stored matrices have shape {Q.shape}")
        S = cls(arrays["lower"], arrays["upper"], scale=arrays["scale"],
                capacity=max(Q.shape[0], 16), kind_tol=float(header["kind_tol"]))
        S._load_rows(QuadraticRows(Q, arrays["rho"], arrays["kind"].astype(np.int8),
                                   arrays["t"], arrays["tag"].astype(np.int64)),
                     int(header["n_prior"]))
        return S

    def __repr__(self) -> str:
        counts = {k: int(np.count_nonzero(self._rows.live("kind") == i))
                  for i, k in enumerate(KINDS)}
        return (f"QuadraticSet(n={self._n}, rows={self._rows.m}, prior_rows={self._n_prior}, "
                + ", ".join(f"{k}={v}" for k, v in counts.items()) + ")")
