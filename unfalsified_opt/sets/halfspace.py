"""Polytope unfalsified sets: a box prior intersected with streamed half-spaces.

**Normalisation.** Every stored row is kept in normalised form

    ĝᵀθ ≤ ĉ + level · ŵ,      ĝ = g/‖g‖, ĉ = c/‖g‖, ŵ = w/‖g‖,

so its slack ĥ − ĝᵀθ is the Euclidean distance from θ to the row's boundary. ``w`` is the
relaxable part of the right-hand side: a slab |aᵀθ − b| ≤ w is stored as the two rows
±aᵀθ ≤ ±b + w, and ``least_level`` / ``set_level`` scale w (SPEC §2.3). Plain half-spaces have
w = 0 and are never relaxed. Before its norm is taken, each row (g, c, w) is multiplied by the
power of two 2^−e with 2^(e−1) ≤ max|g| < 2^e, which is exact; so neither a row of 1e200 (whose
norm overflowed) nor one of 1e-170 (whose norm underflowed to 0) loses its direction. A row that
still cannot be stored (ĉ, ŵ, ĥ or ‖g‖ not a finite float) is refused with ``InvalidInputError``
naming it. Rows with g = 0 are kept with ‖g‖ := 1 and κ = 0 (they constrain no direction; a
negative right-hand side makes the set empty).

**Tolerances** are relative to the set's own scale: ``tol`` means the distance ``tol · L`` in θ
units, with L = ``length_scale`` (the largest half-width of the prior box). ``contains(θ, tol)``
is *exact* for the stored rows: it answers whether ĝᵢᵀθ − (ĉᵢ + level·ŵᵢ) ≤ fl(tol·L) for every
row and lower − fl(tol·L) ≤ θ ≤ upper + fl(tol·L) in real arithmetic. Rows are evaluated in
floating point, and only those whose computed value lies within its rounding bound
(``rounding_bound``) of the threshold are re-decided in rational arithmetic, so it stays O(mn).
``certify`` is the stricter check that selection rules use: computed violation *plus* rounding
bound ≤ tol·L, so certified ⇒ contains. A NaN anywhere never passes either check.

Storage is a set of preallocated NumPy arrays that double when full (amortised O(1) append,
no Python object per row). Each row carries a time stamp and an integer tag (e.g. the joint it
came from), so every falsification can be explained.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import NamedTuple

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
from ..errors import InvalidInputError, PruningError
from ..select.chebyshev import chebyshev_center as _chebyshev_center
from ..solution import DEFAULT_TOL, BoundingBox, Certificate, Solution
from ._box import BoxPrior

_EPS = float(np.finfo(float).eps)
_TINY = float(np.finfo(float).tiny)
"""Covers the absolute error of a normalised entry that underflowed to a subnormal number."""

_SQUARED_NORM_LOW = 2.0**-1000
"""Below this ‖g‖² the squares of a row's entries may have lost precision to underflow."""

_UNIT_SLACK = 16.0
"""A stored row's computed ‖ĝ‖ may differ from 1 by this many (n + 2)·eps on load."""

_PRUNE_THRESHOLDS = 8
"""How many time-stamp thresholds ``prune`` proves an outer box for (newest first)."""

_FORMAT = "unfalsified_opt.HalfspaceSet"
_FORMAT_VERSION = 1
_HEADER_KEYS = frozenset({"format", "version", "n", "n_prior", "level", "pruned_level"})
_ARRAY_KEYS = frozenset({"header", "lower", "upper", "G", "c", "w", "norm", "t", "tag"})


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


class _LiveRows(NamedTuple):
    """Live views of the stored rows (a tuple: built at every event, in a fraction of a
    frozen dataclass's time)."""

    G: np.ndarray
    h: np.ndarray
    c: np.ndarray
    w: np.ndarray
    kappa: np.ndarray


def _normalise(G: np.ndarray, c: np.ndarray, w: np.ndarray):
    """(ĝ, ĉ, ŵ, ‖g‖, κ) for rows (g, c, w): each row is scaled by a power of two of max|g|
    first (exact), so its norm neither overflows nor underflows. Entries that still are not
    finite are left so for the caller to refuse (it names the row). Vectorised."""
    exponent = np.frexp(np.max(np.abs(G), axis=1))[1]  # 0 for a zero row
    G_scaled = np.ldexp(G, -exponent[:, None])
    norm_scaled = np.sqrt(np.einsum("ij,ij->i", G_scaled, G_scaled))
    kappa = norm_scaled > 0
    safe = np.where(kappa, norm_scaled, 1.0)
    with np.errstate(over="ignore"):  # an overflow is refused by the caller, with its row
        return (G_scaled / safe[:, None], np.ldexp(c, -exponent) / safe,
                np.ldexp(w, -exponent) / safe, np.ldexp(safe, exponent), kappa.astype(float))


def _refuse_unstorable(finite: np.ndarray, what: str, fix: str) -> None:
    bad = np.flatnonzero(~finite)
    raise InvalidInputError(
        f"{what} {bad[:5].tolist()} cannot be stored normalised: even after scaling by a power "
        f"of two of max|coefficient|, its norm or a right-hand side divided by the norm is not a "
        f"finite float ({fix})"
    )


_FLOAT = np.dtype(np.float64)


def _lean_stamp(t) -> float | None:
    """The time stamp of the lean appends: NaN for None, a finite float as it is; None (hand
    the call to the validating path) for anything else."""
    if t is None:
        return float("nan")
    if isinstance(t, float) and t - t == 0.0:  # finite: inf − inf and NaN − NaN are NaN
        return t
    return None


def _lean_tags(tag, k: int):
    """The tags of the lean appends as ``integer_tags`` would store them (−1 for None, an
    integer, or an integer array of shape (k,), all below 2⁵³ in magnitude); None (hand the
    call to the validating path) for anything else."""
    if tag is None:
        return -1
    if type(tag) is int:
        return tag if -TAG_LIMIT < tag < TAG_LIMIT else None
    if (type(tag) is np.ndarray and tag.dtype.kind in "iu" and tag.shape == (k,)
            and _all_between(tag, -TAG_LIMIT, TAG_LIMIT)):
        return tag
    return None


