"""Polytope unfalsified sets: a box prior intersected with streamed half-spaces.

Every stored row is kept in normalised form

    ĝᵀθ ≤ ĉ + level · ŵ,      ĝ = g/‖g‖, ĉ = c/‖g‖, ŵ = w/‖g‖,

so its slack ĥ − ĝᵀθ is the Euclidean distance from θ to the row's boundary. ``w`` is the
relaxable part of the right-hand side: a slab |aᵀθ − b| ≤ w is stored as the two rows
±aᵀθ ≤ ±b + w, and ``least_level`` / ``set_level`` scale w (SPEC §2.3). Plain half-spaces have
w = 0 and are never relaxed. Rows with g = 0 are kept with ‖g‖ := 1 and κ = 0 (they constrain no
direction; a negative right-hand side makes the set empty).

Storage is a set of preallocated NumPy arrays that double when full (amortised O(1) append,
no Python object per row). Each row carries a time stamp and an integer tag (e.g. the joint it
came from), so every falsification can be explained.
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
from ..errors import InvalidInputError, PruningError
from ..solution import Solution
from ._box import BoxPrior

DEFAULT_TOL = 1e-8
"""Membership tolerance, relative: a row may be exceeded by ``tol · length_scale`` (θ units)."""

_EPS = float(np.finfo(float).eps)

_FORMAT = "unfalsified_opt.HalfspaceSet"
_FORMAT_VERSION = 1


@dataclass(frozen=True)
class Violation:
    """One violated constraint at a point.

    ``distance`` is in θ units (how far θ lies outside the row); ``amount`` is in the row's own
    units (for the robot arm: N·m by which the torque bound was exceeded). Box rows have
    ``row = -1`` and ``coordinate`` set; data rows have ``coordinate = -1``.
    """

    row: int
    t: float
    tag: int
    amount: float
    distance: float
    coordinate: int = -1


@dataclass(frozen=True)
class Certificate:
    """The check of one point against every stored row and the box (``HalfspaceSet.certify``).

    ``max_violation`` is a proven upper bound (θ units, ≥ 0) on the exact violation of every row as
    the user gave it (divided by its norm) and of the box: the computed violation plus its rounding
    bound. NaN when the point or a row holds NaN. ``slack`` is the computed ĥ − Ĝθ at the point.
    """

    certified: bool
    max_violation: float
    slack: np.ndarray


@dataclass(frozen=True)
class BoundingBox:
    status: str
    lower: np.ndarray | None
    upper: np.ndarray | None
    solve_time: float
    n_solves: int


@dataclass(frozen=True)
class Rows:
    """A copy of the stored rows in normalised form (see the module docstring)."""

    G: np.ndarray
    c: np.ndarray
    w: np.ndarray
    norm: np.ndarray
    t: np.ndarray
    tag: np.ndarray

    def rhs(self, level: float) -> np.ndarray:
        return self.c + level * self.w


@dataclass(frozen=True)
class _LiveRows:
    G: np.ndarray
    h: np.ndarray
    c: np.ndarray
    w: np.ndarray
    kappa: np.ndarray


class HalfspaceSet(BoxPrior):
    """Θ = {θ : lower ≤ θ ≤ upper, ĝᵢᵀθ ≤ ĉᵢ + level·ŵᵢ for every stored row i}."""

    def __init__(self, lower, upper, *, capacity: int = 1024):
        lower = finite_vector(lower, "lower")
        upper = finite_vector(upper, "upper", length=lower.shape[0])
        if np.any(lower > upper):
            bad = np.flatnonzero(lower > upper).tolist()
            raise InvalidInputError(f"box lower bound exceeds upper bound at coordinates {bad}")
        self._lower = lower
        self._upper = upper
        self._n = lower.shape[0]
        self._m = 0
        self._n_prior = 0
        self._level = 1.0
        self._pruned_level: float | None = None
        self._allocate(max(int(capacity), 16))

    # ------------------------------------------------------------------ construction
    @classmethod
    def box(cls, lower, upper, *, capacity: int = 1024) -> HalfspaceSet:
        """The prior Θ₀ = [lower, upper] (each a vector, or scalars broadcast by ``upper``)."""
        try:
            lower_arr = np.asarray(lower, dtype=float)
            upper_arr = np.asarray(upper, dtype=float)
            lower_arr, upper_arr = np.broadcast_arrays(np.atleast_1d(lower_arr),
                                                       np.atleast_1d(upper_arr))
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"box lower and upper must be numeric vectors of one length (or scalars): {exc}"
            ) from exc
        return cls(lower_arr.copy(), upper_arr.copy(), capacity=capacity)

    def _allocate(self, capacity: int) -> None:
        self._G = np.empty((capacity, self._n))
        self._c = np.empty(capacity)
        self._w = np.empty(capacity)
        self._h = np.empty(capacity)
        self._norm = np.empty(capacity)
        self._kappa = np.empty(capacity)
        self._t = np.empty(capacity)
        self._tag = np.empty(capacity, dtype=np.int64)

    def _reserve(self, extra: int) -> None:
        need = self._m + extra
        capacity = self._G.shape[0]
        if need <= capacity:
            return
        while capacity < need:
            capacity *= 2
        old = (self._G, self._c, self._w, self._h, self._norm, self._kappa, self._t, self._tag)
        self._allocate(capacity)
        m = self._m
        for new, prev in zip((self._G, self._c, self._w, self._h, self._norm, self._kappa,
                              self._t, self._tag), old, strict=True):
            new[:m] = prev[:m]

    # ------------------------------------------------------------------ properties
    @property
    def n_constraints(self) -> int:
        """Stored rows (prior and data), not counting the box."""
        return self._m

    @property
    def level(self) -> float:
        """Scale applied to the relaxable widths (1 = the nominal specification)."""
        return self._level

    def set_level(self, level: float) -> None:
        """Evaluate every relaxable row at ``level`` (≥ 0). O(m) once, not per query."""
        level = float(level)
        if not np.isfinite(level) or level < 0:
            raise InvalidInputError(f"level must be finite and non-negative, got {level}")
        if self._pruned_level is not None and level != self._pruned_level:
            raise PruningError(
                f"rows were pruned at level {self._pruned_level}; a different level could need "
                "them. Call reset() first, or do not prune sets whose level will change."
            )
        self._level = level
        m = self._m
        np.add(self._c[:m], level * self._w[:m], out=self._h[:m])

    # ------------------------------------------------------------------ streaming updates
    def add_halfspaces(self, G, h, t=None, *, tag=None, prior: bool = False) -> slice:
        """Append rows Gθ ≤ h (hard: not relaxed by ``set_level``). Returns their index range.

        ``prior=True`` marks rows of Θ₀ (physical priors); they survive ``reset()`` and must be
        added before any data row.
        """
        G = finite_matrix(G, "G", self._n)
        m = G.shape[0]
        h = per_row(h, "h", m)
        return self._append(G, h, np.zeros(m), self._stamps(t, m), self._tags(tag, m), prior)

    def add_slabs(self, A, b, width, t=None, *, tag=None) -> slice:
        """Append slabs |Aθ − b| ≤ width as two rows each (relaxable by ``set_level``).

        This is the per-sample hot path (the robot arm calls it every millisecond), so it
        validates with a few vectorised checks and writes straight into the storage arrays.
        """
        A = finite_matrix(A, "A", self._n)
        m = A.shape[0]
        b = per_row(b, "b", m)
        width = per_row(width, "width", m)
        if (width < 0).any():
            raise InvalidInputError(
                f"width must be non-negative, got {width[width < 0][:3].tolist()} at rows "
                f"{np.flatnonzero(width < 0)[:3].tolist()}"
            )
        t_rows = self._stamps(t, m)
        tags = self._tags(tag, m)
        norm = np.sqrt(np.einsum("ij,ij->i", A, A))
        safe = np.where(norm > 0, norm, 1.0)
        self._reserve(2 * m)
        start, stop = self._m, self._m + 2 * m
        up, down = slice(start, stop, 2), slice(start + 1, stop, 2)
        A_hat = A / safe[:, None]
        self._G[up] = A_hat
        self._G[down] = -A_hat
        b_hat, w_hat = b / safe, width / safe
        self._c[up] = b_hat
        self._c[down] = -b_hat
        self._w[up] = w_hat
        self._w[down] = w_hat
        self._h[up] = b_hat + self._level * w_hat
        self._h[down] = self._level * w_hat - b_hat
        for arr, value in ((self._norm, safe), (self._kappa, norm > 0), (self._t, t_rows),
                           (self._tag, tags)):
            arr[up] = value
            arr[down] = value
        self._m = stop
        return slice(start, stop)

    def _stamps(self, t, m: int) -> np.ndarray:
        return time_stamps(t, m)

    def _tags(self, tag, m: int) -> np.ndarray:
        return integer_tags(tag, m)

    def _append(self, G, c, w, t, tag, prior: bool) -> slice:
        m = G.shape[0]
        if prior and self._m > self._n_prior:
            raise InvalidInputError("prior rows must be added before any data row")
        norm = np.sqrt(np.einsum("ij,ij->i", G, G))
        safe = np.where(norm > 0, norm, 1.0)
        self._reserve(m)
        start, stop = self._m, self._m + m
        self._G[start:stop] = G / safe[:, None]
        self._c[start:stop] = c / safe
        self._w[start:stop] = w / safe
        self._h[start:stop] = self._c[start:stop] + self._level * self._w[start:stop]
        self._norm[start:stop] = safe
        self._kappa[start:stop] = norm > 0
        self._t[start:stop] = t
        self._tag[start:stop] = tag
        self._m = stop
        if prior:
            self._n_prior = stop
        return slice(start, stop)

    # ------------------------------------------------------------------ forgetting
    def reset(self) -> None:
        """Discard every data row (prior rows stay) and return to the nominal level."""
        self._m = self._n_prior
        self._pruned_level = None
        self.set_level(1.0)

    def forget_before(self, t: float) -> int:
        """Drop data rows stamped earlier than ``t`` (a sliding window). Returns how many."""
        t = float(t)
        if np.isnan(t):
            raise InvalidInputError("forget_before needs a time, got NaN (±inf are allowed)")
        m, p = self._m, self._n_prior
        keep = ~(self._t[p:m] < t)
        dropped = int(keep.size - np.count_nonzero(keep))
        if dropped:
            self._compact(np.concatenate([np.ones(p, dtype=bool), keep]))
        return dropped

    def _compact(self, keep: np.ndarray) -> None:
        m = self._m
        kept = int(np.count_nonzero(keep))
        for arr in (self._G, self._c, self._w, self._h, self._norm, self._kappa, self._t,
                    self._tag):
            arr[:kept] = arr[:m][keep]
        self._n_prior = int(np.count_nonzero(keep[: self._n_prior]))
        self._m = kept

    # ------------------------------------------------------------------ exact queries
    def _arrays(self) -> _LiveRows:
        """Live views of the stored rows, for the selection rules (read-only use)."""
        m = self._m
        return _LiveRows(self._G[:m], self._h[:m], self._c[:m], self._w[:m], self._kappa[:m])

    def slack(self, theta) -> np.ndarray:
        """Normalised slack ĥᵢ − ĝᵢᵀθ of every stored row (negative = violated)."""
        theta = theta_vector(theta, self._n)
        rows = self._arrays()
        return rows.h - rows.G @ theta

    def worst_violation(self, theta, start: int = 0) -> tuple[float, int]:
        """Largest normalised violation among rows ``start:`` and the row where it occurs.

        This is the per-sample check: O(n × new rows), no solver. Returns (−inf, −1) if there
        are no such rows.
        """
        m = self._m
        if start >= m:
            return -np.inf, -1
        G, h = self._G[start:m], self._h[start:m]
        v = G @ np.asarray(theta, dtype=float) - h
        i = int(np.argmax(v))
        return float(v[i]), start + i

    def box_violation(self, theta) -> float:
        theta = np.asarray(theta, dtype=float)
        return float(max(np.max(self._lower - theta), np.max(theta - self._upper)))

    @property
    def length_scale(self) -> float:
        """L: the largest half-width of the prior box (for a zero-width box its largest |bound|,
        or 1). Tolerances are relative to it: ``tol`` means a distance of ``tol · L``."""
        half = 0.5 * float(np.max(self._upper - self._lower))
        if half > 0:
            return half
        size = float(max(np.max(np.abs(self._lower)), np.max(np.abs(self._upper))))
        return size if size > 0 else 1.0

    def rounding_bound(self, theta) -> np.ndarray:
        """rᵢ(θ) = 4(n+2)·eps·(√n·‖θ‖∞ + |ĉᵢ| + level·ŵᵢ) for every stored row.

        It bounds |computed − exact| for the violation ĝᵢᵀθ − ĥᵢ of the row as the user gave it
        (divided by its norm): the dot product and subtraction in floating point (≤ (n+1)·eps
        relative to |ĝᵢ|ᵀ|θ| + |ĥᵢ|, and |ĝᵢ|ᵀ|θ| ≤ √n‖θ‖∞ for a unit row) plus the rounding of
        the normalisation itself (a few eps relative per stored entry). O(m), no matrix product.
        """
        m = self._m
        theta_size = float(np.sqrt(self._n) * np.max(np.abs(np.asarray(theta, dtype=float))))
        factor = 4.0 * (self._n + 2) * _EPS
        return factor * (theta_size + np.abs(self._c[:m]) + self._level * np.abs(self._w[:m]))

    def certify(self, theta, tol: float = DEFAULT_TOL) -> Certificate:
        """Check θ itself against every stored row and the box, with a rounding bound.

        ``certified`` is True only if every row and every box side holds within ``tol · L``
        *exactly*: the computed violation plus its rounding bound (``rounding_bound``) is at most
        that. A NaN anywhere (in θ or in a row) gives ``certified=False`` and NaN. O(mn).
        """
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self._n,):
            raise InvalidInputError(f"theta must have length {self._n}, got shape {theta.shape}")
        rows = self._arrays()
        slack = rows.h - rows.G @ theta
        row_bound = np.max(self.rounding_bound(theta) - slack, initial=-np.inf)
        box_round = _EPS * np.abs(theta)
        box_bound = max(np.max(self._lower - theta + box_round),
                        np.max(theta - self._upper + box_round))
        worst = np.max([row_bound, box_bound, 0.0])  # np.max propagates NaN; Python max skips it
        certified = bool(worst <= tol * self.length_scale)
        return Certificate(certified, float(worst), slack)

    def contains(self, theta, tol: float = DEFAULT_TOL) -> bool:
        """Whether θ satisfies the box and every stored row within distance ``tol``."""
        theta = theta_vector(theta, self._n)
        if self.box_violation(theta) > tol:
            return False
        worst, _ = self.worst_violation(theta)
        return worst <= tol

    def violations(self, theta, tol: float = 0.0) -> list[Violation]:
        """Every violated row and box side at θ, worst (largest distance) first."""
        theta = theta_vector(theta, self._n)
        records: list[Violation] = []
        for j in np.flatnonzero(self._lower - theta > tol):
            d = float(self._lower[j] - theta[j])
            records.append(Violation(-1, float("nan"), -1, d, d, int(j)))
        for j in np.flatnonzero(theta - self._upper > tol):
            d = float(theta[j] - self._upper[j])
            records.append(Violation(-1, float("nan"), -1, d, d, int(j)))
        rows = self._arrays()
        v = rows.G @ theta - rows.h
        for i in np.flatnonzero(v > tol):
            records.append(Violation(int(i), float(self._t[i]), int(self._tag[i]),
                                     float(v[i] * self._norm[i]), float(v[i])))
        records.sort(key=lambda r: -r.distance)
        return records

    def describe_row(self, i: int) -> tuple[float, int, float]:
        """(time stamp, tag, ‖g‖) of stored row i: what a violation of it means in data terms."""
        if not 0 <= i < self._m:
            raise InvalidInputError(f"row {i} out of range 0..{self._m - 1}")
        return float(self._t[i]), int(self._tag[i]), float(self._norm[i])

    def rows(self) -> Rows:
        m = self._m
        return Rows(self._G[:m].copy(), self._c[:m].copy(), self._w[:m].copy(),
                    self._norm[:m].copy(), self._t[:m].copy(), self._tag[:m].copy())

    def copy(self) -> HalfspaceSet:
        other = HalfspaceSet(self._lower, self._upper, capacity=max(self._m, 16))
        other._load_rows(self.rows(), self._n_prior, self._level, self._pruned_level)
        return other

    def _load_rows(self, rows: Rows, n_prior: int, level: float, pruned_level) -> None:
        m = rows.G.shape[0]
        self._reserve(m)
        self._G[:m] = rows.G
        self._c[:m] = rows.c
        self._w[:m] = rows.w
        self._norm[:m] = rows.norm
        self._kappa[:m] = (np.einsum("ij,ij->i", rows.G, rows.G) > 0).astype(float)
        self._t[:m] = rows.t
        self._tag[:m] = rows.tag
        self._m = m
        self._n_prior = n_prior
        self._pruned_level = None
        self.set_level(level)
        self._pruned_level = pruned_level

    # ------------------------------------------------------------------ solver-backed queries
    def chebyshev_center(self, solver: str | None = None, *, previous=None, working_set=None,
                         tie_break: bool = True, depth_fraction: float = 1.0 - 1e-3,
                         strategy: str = "working_set", tol: float = DEFAULT_TOL) -> Solution:
        """Centre and radius of the largest ball in the set (SPEC §2.3, corrected eq. 3.122).

        ``previous`` is the point toward which ties between equally good centres are broken
        (the controller in the loop); ``working_set`` an optional hint of row indices (the
        ``working_set`` of the last Solution). With ``tie_break`` the point returned is the one
        nearest ``previous`` among those at least ``depth_fraction`` as deep as the centre.
        Status ``infeasible`` means the set is empty; ``figure`` is then a negative upper bound
        on the (signed) radius.
        """
        from ..select.chebyshev import chebyshev_center

        return chebyshev_center(self, solver=solver, previous=previous, working_set=working_set,
                                tie_break=tie_break, depth_fraction=depth_fraction,
                                strategy=strategy, tol=tol)

    def is_empty(self, solver: str | None = None, tol: float = DEFAULT_TOL) -> bool:
        """True when no point satisfies every row within ``tol`` (certified by an LP bound)."""
        result = self.chebyshev_center(solver, tie_break=False, tol=tol)
        if result.status == "infeasible":
            return True
        if not result.ok:
            from ..errors import SolverBackendError

            raise SolverBackendError(
                f"emptiness test inconclusive ({result.status}: {result.message}); "
                "try another solver"
            )
        return False

    def project(self, theta, solver: str | None = None, *, margin: float = 1e-7,
                tol: float = DEFAULT_TOL) -> Solution:
        """Nearest point of the set to θ (QP; the bumpless choice). ``figure`` = distance.

        The projection is onto the set shrunk by ``margin`` so that the point passes the
        certification check despite solver round-off.
        """
        from ..select.projection import project

        return project(self, theta, solver=solver, margin=margin, tol=tol)

    def least_level(self, solver: str | None = None, *, previous=None,
                    tol: float = DEFAULT_TOL) -> Solution:
        """Smallest level γ ≥ 0 at which the set is non-empty (min γ s.t. |aᵀθ − b| ≤ γw).

        ``figure`` is γ, recomputed from all rows at the returned θ.
        """
        from ..select.least_level import least_level

        return least_level(self, solver=solver, previous=previous, tol=tol)

    def bounding_box(self, solver: str | None = None, *, tol: float = DEFAULT_TOL,
                     enlarge: float = 0.0) -> BoundingBox:
        """Axis-aligned outer bound of the set (2n LPs), padded for solver round-off.

        ``enlarge`` bounds the set with every row (and the box) relaxed by that distance.
        """
        from ..select.bounds import bounding_box

        return bounding_box(self, solver=solver, tol=tol, enlarge=enlarge)

    def prune(self, solver: str | None = None, *, tol: float = DEFAULT_TOL) -> int:
        """Drop data rows that are redundant; returns how many were dropped.

        A row is dropped only if it holds with strict margin on an outer box of the set
        enlarged by ``tol``. Then every membership answer ``contains(θ, tol')`` with
        tol' ≤ tol is unchanged (the argument is in docs/engine.md). The level is frozen
        until ``reset()`` because another level could need the dropped rows.
        """
        if self._m == self._n_prior:
            return 0
        box = self.bounding_box(solver, tol=tol, enlarge=tol)
        if box.lower is None:
            return 0  # empty set: nothing can be proven redundant
        mid = 0.5 * (box.lower + box.upper)
        half = 0.5 * (box.upper - box.lower)
        p, m = self._n_prior, self._m
        G, h = self._G[p:m], self._h[p:m]
        worst_on_box = G @ mid + np.abs(G) @ half
        margin = 1e-12 + 1e-12 * np.abs(h)
        redundant = (worst_on_box < h - margin) & (self._kappa[p:m] > 0)
        redundant |= (self._kappa[p:m] == 0) & (h >= 0)
        dropped = int(np.count_nonzero(redundant))
        if dropped:
            self._compact(np.concatenate([np.ones(p, dtype=bool), ~redundant]))
            self._pruned_level = self._level
        return dropped

    # ------------------------------------------------------------------ persistence
    def save(self, path) -> None:
        """Write an ``.npz`` file (NumPy arrays plus a JSON header; no pickle)."""
        rows = self.rows()
        header = {
            "format": _FORMAT,
            "version": _FORMAT_VERSION,
            "n": self._n,
            "n_prior": self._n_prior,
            "level": self._level,
            "pruned_level": self._pruned_level,
        }
        with open(Path(path), "wb") as fh:
            np.savez(fh, header=np.array(json.dumps(header)), lower=self._lower,
                     upper=self._upper, G=rows.G, c=rows.c, w=rows.w, norm=rows.norm, t=rows.t,
                     tag=rows.tag)

    @classmethod
    def load(cls, path) -> HalfspaceSet:
        try:
            loaded = np.load(Path(path), allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InvalidInputError(f"{path}: not a saved HalfspaceSet ({exc})") from exc
        if not isinstance(loaded, np.lib.npyio.NpzFile):  # a bare .npy array
            raise InvalidInputError(f"{path}: not a saved HalfspaceSet (not an .npz archive)")
        try:
            with loaded as data:
                header = json.loads(str(data["header"]))
                arrays = {k: data[k] for k in ("lower", "upper", "G", "c", "w", "norm", "t",
                                               "tag")}
        except (OSError, KeyError, ValueError) as exc:
            raise InvalidInputError(f"{path}: not a saved HalfspaceSet ({exc})") from exc
        if not isinstance(header, dict):
            raise InvalidInputError(f"{path}: not a saved HalfspaceSet (header is not a mapping)")
        if header.get("format") != _FORMAT or header.get("version") != _FORMAT_VERSION:
            raise InvalidInputError(f"{path}: unsupported format {header.get('format')!r} "
                                    f"version {header.get('version')!r}")
        S = cls(arrays["lower"], arrays["upper"], capacity=max(arrays["G"].shape[0], 16))
        S._load_rows(Rows(arrays["G"], arrays["c"], arrays["w"], arrays["norm"], arrays["t"],
                          arrays["tag"].astype(np.int64)),
                     int(header["n_prior"]), float(header["level"]), header["pruned_level"])
        return S

    def __repr__(self) -> str:
        return (f"HalfspaceSet(n={self._n}, rows={self._m}, prior_rows={self._n_prior}, "
                f"level={self._level:g})")