_FEW = 32
"""Up to this many values, the lean checks run in Python on ``tolist()``: a NumPy reduction
costs about a microsecond whatever its size, which is most of a sample's budget."""


def _all_between(values: np.ndarray, low, high) -> bool:
    """low < every value < high (False for NaN)."""
    if values.size <= _FEW:
        return all(low < x < high for x in values.tolist())
    return bool(low < values.min() and values.max() < high)


def _all_at_least(values: np.ndarray, low: float) -> bool:
    """Every value ≥ low (False for NaN)."""
    if values.size <= _FEW:
        return all(x >= low for x in values.tolist())
    return bool(values.min() >= low)


def _all_finite(values: np.ndarray) -> bool:
    if values.size <= _FEW:
        return all(x - x == 0.0 for x in values.tolist())  # inf − inf and NaN − NaN are NaN
    return bool(np.isfinite(values).all())


def _exact_row_excess(g, theta, c, w, level, tau: Fraction) -> bool:
    """Whether ĝᵀθ − (ĉ + level·ŵ) > τ in rational arithmetic (every float is a rational)."""
    value = sum((Fraction(a) * Fraction(b) for a, b in zip(g.tolist(), theta.tolist(),
                                                           strict=True)), Fraction(0))
    return value - Fraction(c) - Fraction(level) * Fraction(w) > tau


def _decide(computed: np.ndarray, bound: np.ndarray, tau: float, exact_excess) -> np.ndarray:
    """Which entries exceed τ in exact arithmetic, given computed values within ``bound`` of
    the exact ones: the float answer where it is clear, ``exact_excess(i)`` where it is not,
    and True for NaN (a value that cannot be evaluated never passes). Both tests are strict
    because rounding is monotone: fl(x) > τ implies x > τ, and fl(x) < τ implies x < τ."""
    surely_over = computed - bound > tau
    surely_within = computed + bound < tau
    unclear = np.flatnonzero(~(surely_over | surely_within))
    for i in unclear:
        surely_over[i] = bool(np.isnan(computed[i])) or exact_excess(int(i))
    return surely_over


def _length_scale(lower: np.ndarray, upper: np.ndarray) -> float:
    half = float(np.max(0.5 * upper - 0.5 * lower))  # no overflow at ±1e308
    if half > 0:
        return half
    size = float(np.max(np.maximum(np.abs(lower), np.abs(upper))))
    return size if size > 0 else 1.0


def _box_rounding(excess: np.ndarray) -> np.ndarray:
    """Bounds the rounding of a computed lower − θ or θ − upper: one subtraction of two floats
    errs by at most eps/2 of its result (so a point on a side is exact however far the box is
    from the origin); twice eps leaves room for the rounding of adding the bound."""
    return 2.0 * _EPS * np.abs(excess)


class HalfspaceSet(BoxPrior):
    """Θ = {θ : lower ≤ θ ≤ upper, ĝᵢᵀθ ≤ ĉᵢ + level·ŵᵢ for every stored row i}.

    Membership, violations and certification are relative to ``length_scale`` and exact for the
    stored rows (see the module docstring).
    """

    def __init__(self, lower, upper, *, capacity: int = 1024):
        lower = finite_vector(lower, "lower")
        upper = finite_vector(upper, "upper", length=lower.shape[0])
        if lower.shape[0] == 0:
            raise InvalidInputError("the box needs at least one coordinate, got empty bounds")
        if np.any(lower > upper):
            bad = np.flatnonzero(lower > upper).tolist()
            raise InvalidInputError(f"box lower bound exceeds upper bound at coordinates {bad}")
        capacity = row_capacity(capacity)
        self._lower = lower
        self._upper = upper
        self._n = lower.shape[0]
        self._length_scale = _length_scale(lower, upper)  # the box never changes
        self._rounding_factor = 4.0 * (self._n + 2) * _EPS
        self._sqrt_n = np.sqrt(self._n)  # the same float64 ``certify`` always multiplied by
        with np.errstate(over="ignore"):  # a side wider than the largest float is inf
            self._width = float((upper - lower).max())  # widest side, the selection's scale
        self._m = 0
        self._n_prior = 0
        self._level = 1.0
        self._rounding_rows = 0  # rows 0.._rounding_rows−1 of _rounding are current
        self._pruned_level: float | None = None
        self._default_chain = None  # built on first use (``_default_backend``)
        self._allocate(max(int(capacity), 16))

    # ------------------------------------------------------------------ construction
    @classmethod
    def box(cls, lower, upper, *, capacity: int = 1024) -> HalfspaceSet:
        """The prior Θ₀ = [lower, upper] (each a vector, or scalars broadcast by ``upper``)."""
        lower_arr = real_array(lower, "box lower")
        upper_arr = real_array(upper, "box upper")
        try:
            lower_arr, upper_arr = np.broadcast_arrays(np.atleast_1d(lower_arr),
                                                       np.atleast_1d(upper_arr))
        except ValueError as exc:
            raise InvalidInputError(
                f"box lower and upper must be numeric vectors of one length (or scalars): {exc}"
            ) from exc
        return cls(lower_arr.copy(), upper_arr.copy(), capacity=capacity)

    def _allocate(self, capacity: int) -> None:
        # column-major: the all-row products Ĝθ at every event read each column contiguously
        # (about 3× faster than row-major for n = 4); a sample writes its few rows either way
        self._G = np.empty((capacity, self._n), order="F")
        self._c = np.empty(capacity)
        self._w = np.empty(capacity)
        self._h = np.empty(capacity)
        self._norm = np.empty(capacity)
        self._kappa = np.empty(capacity)
        self._t = np.empty(capacity)
        self._tag = np.empty(capacity, dtype=np.int64)
        # 4(n+2)·eps·(|ĉ| + level·ŵ) per row: the θ-free part of the rounding bound, cached for
        # ``certify`` (filled lazily for the rows added since; forgotten whenever rows move or
        # the level changes)
        self._rounding = np.empty(capacity)

    def _reserve(self, extra: int) -> None:
        need = self._m + extra
        capacity = self._G.shape[0]
        if need <= capacity:
            return
        while capacity < need:
            capacity *= 2
        old = (self._G, self._c, self._w, self._h, self._norm, self._kappa, self._t, self._tag,
               self._rounding)
        self._allocate(capacity)
        m = self._m
        for new, prev in zip((self._G, self._c, self._w, self._h, self._norm, self._kappa,
                              self._t, self._tag, self._rounding), old, strict=True):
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
        """Evaluate every relaxable row at ``level`` (finite, ≥ 0). O(m) once, not per query.

        Refused (``PruningError``) after ``prune()`` for any other level until ``reset()``, and
        (``InvalidInputError``) when a right-hand side ĉ + level·ŵ would overflow; the set is
        then unchanged.
        """
        level = tolerance(level, "level")
        if self._pruned_level is not None and level != self._pruned_level:
            raise PruningError(
                f"rows were pruned at level {self._pruned_level}; a different level could need "
                "them. Call reset() first, or do not prune sets whose level will change."
            )
        m = self._m
        with np.errstate(over="ignore"):  # refused below, naming the rows
            h = self._c[:m] + level * self._w[:m]
        finite = np.isfinite(h)
        if not finite.all():
            raise InvalidInputError(
                f"level {level} makes the right-hand side of rows "
                f"{np.flatnonzero(~finite)[:5].tolist()} overflow; choose a smaller level"
            )
        self._level = level
        self._h[:m] = h
        self._rounding_rows = 0

    # ------------------------------------------------------------------ streaming updates
    def add_halfspaces(self, G, h, t=None, *, tag=None, prior: bool = False) -> slice:
        """Append rows Gθ ≤ h (hard: not relaxed by ``set_level``). Returns their index range.

        ``prior=True`` marks rows of Θ₀ (physical priors); they survive ``reset()`` and must be
        added before any data row. A row that cannot be stored normalised (see the module
        docstring) is refused by index; nothing is then stored.
        """
        G = finite_matrix(G, "G", self._n)
        m = G.shape[0]
        h = per_row(h, "h", m)
        t_rows, tags = self._stamps(t, m), self._tags(tag, m)
        if prior and self._m > self._n_prior:
            raise InvalidInputError("prior rows must be added before any data row")
        stored = self._write_halfspaces(G, h, t_rows, tags)
        if stored is None:
            start, stop = self._m, self._m + m
            finite = np.isfinite(self._h[start:stop]) & np.isfinite(self._norm[start:stop])
            _refuse_unstorable(finite, "rows of G", "divide g and h of the row by a common "
                                                    "factor")
        if prior:
            self._n_prior = stored.stop
        return stored

    def add_halfspaces_lean(self, G, h, t=None, *, tag=None) -> slice:
        """``add_halfspaces`` (data rows) for the per-sample loop: the same rows and refusals.

        When G is a float64 array of shape (k, n), h a float64 array of shape (k,), t a finite
        float or None and tag None, an integer or an integer array of shape (k,), the only
        checks are that G and h are finite and that every stored norm and right-hand side is a
        finite float; anything else is handed to ``add_halfspaces``, which
        stores the rows or raises exactly its own ``InvalidInputError``, nothing being stored
        before that. The normalisation is the same code, so the rows are identical bit for bit.
        """
        if not (type(G) is np.ndarray and G.dtype == _FLOAT and G.ndim == 2
                and G.shape[1] == self._n and type(h) is np.ndarray and h.dtype == _FLOAT
                and h.shape == G.shape[:1] and G.shape[0]):
            return self.add_halfspaces(G, h, t, tag=tag)
        stamp, label = _lean_stamp(t), _lean_tags(tag, G.shape[0])
        if stamp is None or label is None or not (_all_finite(G.ravel()) and _all_finite(h)):
            return self.add_halfspaces(G, h, t, tag=tag)
        stored = self._write_halfspaces(G, h, stamp, label)
        return self.add_halfspaces(G, h, t, tag=tag) if stored is None else stored

    def _write_halfspaces(self, G, h, t_rows, tags) -> slice | None:
        """Normalise and store finite rows Gθ ≤ h, or store nothing and return None when a
        norm or a right-hand side is not a finite float."""
        m = G.shape[0]
        G_hat, c_hat, w_hat, norm, kappa = _normalise(G, h, np.zeros(m))
        self._reserve(m)
        start, stop = self._m, self._m + m
        self._rounding_rows = min(self._rounding_rows, start)
        # Written past the live rows first: until self._m moves, a refused row changes nothing.
        np.add(c_hat, self._level * w_hat, out=self._h[start:stop])
        self._norm[start:stop] = norm
        if not (_all_finite(self._h[start:stop]) and _all_finite(norm)):
            return None
        self._G[start:stop] = G_hat
        self._c[start:stop] = c_hat
        self._w[start:stop] = w_hat
        self._kappa[start:stop] = kappa
        self._t[start:stop] = t_rows
        self._tag[start:stop] = tags
        self._m = stop
        return slice(start, stop)

    def add_slabs(self, A, b, width, t=None, *, tag=None) -> slice:
        """Append slabs |Aθ − b| ≤ width as two rows each (relaxable by ``set_level``).

        Every argument is fully validated (lists, scalars broadcast to rows, NaN/inf, negative
        widths, tags). A slab that cannot be stored normalised is refused by index; nothing is
        then stored. The loop calls :meth:`add_slabs_lean`, which stores the same rows.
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
        squared = np.einsum("ij,ij->i", A, A)
        plain = bool(m) and _SQUARED_NORM_LOW < squared.min() and squared.max() < np.inf
        if plain:  # the common case: the plain norm neither overflows nor underflows
            norm = np.sqrt(squared)
            G_hat, c_hat, w_hat, kappa = A / norm[:, None], b / norm, width / norm, 1.0
        else:
            G_hat, c_hat, w_hat, norm, kappa = _normalise(A, b, width)
        stored = self._write_slabs(G_hat, c_hat, w_hat, norm, kappa, t_rows, tags, plain)
        if stored is None:
            start, stop = self._m, self._m + 2 * m
            h_up, h_down = self._h[start:stop:2], self._h[start + 1:stop:2]
            finite = np.isfinite(h_up) & np.isfinite(h_down) & np.isfinite(norm)
            _refuse_unstorable(finite, "slabs (rows of A)", "divide a, b and width of the slab "
                                                            "by a common factor")
        return stored

    def add_slabs_lean(self, A, b, width, t=None, *, tag=None) -> slice:
        """``add_slabs`` for the per-sample loop: the same rows, the same refusals, less work.

        When the arguments already have the loop's form (A a float64 array of shape (k, n); b
        and width float64 arrays of shape (k,); t a finite float or None; tag None, an
        integer or an integer array of shape (k,)), the checks are the few that the numbers
        themselves need: the squared row norms lie strictly between 2⁻¹⁰⁰⁰ and inf (so no
        entry of A is NaN or inf), min(width) ≥ 0, and every stored right-hand side is finite
        (so b and width hold no NaN or inf). Anything else (another form, a check that fails)
        is handed to ``add_slabs``, which stores the rows or raises exactly its own
        ``InvalidInputError``; nothing is stored before that. The normalisation is the same
        code as ``add_slabs``'s, so the stored rows are identical bit for bit.
        """
        if not (type(A) is np.ndarray and A.dtype == _FLOAT and A.ndim == 2
                and A.shape[1] == self._n and type(b) is np.ndarray and b.dtype == _FLOAT
                and type(width) is np.ndarray and width.dtype == _FLOAT
                and b.shape == width.shape == A.shape[:1] and A.shape[0]):
            return self.add_slabs(A, b, width, t, tag=tag)
        stamp, label = _lean_stamp(t), _lean_tags(tag, A.shape[0])
        if stamp is None or label is None:
            return self.add_slabs(A, b, width, t, tag=tag)
        squared = np.einsum("ij,ij->i", A, A)
        if not (_all_between(squared, _SQUARED_NORM_LOW, np.inf) and _all_at_least(width, 0.0)):
            return self.add_slabs(A, b, width, t, tag=tag)
        norm = np.sqrt(squared)
        stored = self._write_slabs(A / norm[:, None], b / norm, width / norm, norm, 1.0, stamp,
                                   label, True)
        return self.add_slabs(A, b, width, t, tag=tag) if stored is None else stored

    def _write_slabs(self, G_hat, c_hat, w_hat, norm, kappa, t_rows, tags,
                     norm_finite: bool) -> slice | None:
        """Store normalised slabs as the rows (ĝ, ĉ) and (−ĝ, −ĉ), or store nothing and return
        None when a right-hand side (or, unless ``norm_finite``, a norm) is not finite.
        ``kappa``, ``t_rows`` and ``tags`` are per slab or one value for all."""
        m = G_hat.shape[0]
        self._reserve(2 * m)
        start, stop = self._m, self._m + 2 * m
        if self._rounding_rows > start:
            self._rounding_rows = start
        up, down = slice(start, stop, 2), slice(start + 1, stop, 2)
        # Written past the live rows first: until self._m moves, a refused slab changes nothing.
        relaxed = self._level * w_hat
        np.add(c_hat, relaxed, out=self._h[up])
        np.subtract(relaxed, c_hat, out=self._h[down])
        if not (_all_finite(self._h[start:stop]) and (norm_finite or _all_finite(norm))):
            return None
        self._G[up] = G_hat
        np.negative(G_hat, out=self._G[down])
        self._c[up] = c_hat
        np.negative(c_hat, out=self._c[down])
        # slice writes: for a sample's few rows NumPy's per-call cost is the whole cost
        for arr, value in ((self._w, w_hat), (self._norm, norm), (self._kappa, kappa),
                           (self._t, t_rows), (self._tag, tags)):
            if isinstance(value, np.ndarray):
                arr[up] = value
                arr[down] = value
            else:
                arr[start:stop] = value
        self._m = stop
        return slice(start, stop)

    def _stamps(self, t, m: int) -> np.ndarray:
        return time_stamps(t, m)

    def _tags(self, tag, m: int) -> np.ndarray:
        return integer_tags(tag, m)

    # ------------------------------------------------------------------ forgetting
    def reset(self) -> None:
        """Discard every data row (prior rows stay) and return to the nominal level."""
        self._m = self._n_prior
        self._pruned_level = None
        self.set_level(1.0)

    def forget_before(self, t: float) -> int:
        """Drop data rows stamped earlier than ``t`` (a sliding window; unstamped rows, time
        NaN, are never forgotten). Returns how many. Safe after ``prune()``: see ``prune``."""
        t = time_value(t, "forget_before time")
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
        self._rounding_rows = 0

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
        """Largest computed normalised violation among rows ``start:`` and the row where it
        occurs (θ units, not divided by ``length_scale``).

        This is the per-sample check: O(n × new rows), no solver. Returns (−inf, −1) if there
        are no such rows. A row that evaluates to NaN counts as violated by +inf, so a NaN never
        passes the check.
        """
        if type(start) is not int and (isinstance(start, bool)
                                       or not isinstance(start, int | np.integer)):
            raise InvalidInputError(f"start must be a non-negative integer row index, "
                                    f"got {start!r}")
        if start < 0:
            raise InvalidInputError(f"start must be a non-negative integer row index, "
                                    f"got {start!r}")
        m = self._m
        if start >= m:
            return -np.inf, -1
        theta = point(theta, self._n)
        v = self._G[start:m] @ theta
        v -= self._h[start:m]  # in place: the new rows' product is the only allocation
        i = int(v.argmax())  # argmax stops at the first NaN
        worst = float(v[i])
        return (np.inf if worst != worst else worst), start + i

    def box_violation(self, theta) -> float:
        """Largest computed violation of a box side at θ (θ units)."""
        theta = point(theta, self._n)
        return float(np.max(np.maximum(self._lower - theta, theta - self._upper)))

    @property
    def length_scale(self) -> float:
        """L: the largest half-width of the prior box (for a zero-width box its largest |bound|,
        or 1). Tolerances are relative to it: ``tol`` means a distance of ``tol · L``."""
        return self._length_scale

    def rounding_bound(self, theta) -> np.ndarray:
        """rᵢ(θ) = 4(n+2)·eps·(√n·‖θ‖∞ + |ĉᵢ| + level·ŵᵢ) + tiny for every stored row.

        It bounds |computed − exact| for the violation ĝᵢᵀθ − ĥᵢ of the row as the user gave it
        (divided by its norm): the dot product and subtraction in floating point (≤ (n+1)·eps
        relative to |ĝᵢ|ᵀ|θ| + |ĥᵢ|, and |ĝᵢ|ᵀ|θ| ≤ √n‖θ‖∞ for a unit row) plus the rounding of
        the normalisation itself (a few eps relative per stored entry; ``tiny``, the smallest
        normal float, covers an entry that underflowed). O(m), no matrix product.
        """
        theta_size = float(np.sqrt(self._n) * np.max(np.abs(point(theta, self._n))))
        return self._rounding_factor * (theta_size + self._rhs_size()) + _TINY

    def _rounding_up_to(self, m: int) -> np.ndarray:
        """4(n+2)·eps·(|ĉᵢ| + level·ŵᵢ) for rows 0..m−1, the same floats as
        ``_rhs_size() * _rounding_factor``; rows cached by an earlier call are not recomputed."""
        done = self._rounding_rows
        if done < m:
            size = np.abs(self._c[done:m], out=self._rounding[done:m])
            if self._level:
                size += self._level * self._w[done:m]
            size *= self._rounding_factor
            self._rounding_rows = m
        return self._rounding[:m]

    def _rhs_size(self) -> np.ndarray:
        """|ĉᵢ| + level·ŵᵢ of every stored row (ŵ ≥ 0 is checked on every way in)."""
        m = self._m
        size = np.abs(self._c[:m])
        if self._level:
            size += self._level * self._w[:m]
        return size

    def certify(self, theta, tol: float = DEFAULT_TOL) -> Certificate:
        """Check θ itself against every stored row and the box, with a rounding bound.

        ``certified`` is True only if every row and every box side holds within ``tol · L``
        *exactly*: the computed violation plus its rounding bound (``rounding_bound``) is at most
        that. A NaN anywhere (in θ or in a row) gives ``certified=False`` and NaN. O(mn).
        """
        # This runs at every event, on every point a rule hands out: scalar arithmetic where
        # NumPy's per-call overhead would dominate, and no temporary that is not needed.
        tol = tolerance(tol)
        if not (isinstance(theta, np.ndarray) and theta.dtype == np.float64):
            theta = real_array(theta, "theta")
        if theta.shape != (self._n,):
            raise InvalidInputError(f"theta must have length {self._n}, got shape {theta.shape}")
        m = self._m
        return self._certified(theta, self._h[:m] - self._G[:m] @ theta, tol)

    def _certified(self, theta: np.ndarray, slack: np.ndarray, tol: float) -> Certificate:
        """``certify`` of a float64 θ of length n, given ``slack`` = ĥ − Ĝθ evaluated from the
        live rows at this very θ (the selection rules keep it from their last all-row check,
        so the check is not repeated)."""
        m = self._m
        # ndarray methods rather than np.max: the same reductions, NaN included, less dispatch
        theta_size = float(self._sqrt_n * np.abs(theta).max())
        if m:
            bound = self._rounding_up_to(m) - slack
            row_bound = float(bound.max()) + self._rounding_factor * theta_size + _TINY
        else:
            row_bound = 0.0
        # x ↦ x + 2·eps·|x| (_box_rounding) is increasing, so its maximum is at the largest excess
        box_excess = float(np.maximum(self._lower - theta, theta - self._upper).max())
        box_bound = box_excess + 2.0 * _EPS * abs(box_excess)
        if row_bound != row_bound or box_bound != box_bound:  # NaN: Python's max would skip it
            worst = float("nan")
        else:
            worst = max(row_bound, box_bound, 0.0)
        return Certificate(bool(worst <= tol * self._length_scale), worst, slack)

    def _threshold(self, tol) -> float:
        return tolerance(tol) * self.length_scale

    def _violated(self, theta: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """(box coordinates, stored rows) violated by more than τ at θ, in exact arithmetic."""
        lower, upper = self._lower, self._upper
        exact_tau = Fraction(tau)

        def box_excess(j: int) -> bool:
            x = Fraction(float(theta[j]))
            return (Fraction(float(lower[j])) - x > exact_tau
                    or x - Fraction(float(upper[j])) > exact_tau)

        excess = np.maximum(lower - theta, theta - upper)
        box = _decide(excess, _box_rounding(excess), tau, box_excess)
        m, level = self._m, self._level
        G, c, w = self._G[:m], self._c[:m], self._w[:m]

        def row_excess(i: int) -> bool:
            try:
                return _exact_row_excess(G[i], theta, float(c[i]), float(w[i]), level,
                                         exact_tau)
            except (ValueError, OverflowError):  # a NaN or inf entry: cannot pass
                return True

        rows = _decide(G @ theta - self._h[:m], self.rounding_bound(theta), tau, row_excess)
        return box, rows

    def contains(self, theta, tol: float = DEFAULT_TOL) -> bool:
        """Whether θ satisfies the box and every stored row within the distance ``tol · L``,
        exactly for the stored rows (the module docstring says how). ``tol`` ≥ 0, relative."""
        tau = self._threshold(tol)
        theta = theta_vector(theta, self._n)
        box, rows = self._violated(theta, tau)
        return not (box.any() or rows.any())

    def violations(self, theta, tol: float = 0.0) -> list[Violation]:
        """Every row and box side violated at θ by more than ``tol · L``, worst first.

        A row is listed exactly when ``contains(θ, tol)`` holds it violated, so the list is
        empty if and only if θ is contained. Distances are the computed ones (θ units); a row
        that evaluates to NaN is listed first with NaN distance.
        """
        tau = self._threshold(tol)
        theta = theta_vector(theta, self._n)
        box, violated = self._violated(theta, tau)
        records: list[Violation] = []
        for j in np.flatnonzero(box):
            d = float(np.maximum(self._lower[j] - theta[j], theta[j] - self._upper[j]))
            records.append(Violation(-1, float("nan"), -1, d, d, int(j)))
        rows = self._arrays()
        v = rows.G @ theta - rows.h
        for i in np.flatnonzero(violated):
            records.append(Violation(int(i), float(self._t[i]), int(self._tag[i]),
                                     float(v[i] * self._norm[i]), float(v[i])))
        records.sort(key=lambda r: -np.inf if np.isnan(r.distance) else -r.distance)
        return records

    def describe_row(self, i: int) -> tuple[float, int, float]:
        """(time stamp, tag, ‖g‖) of stored row i: what a violation of it means in data terms."""
        i = row_index(i, self._m)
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
        The point is certified by ``certify(theta, tol)``. Status ``infeasible`` means the set is
        proven empty; ``figure`` is then a negative upper bound on the (signed) radius.
        """
        # every option, tol included, is checked there (once); imported with the module, not
        # here: an import statement per event cost about a microsecond (select never imports
        # sets, so there is no cycle)
        return _chebyshev_center(self, solver=solver, previous=previous,
                                 working_set=working_set, tie_break=tie_break,
                                 depth_fraction=depth_fraction, strategy=strategy, tol=tol)

    def _default_backend(self):
        """The default chain (``solver=None``), built once per set: building it costs more than
        a working-set solve (registry look-ups, Clarabel's settings), and a chain holds no
        per-call state (its members keep only their settings), so every event may share it."""
        chain = self._default_chain
        if chain is None:
            from ..select._common import resolve_backend

            chain = self._default_chain = resolve_backend(None)
        return chain

    def __getstate__(self) -> dict:
        # the cached chain holds solver modules: a copied or pickled set builds its own, so
        # the set copies exactly as it did before the chain was cached
        return {**self.__dict__, "_default_chain": None}

    def is_empty(self, solver: str | None = None, tol: float = DEFAULT_TOL) -> bool:
        """True when the set is proven empty, False when a point is certified within ``tol``;
        ``SolverBackendError`` when neither could be established."""
        tol = tolerance(tol)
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

        tol = tolerance(tol)
        margin = tolerance(margin, "margin")
        return project(self, theta, solver=solver, margin=margin, tol=tol)

    def least_level(self, solver: str | None = None, *, previous=None,
                    tol: float = DEFAULT_TOL) -> Solution:
        """Smallest level γ ≥ 0 at which the set is non-empty (min γ s.t. |aᵀθ − b| ≤ γw).

        ``figure`` is γ, recomputed from all rows at the returned θ.
        """
        from ..select.least_level import least_level

        tol = tolerance(tol)
        return least_level(self, solver=solver, previous=previous, tol=tol)

    def bounding_box(self, solver: str | None = None, *, tol: float = DEFAULT_TOL,
                     enlarge: float = 0.0) -> BoundingBox:
        """Axis-aligned outer bound of the set (2n LPs), padded for solver round-off.

        ``enlarge`` bounds the set with every row (and the box) relaxed by that distance
        (θ units).
        """
        from ..select.bounds import bounding_box

        tol = tolerance(tol)
        enlarge = tolerance(enlarge, "enlarge")
        return bounding_box(self, solver=solver, tol=tol, enlarge=enlarge)

    def prune(self, solver: str | None = None, *, tol: float = DEFAULT_TOL) -> int:
        """Drop data rows that are redundant now and after any later ``forget_before``.

        Returns how many were dropped. Afterwards every answer ``contains(θ, tol')`` with
        tol' ≤ ``tol`` is the one the unpruned set would give, after any sequence of
        ``forget_before`` and ``add_*`` calls (``reset`` drops every data row anyway). The level
        is frozen until ``reset()`` because another level could need the dropped rows. Costs up
        to 2n LPs for each of at most 8 + 1 time-stamp thresholds; the loop never calls it.

        Rule. Let stamps be the rows' times with NaN (never forgotten) read as +inf, and
        τ₁ > τ₂ > … thresholds taken among them (+inf if some row is unstamped, then up to 8
        quantiles of the finite stamps, the oldest included). Rₖ is the set of prior rows and
        data rows stamped ≥ τₖ; Bₖ is an outer box, proven by LP duality, of Sₖ = {θ in the box
        relaxed by ε : every row of Rₖ holds within ε}, ε = tol·L. A data row j is dropped only
        if, for some k with τₖ ≥ tⱼ, it holds *strictly* on Bₖ in exact arithmetic (its maximum
        over Bₖ, computed, plus the rounding bound of that evaluation, is below its
        right-hand side). A g = 0 row with right-hand side ≥ 0 holds everywhere and is dropped.

        Why it is sound. After forget_before(t'), the rows a pruned row j could matter for are
        those with tⱼ ≥ t'; its box has τₖ ≥ tⱼ ≥ t', so every row of Rₖ is still there (in the
        unpruned set). Let θ satisfy the kept rows and the box within ε. Claim: θ ∈ Sₖ for every
        k with τₖ ≥ t', by induction from the newest threshold. A row i of Rₖ is kept (θ holds
        it), or was dropped by a box Bₗ with τₗ ≥ tᵢ ≥ τₖ: if l < k, θ ∈ Sₗ ⊆ Bₗ by induction and
        the row holds strictly at θ; if l = k, take p ∈ Sₖ (non-empty: Bₖ was found) and walk
        from p to θ. If θ ∉ Sₖ the walk leaves Sₖ at a point e where some constraint of Sₖ is
        active and then increases; it is not a row dropped by Bₖ (those are strictly inside Bₖ ⊇
        Sₖ ∋ e), nor any other row (θ holds them, and a linear constraint increasing past its
        bound at e exceeds it at θ), nor a box side (likewise): a contradiction. So θ ∈ Sₖ ⊆ Bₖ
        and every row dropped by Bₖ holds strictly at θ. Rows added later are kept rows, and
        ε' ≤ ε only shrinks the sets, so membership within tol' is unchanged.
        """
        tol = tolerance(tol)
        p, m = self._n_prior, self._m
        if m == p:
            return 0
        stamps = np.where(np.isnan(self._t[p:m]), np.inf, self._t[p:m])
        redundant = self._constant_rows_that_hold(p, m)
        constant = self._kappa[p:m] == 0
        epsilon = tol * self.length_scale
        for threshold in _prune_thresholds(stamps):
            eligible = (stamps <= threshold) & ~redundant & ~constant
            if not eligible.any():
                continue
            members = stamps >= threshold
            subset = self._restricted(members)
            box = subset.bounding_box(solver, tol=tol, enlarge=epsilon + subset._exact_pad(epsilon))
            if box.lower is None:
                continue  # Sₖ empty or unproven: it cannot drop anything
            redundant |= eligible & self._strictly_inside(box.lower, box.upper, p, m)
        dropped = int(np.count_nonzero(redundant))
        if dropped:
            self._compact(np.concatenate([np.ones(p, dtype=bool), ~redundant]))
            self._pruned_level = self._level
        return dropped

    def _constant_rows_that_hold(self, p: int, m: int) -> np.ndarray:
        """g = 0 rows whose right-hand side ĉ + level·ŵ is ≥ 0 in exact arithmetic."""
        holds = np.zeros(m - p, dtype=bool)
        level = Fraction(self._level)
        for i in np.flatnonzero(self._kappa[p:m] == 0):
            rhs = Fraction(float(self._c[p + i])) + level * Fraction(float(self._w[p + i]))
            holds[i] = rhs >= 0
        return holds

    def _restricted(self, data_rows: np.ndarray) -> HalfspaceSet:
        """A copy holding the prior rows and the data rows selected by the mask."""
        keep = np.concatenate([np.ones(self._n_prior, dtype=bool), data_rows])
        rows = self.rows()
        subset = Rows(*(getattr(rows, name)[keep] for name in ("G", "c", "w", "norm", "t",
                                                                "tag")))
        other = HalfspaceSet(self._lower, self._upper, capacity=max(subset.G.shape[0], 16))
        other._load_rows(subset, self._n_prior, self._level, None)
        return other

    def _exact_pad(self, epsilon: float) -> float:
        """Extra enlargement so the LPs' float rows (ĥ, lower − ε) contain the exact relaxed
        set that ``contains`` decides: a few eps of every right-hand side and bound."""
        rhs_size = float(np.max(self._rhs_size(), initial=0.0))
        bound_size = float(np.max(np.maximum(np.abs(self._lower), np.abs(self._upper))))
        return 8.0 * _EPS * (rhs_size + bound_size + epsilon)

    def _strictly_inside(self, lower, upper, p: int, m: int) -> np.ndarray:
        """Rows p:m whose maximum over the box [lower, upper], plus its rounding bound, is
        below the right-hand side: they hold strictly on the box in exact arithmetic."""
        G, h = self._G[p:m], self._h[p:m]
        highest = np.maximum(G * lower, G * upper).sum(axis=1)
        corner = float(np.max(np.maximum(np.abs(lower), np.abs(upper))))
        bound = (self._rounding_factor * (np.sqrt(self._n) * corner + self._rhs_size()[p:m])
                 + _TINY)
        return (highest + bound < h) & (self._kappa[p:m] > 0)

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
        """Read a file written by ``save``. Every array and header field is checked (shapes,
        dtypes, NaN/inf, unit rows, counts, levels); a file that fails any check raises
        ``InvalidInputError`` naming the field, so a loaded set holds what ``save`` can write."""
        header, arrays = _read_archive(path)
        try:
            return cls._from_checked(header, arrays)
        except InvalidInputError as exc:
            raise InvalidInputError(f"{path}: not a valid saved HalfspaceSet: {exc}") from exc

    @classmethod
    def _from_checked(cls, header: dict, arrays: dict) -> HalfspaceSet:
        unknown = sorted(set(header) - _HEADER_KEYS)
        missing = sorted(_HEADER_KEYS - set(header))
        if unknown or missing:
            raise InvalidInputError(f"header keys: unknown {unknown}, missing {missing}")
        n = _header_int(header, "n", minimum=1)
        lower = _float_array(arrays, "lower", (n,))
        upper = _float_array(arrays, "upper", (n,))
        if not (np.isfinite(lower).all() and np.isfinite(upper).all()):
            raise InvalidInputError("lower/upper contain NaN or inf")
        if np.any(lower > upper):
            raise InvalidInputError(f"lower exceeds upper at coordinates "
                                    f"{np.flatnonzero(lower > upper)[:5].tolist()}")
        G = _float_array(arrays, "G", None, ndim=2)
        if G.shape[1] != n:
            raise InvalidInputError(f"G has {G.shape[1]} columns, header n = {n}")
        m = G.shape[0]
        c, w, norm, t = (_float_array(arrays, name, (m,)) for name in ("c", "w", "norm", "t"))
        tag = arrays["tag"]
        if tag.dtype.kind not in "iu" or tag.shape != (m,):
            raise InvalidInputError(f"tag must be {m} integers, got dtype {tag.dtype} shape "
                                    f"{tag.shape}")
        tag = integer_tags(tag, m)  # refuses values int64 cannot hold (a uint64 2**63 + 5)
        for name, values in (("G", G), ("c", c), ("w", w), ("norm", norm)):
            # reshape (m, size/m), not (m, -1): -1 is undefined for a set without rows
            finite = np.isfinite(values).reshape(m, values.size // m if m else 0)
            bad = np.flatnonzero(~finite.all(axis=1))
            if bad.size:
                raise InvalidInputError(f"{name} holds NaN or inf in rows {bad[:5].tolist()}")
        if np.isinf(t).any():
            raise InvalidInputError(f"t holds ±inf in rows "
                                    f"{np.flatnonzero(np.isinf(t))[:5].tolist()} "
                                    "(NaN means unstamped)")
        if (w < 0).any():
            raise InvalidInputError(f"w is negative in rows {np.flatnonzero(w < 0)[:5].tolist()}")
        if not (norm > 0).all():
            raise InvalidInputError(f"norm is not positive in rows "
                                    f"{np.flatnonzero(~(norm > 0))[:5].tolist()}")
        length = np.sqrt(np.einsum("ij,ij->i", G, G))
        zero = length == 0
        unit = np.abs(length - 1.0) <= _UNIT_SLACK * (n + 2) * _EPS
        if not (unit | zero).all():
            raise InvalidInputError(f"G rows {np.flatnonzero(~(unit | zero))[:5].tolist()} are "
                                    "neither unit vectors nor zero")
        if (zero & (norm != 1.0)).any():
            raise InvalidInputError(f"zero G rows "
                                    f"{np.flatnonzero(zero & (norm != 1.0))[:5].tolist()} "
                                    "must have norm 1 (κ = 0 rows)")
        n_prior = _header_int(header, "n_prior", minimum=0)
        if n_prior > m:
            raise InvalidInputError(f"n_prior = {n_prior} exceeds the {m} stored rows")
        if (w[:n_prior] != 0).any():
            raise InvalidInputError("prior rows must be hard (w = 0)")
        level = _header_level(header, "level")
        pruned_level = header["pruned_level"]
        if pruned_level is not None:
            pruned_level = _header_level(header, "pruned_level")
            if pruned_level != level:
                raise InvalidInputError(f"pruned_level {pruned_level} differs from level {level}")
        S = cls(lower, upper, capacity=max(m, 16))
        S._load_rows(Rows(G, c, w, norm, t, tag), n_prior, level, pruned_level)
        return S

    def __repr__(self) -> str:
        return (f"HalfspaceSet(n={self._n}, rows={self._m}, prior_rows={self._n_prior}, "
                f"level={self._level:g})")


def _prune_thresholds(stamps: np.ndarray) -> list[float]:
    """+inf if some row is unstamped, then up to 8 quantiles of the finite stamps (newest
    first, the oldest always included so the oldest rows can use every row)."""
    finite = np.unique(stamps[np.isfinite(stamps)])
    if finite.size > _PRUNE_THRESHOLDS:
        picks = np.unique(np.round(np.linspace(0, finite.size - 1, _PRUNE_THRESHOLDS)))
        finite = finite[picks.astype(int)]
    thresholds = finite[::-1].tolist()
    return ([np.inf] if np.isinf(stamps).any() else []) + thresholds


def _read_archive(path) -> tuple[dict, dict]:
    """The JSON header and the arrays of a saved set; anything else is InvalidInputError."""
    try:
        loaded = np.load(Path(path), allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InvalidInputError(f"{path}: not a saved HalfspaceSet ({exc})") from exc
    if not isinstance(loaded, np.lib.npyio.NpzFile):  # a bare .npy array
        raise InvalidInputError(f"{path}: not a saved HalfspaceSet (not an .npz archive)")
    try:
        with loaded as data:
            names = set(data.files)
            if names != _ARRAY_KEYS:
                raise InvalidInputError(
                    f"{path}: not a saved HalfspaceSet (arrays: unknown "
                    f"{sorted(names - _ARRAY_KEYS)}, missing {sorted(_ARRAY_KEYS - names)})")
            arrays = {name: data[name] for name in sorted(_ARRAY_KEYS)}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        if isinstance(exc, InvalidInputError):
            raise
        raise InvalidInputError(f"{path}: not a saved HalfspaceSet (unreadable: {exc})") from exc
    raw = arrays.pop("header")
    if raw.shape != () or raw.dtype.kind != "U":
        raise InvalidInputError(f"{path}: not a saved HalfspaceSet (header is not a JSON string)")
    try:
        header = json.loads(str(raw))
    except ValueError as exc:
        raise InvalidInputError(f"{path}: not a saved HalfspaceSet (header: {exc})") from exc
    if not isinstance(header, dict):
        raise InvalidInputError(f"{path}: not a saved HalfspaceSet (header is not a mapping)")
    if header.get("format") != _FORMAT or header.get("version") != _FORMAT_VERSION \
            or isinstance(header.get("version"), bool | float):
        raise InvalidInputError(f"{path}: unsupported format {header.get('format')!r} "
                                f"version {header.get('version')!r}")
    return header, arrays


def _header_int(header: dict, name: str, *, minimum: int) -> int:
    value = header[name]
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise InvalidInputError(f"header {name} must be an integer ≥ {minimum}, got {value!r}")
    return value


def _header_level(header: dict, name: str) -> float:
    value = header[name]
    if isinstance(value, bool) or not isinstance(value, int | float) \
            or not (np.isfinite(value) and value >= 0):
        raise InvalidInputError(f"header {name} must be a finite number ≥ 0, got {value!r}")
    return float(value)


def _float_array(arrays: dict, name: str, shape, *, ndim: int = 1) -> np.ndarray:
    value = arrays[name]
    if value.dtype.kind != "f" or value.ndim != ndim or (shape is not None
                                                         and value.shape != shape):
        expected = f"shape {shape}" if shape is not None else f"{ndim}-D"
        raise InvalidInputError(f"{name} must be a float array of {expected}, got dtype "
                                f"{value.dtype} shape {value.shape}")
    return value.astype(float)
