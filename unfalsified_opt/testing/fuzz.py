"""Fuzz campaign: random hard sets through every selection rule and backend, every answer
checked by the independent oracle of ``oracle.py``.

    python -m unfalsified_opt.testing.fuzz --sets 10000 --seed 1 --budget 36000   # long run
    python -m unfalsified_opt.testing.fuzz --sets 40 --seed 0 --quick              # a minute

Generators (each a seeded ``numpy.random.Generator`` → raw rows) include what property tests
usually ``assume`` away: sets without interior (zero-width slabs, the same row as ≤ and ≥),
rows scaled by 10**U(−150, 150) and beyond, boxes far from the origin and very narrow,
duplicated and nearly parallel rows, and sets empty by construction (so that "undecided"
and "infeasible" can be counted). Besides the selection rules, set operations are fuzzed:
prune → forget_before, prune → set_level, save → load, and corrupted files on load.

The table has one line per (generator, rule, backend). The columns in capitals must be 0:
BAD_CERT (a certified θ that violates a raw row beyond the documented tolerance, decided in
exact rational arithmetic), REFUTED ("empty" although the oracle found a point satisfying
every raw row exactly), WRONG (a membership answer changed by prune/forget/set_level/save,
a corrupted file accepted, "not empty" on a set empty by construction, a bounding box that
misses an exact point of the set) and EXC (an exception other than the documented ones).
Backends: the default chain, every installed one, and "chaos" (a seeded liar around
Clarabel: perturbed x called optimal, solver errors, false "infeasible", made-up multipliers),
because no backend answer may be trusted unchecked. Documented outcomes that are not answers:
InvalidInputError when a set refuses a row or a file ("rejected"), SolverBackendError
("raised"), PruningError from set_level after prune. Each failure is printed with its
reproduction (``--seed S --index K``). Exit code 1 if any
must-be-0 count is nonzero.
"""

from __future__ import annotations

import argparse
import importlib.util
import io
import json
import sys
import tempfile
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from .. import HalfspaceSet, QuadraticSet, available_solvers
from ..errors import InvalidInputError, PruningError, SolverBackendError
from .oracle import RawPolytope, RawQuadratic

TOL = 1e-8
"""The tolerance every query is called with (relative, docs/engine.md "Tolerance model")."""

COLUMNS = ("answers", "certified", "BAD_CERT", "empty", "REFUTED", "undecided", "other",
           "raised", "rejected", "WRONG", "EXC")
MUST_BE_ZERO = ("BAD_CERT", "REFUTED", "WRONG", "EXC")

POLYTOPE_RULES = ("chebyshev", "chebyshev_no_tie", "deep_projection", "projection",
                  "least_level", "is_empty", "bounding_box", "prune_forget", "prune_set_level")
QUADRATIC_RULES = ("deepest_point", "project", "is_empty")
QUADRATIC_PRUNE = ("prune_forget",)
FILE_CHECKS = ("contains", "save_load", "corrupt_load")
NO_BACKEND = "-"


# ---------------------------------------------------------------------------- cases
@dataclass
class PolytopeCase:
    """Raw data handed to a HalfspaceSet: hard rows Gθ ≤ h and slabs |Aθ − b| ≤ width."""

    lower: np.ndarray
    upper: np.ndarray
    G: np.ndarray
    h: np.ndarray
    hard_t: np.ndarray
    A: np.ndarray
    b: np.ndarray
    width: np.ndarray
    slab_t: np.ndarray
    known: str = "unknown"  # "empty", "nonempty" or "unknown"
    witness: np.ndarray | None = None  # a point in (or within rounding of) the set
    target: np.ndarray | None = None  # the point to project (random in the box if None)

    @property
    def n(self) -> int:
        return self.lower.shape[0]

    def build(self) -> HalfspaceSet:
        S = HalfspaceSet.box(self.lower, self.upper, capacity=16)
        if self.G.shape[0]:
            S.add_halfspaces(self.G, self.h, t=self.hard_t)
        if self.A.shape[0]:
            S.add_slabs(self.A, self.b, self.width, t=self.slab_t)
        return S

    def oracle(self, hard_only: bool = False) -> RawPolytope:
        if hard_only:
            return RawPolytope(self.lower, self.upper, self.G, self.h, np.zeros(len(self.h)))
        G = np.vstack([self.G.reshape(-1, self.n), self.A, -self.A])
        h = np.concatenate([self.h, self.b, -self.b])
        w = np.concatenate([np.zeros(len(self.h)), self.width, self.width])
        return RawPolytope(self.lower, self.upper, G, h, w)

    def stamps(self) -> np.ndarray:
        return np.concatenate([self.hard_t, self.slab_t])


@dataclass
class QuadraticCase:
    """Raw data handed to a QuadraticSet: rows θᵀAθ − 2θᵀB + C ≤ 0 and linear rows Gθ ≤ h."""

    lower: np.ndarray
    upper: np.ndarray
    quad: list  # of (A, B, C, t)
    G: np.ndarray
    h: np.ndarray
    lin_t: np.ndarray
    known: str = "unknown"
    witness: np.ndarray | None = None
    target: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.lower.shape[0]

    def build(self) -> QuadraticSet:
        S = QuadraticSet.box(self.lower, self.upper, capacity=16)
        for A, B, C, t in self.quad:
            S.add_quadratic(A, B, C, t=t)
        if self.G.shape[0]:
            S.add_halfspaces(self.G, self.h, t=self.lin_t)
        return S

    def oracle(self) -> RawQuadratic:
        rows = [(A, B, C) for A, B, C, _ in self.quad]
        rows += [(np.zeros((self.n, self.n)), -0.5 * g, -hi) for g, hi in zip(self.G, self.h,
                                                                            strict=True)]
        return RawQuadratic(self.lower, self.upper, rows)

    def stamps(self) -> np.ndarray:
        return np.concatenate([np.array([t for *_, t in self.quad], float), self.lin_t])


def _empty_rows(n):
    return np.zeros((0, n)), np.zeros(0), np.zeros(0)


def _slabs_around(rng, theta, m, reach, loose=0.3):
    """m slabs that contain θ with margin: |aᵀθ − b| ≤ 0.9·width at most."""
    n = theta.shape[0]
    A = rng.normal(size=(m, n)) * rng.uniform(0.1, 10.0, size=(m, 1))
    width = rng.uniform(0.2, 1.0, m) * np.linalg.norm(A, axis=1) * reach
    width[rng.random(m) < loose] *= 50.0  # far, redundant slabs give prune work to do
    b = A @ theta + rng.uniform(-0.9, 0.9, m) * width
    return A, b, width


def _hard_around(rng, theta, m, reach):
    n = theta.shape[0]
    G = rng.normal(size=(m, n))
    h = G @ theta + rng.uniform(0.1, 1.0, m) * np.linalg.norm(G, axis=1) * reach
    return G, h


def _interior(rng, index, centre=None, half=None) -> PolytopeCase:
    n = int(rng.integers(1, 5)) if centre is None else centre.shape[0]
    if half is None:
        half = np.full(n, 10 ** rng.uniform(0, 3))
    centre = np.zeros(n) if centre is None else centre
    lower, upper = centre - half, centre + half
    theta = centre + rng.uniform(-0.5, 0.5, n) * half
    m = int(rng.integers(2, 14))
    A, b, width = _slabs_around(rng, theta, m, float(np.min(half)) * rng.uniform(0.05, 0.5))
    k = int(rng.integers(0, 3))
    G, h = _hard_around(rng, theta, k, float(np.min(half)) * 0.3)
    return PolytopeCase(lower, upper, G, h, rng.integers(0, 4, k).astype(float), A, b, width,
                        rng.integers(0, 4, m).astype(float), "nonempty", theta)


def gen_interior(rng, index):
    return _interior(rng, index)


def gen_zero_interior(rng, index):
    """A line aᵀθ = aᵀp (a zero-width slab) through a nonempty set; the first case is the
    issue's (box ±1e3, a = (0.88254, 0.58035), p = (−409.15, 160.50))."""
    if index % 3 == 0:
        a, p, n = np.array([0.88254, 0.58035]), np.array([-409.15, 160.50]), 2
    else:
        n = int(rng.integers(1, 5))
        a, p = rng.normal(size=n), rng.uniform(-600, 600, n)
    lower, upper = np.full(n, -1e3), np.full(n, 1e3)
    m = int(rng.integers(0, 6))
    A, b, width = _slabs_around(rng, p, m, 100.0, loose=0.0)
    A, b, width = np.vstack([a, A]), np.r_[a @ p, b], np.r_[0.0, width]
    G, h = _empty_rows(n)[:2]
    if index % 3 == 1:  # the same hard row as ≤ and ≥
        G, h = np.vstack([np.eye(n)[0], -np.eye(n)[0]]), np.array([p[0], -p[0]])
    return PolytopeCase(lower, upper, G, h, np.zeros(len(h)), A, b, width,
                        rng.integers(0, 3, len(b)).astype(float), "nonempty", p)


def gen_thin(rng, index):
    """Sets thinner than any fixed shrink: θ₁ ≤ 0.2 and θ₁ ≥ 0.2, or a slab of width 1e-12
    to 1e-7 relative to the box."""
    n = int(rng.integers(1, 4))
    half = 10 ** rng.uniform(-1, 2)
    lower, upper = np.full(n, -half), np.full(n, half)
    p = rng.uniform(-0.5, 0.5, n) * half
    if index % 2 == 0:
        p[0] = 0.2 * half
        G, h = np.vstack([np.eye(n)[0], -np.eye(n)[0]]), np.array([p[0], -p[0]])
        A, b, width = _slabs_around(rng, p, int(rng.integers(0, 4)), half * 0.3, loose=0.0)
    else:
        G, h = _empty_rows(n)[:2]
        a = rng.normal(size=n)
        rel = 10 ** rng.uniform(-12, -7)
        A, b, width = _slabs_around(rng, p, int(rng.integers(0, 4)), half * 0.3, loose=0.0)
        A = np.vstack([a, A])
        b = np.r_[a @ p, b]
        width = np.r_[rel * half * np.linalg.norm(a), width]
    return PolytopeCase(lower, upper, G, h, np.zeros(len(h)), A, b, width,
                        rng.integers(0, 3, len(b)).astype(float), "nonempty", p)


def _scale_rows(rng, case: PolytopeCase, low, high) -> PolytopeCase:
    fg = 10 ** rng.uniform(low, high, len(case.h))
    fa = 10 ** rng.uniform(low, high, len(case.b))
    case.G, case.h = case.G * fg[:, None], case.h * fg
    case.A, case.b, case.width = case.A * fa[:, None], case.b * fa, case.width * fa
    return case


def gen_scaled_rows(rng, index):
    """Each row (and its right-hand side) multiplied by its own 10**U(−150, 150)."""
    return _scale_rows(rng, _interior(rng, index), -150, 150)


def gen_extreme_scale(rng, index):
    """Rows scaled beyond 1e±150 (norms that overflow or underflow when squared); the first
    case is the issue's 1e200·θ₁ ≤ −1e200 (θ₁ ≤ −1) in the box ±10."""
    if index % 3 == 0:
        n = 2
        A, b, width = _empty_rows(n)
        return PolytopeCase(np.full(n, -10.0), np.full(n, 10.0), np.array([[1e200, 0.0]]),
                            np.array([-1e200]), np.zeros(1), A, b, width, np.zeros(0),
                            "nonempty", np.array([-5.0, 0.0]), target=np.zeros(2))
    low, high = (150, 300) if index % 3 == 1 else (-300, -150)
    return _scale_rows(rng, _interior(rng, index), low, high)


def gen_far_box(rng, index):
    """A box centred up to 1e10 from the origin, relative width down to 1e-6."""
    n = int(rng.integers(1, 4))
    centre = rng.choice([-1.0, 1.0], n) * 10 ** rng.uniform(0, 10, n)
    half = np.abs(centre) * 10 ** rng.uniform(-6, 0)
    return _interior(rng, index, centre=centre, half=half)


def gen_near_parallel(rng, index):
    """Exact duplicates, scaled duplicates and nearly parallel copies (perturbed by 1e-13 to
    1e-7 relative) of the rows."""
    case = _interior(rng, index)
    k = len(case.b)
    pick = rng.integers(0, k, int(rng.integers(1, 4)))
    factor = np.where(rng.random(len(pick)) < 0.5, 1.0, rng.uniform(0.1, 10.0, len(pick)))
    A = case.A[pick] * factor[:, None]
    A = A + 10 ** rng.uniform(-13, -7) * np.linalg.norm(A, axis=1, keepdims=True) \
        * rng.normal(size=A.shape) * (rng.random((len(pick), 1)) < 0.5)
    case.A = np.vstack([case.A, A])
    case.b = np.r_[case.b, case.b[pick] * factor]
    case.width = np.r_[case.width, case.width[pick] * factor]
    case.slab_t = np.r_[case.slab_t, rng.integers(0, 4, len(pick)).astype(float)]
    case.known = "unknown"  # a perturbed copy can move the boundary past the witness
    return case


def gen_empty(rng, index):
    """Empty by construction, with a gap of 1e-5 to 1 relative (far beyond the tolerance):
    rows gᵢᵀ(θ − q) ≤ −gap·‖gᵢ‖ with Σgᵢ = 0, or a hard row beyond the box."""
    n = int(rng.integers(1, 4))
    half = 10 ** rng.uniform(0, 3)
    lower, upper = np.full(n, -half), np.full(n, half)
    gap = 10 ** rng.uniform(-5, 0) * half
    q = rng.uniform(-0.5, 0.5, n) * half
    if index % 2 == 0:
        G = rng.normal(size=(int(rng.integers(1, 3)), n))
        G = np.vstack([G, -G.sum(axis=0)])
        h = G @ q - gap * np.linalg.norm(G, axis=1)
    else:
        G = np.eye(n)[:1] * -1.0
        h = np.array([-(upper[0] + gap)])
    A, b, width = _slabs_around(rng, q, int(rng.integers(0, 5)), 0.3 * half)
    return PolytopeCase(lower, upper, G, h, rng.integers(0, 3, len(h)).astype(float), A, b,
                        width, rng.integers(0, 3, len(b)).astype(float), "empty", None)


POLYTOPE_GENERATORS: dict[str, Callable] = {
    "interior": gen_interior, "zero_interior": gen_zero_interior, "thin": gen_thin,
    "scaled_rows": gen_scaled_rows, "extreme_scale": gen_extreme_scale,
    "far_box": gen_far_box, "near_parallel": gen_near_parallel, "empty": gen_empty,
}


def _ellipsoids(rng, n, centre, unit, k):
    rows = []
    for _ in range(k):
        Lm = rng.normal(size=(n, n))
        A = (Lm @ Lm.T + 0.1 * np.eye(n)) / unit[:, None] / unit[None, :]
        c = centre + rng.uniform(-0.3, 0.3, n) * unit
        # radius² large enough that `centre` lies inside with margin
        r2 = float((centre - c) @ A @ (centre - c)) + rng.uniform(0.3, 2.0)
        rows.append((A, A @ c, float(c @ A @ c) - r2, float(rng.integers(0, 3))))
    return rows


def _q_base(rng, index, holes=False):
    n = int(rng.integers(1, 4))
    unit = np.full(n, 10 ** rng.uniform(-3, 3))
    if rng.random() < 0.3:
        unit[0] *= 1e-4
    centre = rng.uniform(-1, 1, n) * unit
    rows = _ellipsoids(rng, n, centre, unit, int(rng.integers(1, 5)))
    known = "nonempty"
    if holes:
        for _ in range(int(rng.integers(1, 3))):
            A = np.diag(1 / unit**2)
            c = centre + rng.uniform(-1, 1, n) * unit
            r2 = rng.uniform(0.05, 0.5)
            rows.append((-A, -(A @ c), -(float(c @ A @ c) - r2), float(rng.integers(0, 3))))
        known = "unknown"
    G = np.zeros((0, n))
    return QuadraticCase(centre - 5 * unit, centre + 5 * unit, rows, G, np.zeros(0),
                         np.zeros(0), known, centre)


def gen_q_interior(rng, index):
    return _q_base(rng, index)


def gen_q_holes(rng, index):
    return _q_base(rng, index, holes=True)


def _q_scale(rng, case, low, high):
    factors = 10 ** rng.uniform(low, high, len(case.quad))
    case.quad = [(A * f, B * f, C * f, t) for (A, B, C, t), f in zip(case.quad, factors,
                                                                     strict=True)]
    return case


def gen_q_scaled(rng, index):
    """Each row multiplied by its own 10**U(−150, 150)."""
    return _q_scale(rng, _q_base(rng, index), -150, 150)


def gen_q_extreme(rng, index):
    """θᵀθ + 1 ≤ 0 scaled by 1e200 or 1e-170 (empty: the issue's case), or ellipsoids scaled
    beyond 1e±150."""
    if index % 2 == 0:
        n = int(rng.integers(1, 3))
        s = 1e200 if index % 4 == 0 else 1e-170
        return QuadraticCase(np.full(n, -1.0), np.full(n, 1.0),
                             [(s * np.eye(n), np.zeros(n), s, 0.0)], np.zeros((0, n)),
                             np.zeros(0), np.zeros(0), "empty", None)
    low, high = (150, 300) if index % 4 == 1 else (-300, -150)
    return _q_scale(rng, _q_base(rng, index), low, high)


def gen_q_far_box(rng, index):
    """A box far from the origin (up to 1e10), narrow (relative width down to 1e-6), with a
    ball inside; the first case is the issue's (box [1e4 − 1, 1e4 + 1], ball of radius 0.1
    centred at 1e4 + 0.5)."""
    if index % 3 == 0:
        lower, upper, m, r = np.array([1e4 - 1]), np.array([1e4 + 1]), np.array([1e4 + 0.5]), 0.1
    else:
        n = int(rng.integers(1, 4))
        c = rng.choice([-1.0, 1.0], n) * 10 ** rng.uniform(0, 10, n)
        half = np.abs(c) * 10 ** rng.uniform(-6, 0)
        lower, upper = c - half, c + half
        m = c + rng.uniform(-0.4, 0.4, n) * half
        r = float(np.min(half)) * rng.uniform(0.05, 0.5)
    n = lower.shape[0]
    rows = [(np.eye(n), m, float(m @ m) - r * r, 0.0)]
    # the point 9999.5 lies 0.9 outside the ball: projecting it must move it
    target = np.array([9999.5]) if index % 3 == 0 else None
    return QuadraticCase(lower, upper, rows, np.zeros((0, n)), np.zeros(0), np.zeros(0),
                         "nonempty", m, target)


def gen_q_zero_interior(rng, index):
    """One-point sets, exact in binary: the unit ball with θ₁ ≥ 1, or two unit balls touching
    at e₁ (scaled by a power of two)."""
    n = int(rng.integers(1, 4))
    s = 2.0 ** int(rng.integers(-20, 21))
    e1 = np.eye(n)[0]
    lower, upper = np.full(n, -2 * s), np.full(n, 3 * s)
    rows = [(np.eye(n), np.zeros(n), -s * s, 0.0)]
    G, h = np.zeros((0, n)), np.zeros(0)
    if index % 2 == 0:
        G, h = -e1[None, :], np.array([-s])
    else:
        rows.append((np.eye(n), 2 * s * e1, 3 * s * s, 1.0))
    return QuadraticCase(lower, upper, rows, G, h, np.ones(len(h)), "nonempty", s * e1)


def gen_q_empty(rng, index):
    """Two disjoint balls, or a ball outside the box (gap 1e-4 to 1 relative)."""
    n = int(rng.integers(1, 4))
    unit = 10 ** rng.uniform(-3, 3)
    lower, upper = np.full(n, -unit), np.full(n, unit)
    gap = 10 ** rng.uniform(-4, 0)
    r1, r2 = rng.uniform(0.1, 0.4, 2) * unit
    d = rng.normal(size=n)
    d /= np.linalg.norm(d)
    m1 = rng.uniform(-0.3, 0.3, n) * unit
    if index % 2 == 0:
        m2 = m1 + d * (r1 + r2) * (1 + gap)
        rows = [(np.eye(n), m1, float(m1 @ m1) - r1 * r1, 0.0),
                (np.eye(n), m2, float(m2 @ m2) - r2 * r2, 1.0)]
    else:
        m2 = np.full(n, unit * (1 + gap) + r2)
        rows = [(np.eye(n), m2, float(m2 @ m2) - r2 * r2, 0.0)]
    return QuadraticCase(lower, upper, rows, np.zeros((0, n)), np.zeros(0), np.zeros(0),
                         "empty", None)


QUADRATIC_GENERATORS: dict[str, Callable] = {
    "q_interior": gen_q_interior, "q_holes": gen_q_holes, "q_scaled": gen_q_scaled,
    "q_extreme": gen_q_extreme, "q_far_box": gen_q_far_box,
    "q_zero_interior": gen_q_zero_interior, "q_empty": gen_q_empty,
}


# ---------------------------------------------------------------------------- campaign
@dataclass
class Failure:
    generator: str
    rule: str
    backend: str
    seed: int
    index: int
    column: str
    detail: str

    def reproduce(self) -> str:
        return (f"python -m unfalsified_opt.testing.fuzz --seed {self.seed} --index "
                f"{self.index} --generator {self.generator}")


@dataclass
class Campaign:
    seed: int
    counts: dict = field(default_factory=dict)
    failures: list = field(default_factory=list)
    sets: int = 0
    elapsed: float = 0.0

    def tally(self, key, column, amount=1):
        row = self.counts.setdefault(key, dict.fromkeys(COLUMNS, 0))
        row[column] += amount

    def fail(self, key, column, index, detail):
        self.tally(key, column)
        self.failures.append(Failure(*key, self.seed, index, column, detail))

    def must_be_zero(self) -> dict:
        return {c: sum(row[c] for row in self.counts.values()) for c in MUST_BE_ZERO}

    def table(self) -> str:
        head = f"{'generator':16s} {'rule':17s} {'backend':9s} " + " ".join(
            f"{c:>9s}" for c in COLUMNS)
        lines = [head, "-" * len(head)]
        for (g, r, b), row in sorted(self.counts.items()):
            lines.append(f"{g:16s} {r:17s} {b:9s} " + " ".join(f"{row[c]:9d}" for c in COLUMNS))
        totals = {c: sum(row[c] for row in self.counts.values()) for c in COLUMNS}
        lines.append("-" * len(head))
        lines.append(f"{'total':44s}" + " ".join(f"{totals[c]:9d}" for c in COLUMNS))
        return "\n".join(lines)

    def to_json(self) -> dict:
        return {"seed": self.seed, "sets": self.sets, "elapsed_s": round(self.elapsed, 1),
                "tolerance": TOL, "must_be_zero": self.must_be_zero(),
                "cells": [{"generator": g, "rule": r, "backend": b, **row}
                          for (g, r, b), row in sorted(self.counts.items())],
                "failures": [vars(f) | {"reproduce": f.reproduce()} for f in self.failures]}


CHAOS = "chaos"


class ChaosBackend:
    """A seeded liar around a real backend (Clarabel), for the refine, fail and fallback paths:
    each solve returns, at random, the true answer, a perturbed x still called optimal, a
    solver error, a false "infeasible", or the true x with made-up multipliers. Whatever it
    says, a certified θ must satisfy the raw rows and "empty" must be proven: the engine may
    trust no backend answer unchecked."""

    name = CHAOS

    def __init__(self, seed: int):
        from ..solvers import get_backend

        self._inner = get_backend("clarabel")
        self.capabilities = frozenset(self._inner.capabilities - {"warm_start"})
        self._rng = np.random.default_rng(seed)

    def solve(self, problem, warm=None):
        import dataclasses

        from ..solution import Status

        raw = self._inner.solve(problem)
        mode = self._rng.choice(["true", "perturbed", "error", "infeasible", "duals"],
                                p=[0.5, 0.2, 0.1, 0.1, 0.1])
        if mode == "error":
            return dataclasses.replace(raw, status=Status.SOLVER_ERROR, x=None, duals=None,
                                       vertex=False)
        if mode == "infeasible":
            return dataclasses.replace(raw, status=Status.INFEASIBLE, x=None, vertex=False,
                                       duals=self._rng.uniform(0, 1, problem.n_rows))
        if raw.x is None:
            return raw
        if mode == "perturbed":
            x = raw.x + 10 ** self._rng.uniform(-9, 1) * (1 + np.abs(raw.x)) \
                * self._rng.normal(size=raw.x.shape)
            return dataclasses.replace(raw, status=Status.OPTIMAL, x=x, vertex=True)
        if mode == "duals":
            return dataclasses.replace(raw, duals=self._rng.uniform(0, 1, problem.n_rows))
        return raw


def polytope_backends() -> list:
    return [None, *available_solvers(), CHAOS]


def quadratic_backends() -> list:
    return [None, "newton"]


def quadratic_prune_backends() -> list:
    return [None] + [name for name in ("scs",) if importlib.util.find_spec(name) is not None]


def _name(backend) -> str:
    return "default" if backend is None else str(backend)


class _Context:
    """Per-case lazily computed oracle answers (shared by all rules and backends)."""

    def __init__(self, case, rng):
        self.case, self.rng = case, rng
        self._oracle = {}
        self._point = {}
        self._extremes = None

    def oracle(self, hard_only=False):
        if hard_only not in self._oracle:
            self._oracle[hard_only] = self.case.oracle(hard_only) \
                if isinstance(self.case, PolytopeCase) else self.case.oracle()
        return self._oracle[hard_only]

    def exact_point(self, hard_only=False):
        if hard_only not in self._point:
            raw = self.oracle(hard_only)
            hints = [self.case.witness]
            if isinstance(raw, RawPolytope):
                self._point[hard_only] = raw.exact_point(1.0, hints)
            else:
                self._point[hard_only] = raw.exact_point(np.random.default_rng(0), hints=hints)
        return self._point[hard_only]

    def extremes(self):
        if self._extremes is None:
            self._extremes = self.oracle().extreme_points()
        return self._extremes


def _probe_points(case, rng, k=48) -> np.ndarray:
    """Uniform points over the box enlarged by 10 %, and points on raw row boundaries
    (through the witness or the box centre) moved by ±1e-9 and ±1e-7 relative."""
    n = case.n
    span = case.upper - case.lower
    pts = [rng.uniform(case.lower - 0.1 * span, case.upper + 0.1 * span, size=(k, n))]
    base = case.witness if case.witness is not None else 0.5 * (case.lower + case.upper)
    pts += [np.asarray(q, float)[None, :] for q in (case.witness, case.target) if q is not None]
    if isinstance(case, PolytopeCase):
        G = np.vstack([case.G.reshape(-1, n), case.A, -case.A])
        h = np.r_[case.h, case.b + case.width, case.width - case.b]
        scale = np.max(np.abs(G), axis=1, initial=0.0) if G.size else np.zeros(0)
        keep = scale > 0
        G, h = G[keep] / scale[keep, None], h[keep] / scale[keep]
        for i in rng.integers(0, len(h), min(len(h), 8)) if len(h) else []:
            g = G[i]
            step = (h[i] - g @ base) / (g @ g)
            for eps in (-1e-7, -1e-9, 0.0, 1e-9, 1e-7):
                pts.append((base + g * step + eps * np.max(np.abs(span)) * g / np.linalg.norm(g))
                           [None, :])
    with np.errstate(all="ignore"):
        out = np.vstack(pts)
    return out[np.isfinite(out).all(axis=1)]


def _check_solution(camp, key, index, sol, oracle, ctx, level=1.0, hard_only=False):
    camp.tally(key, "answers")
    status = str(sol.status)
    if status == "infeasible":
        camp.tally(key, "empty")
        if ctx.exact_point(hard_only) is not None:
            camp.fail(key, "REFUTED", index, "answered infeasible; the oracle found an exact "
                      f"point {[float(v) for v in ctx.exact_point(hard_only)]}")
        return
    if status == "undecided":
        camp.tally(key, "undecided")
        return
    if getattr(sol, "certified", False):
        camp.tally(key, "certified")
        bad, why = (oracle.worst_excess(sol.theta, TOL, level) if isinstance(oracle, RawPolytope)
                    else oracle.worst_excess(sol.theta, TOL))
        if bad:
            camp.fail(key, "BAD_CERT", index, f"certified theta={np.asarray(sol.theta).tolist()}"
                      f" status={status} max_violation={sol.max_violation!r}: {why}")
        return
    camp.tally(key, "other")


def _start_points(case, rng):
    """(previous controller inside the box, projection target around it) for one case."""
    previous = rng.uniform(case.lower, case.upper)
    span = case.upper - case.lower
    target = rng.uniform(case.lower - 0.5 * span, case.upper + 0.5 * span) \
        if case.target is None else case.target
    return previous, target


def _run_polytope(camp, gname, index, case: PolytopeCase, rng):
    ctx = _Context(case, rng)
    previous, target = _start_points(case, rng)
    for name in polytope_backends():
        for k, rule in enumerate(POLYTOPE_RULES):
            key = (gname, rule, _name(name))
            backend = ChaosBackend(1000 * index + k) if name == CHAOS else name
            try:
                S = case.build()
            except InvalidInputError:
                camp.tally(key, "rejected")
                continue
            try:
                _polytope_rule(camp, key, index, case, ctx, S, rule, backend, previous, target,
                               rng)
            except SolverBackendError:
                camp.tally(key, "raised")
            except Exception as exc:  # every other exception is a finding, with its trace
                camp.fail(key, "EXC", index, _trace(exc))
    _file_checks(camp, gname, index, case, ctx, HalfspaceSet, rng)


def _polytope_rule(camp, key, index, case, ctx, S, rule, backend, previous, target, rng):
    raw = ctx.oracle()
    if rule in ("chebyshev", "chebyshev_no_tie", "deep_projection"):
        options = {"chebyshev": dict(tie_break=True), "chebyshev_no_tie": dict(tie_break=False),
                   "deep_projection": dict(tie_break=True, depth_fraction=0.5)}[rule]
        sol = S.chebyshev_center(backend, previous=previous, tol=TOL, **options)
        _check_solution(camp, key, index, sol, raw, ctx)
    elif rule == "projection":
        _check_solution(camp, key, index, S.project(target, backend, tol=TOL), raw, ctx)
    elif rule == "least_level":
        sol = S.least_level(backend, previous=previous, tol=TOL)
        level = sol.figure if np.isfinite(sol.figure) else 1.0
        _check_solution(camp, key, index, sol, raw, ctx, level=max(level, 0.0), hard_only=True)
    elif rule == "is_empty":
        _check_is_empty(camp, key, index, S, backend, ctx, case)
    elif rule == "bounding_box":
        camp.tally(key, "answers")
        box = S.bounding_box(backend, tol=TOL)
        if box.lower is None:
            if str(box.status) == "infeasible":
                camp.tally(key, "empty")
                if ctx.exact_point() is not None:
                    camp.fail(key, "REFUTED", index, "bounding_box infeasible; the oracle found "
                              "an exact point")
            else:
                camp.tally(key, "undecided" if str(box.status) == "undecided" else "other")
            return
        camp.tally(key, "certified")
        for j, sign, x in ctx.extremes():
            if x[j] < Fraction(float(box.lower[j])) or x[j] > Fraction(float(box.upper[j])):
                camp.fail(key, "WRONG", index, f"bounding box [{box.lower[j]!r}, "
                          f"{box.upper[j]!r}] misses the exact point with theta[{j}]="
                          f"{float(x[j])!r} ({'max' if sign > 0 else 'min'})")
                break
    else:
        _prune_then(camp, key, index, case, S, rule, backend, rng)


def _prune_then(camp, key, index, case, S, rule, backend, rng):
    """prune → forget_before(t) or prune → set_level(γ) against the same set never pruned:
    every membership answer must be the same (set_level may refuse with PruningError)."""
    reference = case.build()
    probes = _probe_points(case, rng)
    S.prune(backend, tol=TOL)
    if rule == "prune_forget":
        stamps = case.stamps()
        cutoff = float(rng.uniform(0.0, stamps.max() + 1.0)) if stamps.size else 1.0
        S.forget_before(cutoff)
        reference.forget_before(cutoff)
        what = f"prune then forget_before({cutoff:.3g})"
    else:
        level = float(rng.choice([0.5, 2.0]))
        what = f"prune then set_level({level})"
        try:
            S.set_level(level)
        except PruningError:
            what += " (refused)"
        else:
            reference.set_level(level)
    _compare_membership(camp, key, index, S, reference, probes, what)


def _compare_membership(camp, key, index, S, reference, probes, what):
    camp.tally(key, "answers")
    for p in probes:
        for tol in (0.0, TOL):
            if S.contains(p, tol) != reference.contains(p, tol):
                camp.fail(key, "WRONG", index, f"{what}: contains({p.tolist()}, tol={tol}) is "
                          f"{S.contains(p, tol)}, {reference.contains(p, tol)} without it")
                return


def _contains(camp, key, index, S, oracle, case, rng):
    """contains(θ, tol) against the oracle's exact verdict on the raw rows, where that verdict
    is clear of the documented rounding bound."""
    for p in _probe_points(case, rng):
        for tol in (0.0, TOL):
            camp.tally(key, "answers")
            verdict = oracle.membership(p, tol)
            answer = S.contains(p, tol)
            if (verdict == "out" and answer) or (verdict == "in" and not answer):
                camp.fail(key, "WRONG", index, f"contains({p.tolist()}, tol={tol}) is {answer}; "
                          f"the raw rows say {verdict}")
                return


def _save_load(camp, key, index, S, cls, case, rng):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "set.npz"
        S.save(path)
        loaded = cls.load(path)
    _compare_membership(camp, key, index, loaded, S, _probe_points(case, rng), "save then load")


def corruptions(path: Path) -> list[tuple[str, bytes]]:
    """(name, file bytes) of corrupted copies of a saved set: truncations; NaN, a wrong
    length or fractional values in each stored array; every header field set to "abc", and
    ``n_prior`` beyond the row count."""
    raw = path.read_bytes()
    out = [(f"truncated to {k}/8", raw[: len(raw) * k // 8]) for k in (1, 4, 7)]
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    header = json.loads(str(arrays["header"]))

    def pack(**changes):
        buf = io.BytesIO()
        np.savez(buf, **(arrays | changes))
        return buf.getvalue()

    for k, arr in arrays.items():
        if k == "header" or arr.size == 0:
            continue
        if arr.dtype.kind == "f" and k != "t":  # t is NaN for unstamped rows by design
            bad = arr.copy()
            bad.flat[0] = np.nan
            out.append((f"NaN in {k}", pack(**{k: bad})))
        if arr.ndim >= 1 and arr.shape[0] > 1:
            out.append((f"{k} of length 1", pack(**{k: arr[:1]})))
        if arr.dtype.kind in "iu":
            out.append((f"fractional {k}", pack(**{k: arr.astype(float) + 0.5})))
        if k == "kind":
            out.append(("kind out of range", pack(kind=np.full_like(arr, 9))))
    for field_name in header:
        out.append((f"header {field_name}='abc'",
                    pack(header=np.array(json.dumps(header | {field_name: "abc"})))))
    rows = next(arrays[k].shape[0] for k in ("G", "Q") if k in arrays)
    out.append(("n_prior beyond the rows",
                pack(header=np.array(json.dumps(header | {"n_prior": rows + 5})))))
    return out


def _corrupt_load(camp, key, index, S, cls):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "set.npz"
        S.save(path)
        for name, content in corruptions(path):
            bad = Path(tmp) / "bad.npz"
            bad.write_bytes(content)
            camp.tally(key, "answers")
            try:
                cls.load(bad)
            except InvalidInputError:
                camp.tally(key, "rejected")
                continue
            except Exception as exc:
                camp.fail(key, "EXC", index, f"load of a file with {name}: {_trace(exc)}")
                continue
            camp.fail(key, "WRONG", index, f"load accepted a file with {name}")


def _run_quadratic(camp, gname, index, case: QuadraticCase, rng):
    ctx = _Context(case, rng)
    previous, target = _start_points(case, rng)
    raw = ctx.oracle()
    jobs = [(rule, b) for b in quadratic_backends() for rule in QUADRATIC_RULES]
    jobs += [(rule, b) for b in quadratic_prune_backends() for rule in QUADRATIC_PRUNE]
    for rule, backend in jobs:
        key = (gname, rule, _name(backend))
        try:
            S = case.build()
        except InvalidInputError:
            camp.tally(key, "rejected")
            continue
        try:
            if rule == "deepest_point":
                sol = S.deepest_point(backend, previous=previous, tol=TOL)
                _check_solution(camp, key, index, sol, raw, ctx)
            elif rule == "project":
                _check_solution(camp, key, index, S.project(target, backend, tol=TOL), raw, ctx)
            elif rule == "is_empty":
                _check_is_empty(camp, key, index, S, backend, ctx, case)
            else:
                reference = case.build()
                probes = _probe_points(case, rng)
                S.prune(backend, tol=TOL)
                stamps = case.stamps()
                cutoff = float(rng.uniform(0.0, stamps.max() + 1.0)) if stamps.size else 1.0
                S.forget_before(cutoff)
                reference.forget_before(cutoff)
                _compare_membership(camp, key, index, S, reference, probes,
                                    f"prune then forget_before({cutoff:.3g})")
        except SolverBackendError:
            camp.tally(key, "raised")
        except Exception as exc:
            camp.fail(key, "EXC", index, _trace(exc))
    _file_checks(camp, gname, index, case, ctx, QuadraticSet, rng)



def _check_is_empty(camp, key, index, S, backend, ctx, case):
    """is_empty: True must not be refuted by an exact point; False must not be the answer on a
    set empty by construction (its gap is far beyond the tolerance); undecided raises."""
    camp.tally(key, "answers")
    try:
        empty = S.is_empty(backend, tol=TOL)
    except SolverBackendError:
        camp.tally(key, "undecided")
        return
    if empty:
        camp.tally(key, "empty")
        if ctx.exact_point() is not None:
            camp.fail(key, "REFUTED", index, "is_empty() True; the oracle found an exact point")
    else:
        camp.tally(key, "other")
        if case.known == "empty":
            camp.fail(key, "WRONG", index, "is_empty() False on a set empty by construction")


def _file_checks(camp, gname, index, case, ctx, set_class, rng):
    """contains against the oracle, save → load, and corrupted files, for either set class."""
    for rule in FILE_CHECKS:
        key = (gname, rule, NO_BACKEND)
        try:
            S = case.build()
        except InvalidInputError:
            camp.tally(key, "rejected")
            continue
        try:
            if rule == "contains":
                _contains(camp, key, index, S, ctx.oracle(), case, rng)
            elif rule == "save_load":
                _save_load(camp, key, index, S, set_class, case, rng)
            else:
                _corrupt_load(camp, key, index, S, set_class)
        except Exception as exc:  # every other exception is a finding, with its trace
            camp.fail(key, "EXC", index, _trace(exc))

def _trace(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" at {frames[-1].filename}:{frames[-1].lineno}" if frames else ""
    return f"{type(exc).__name__}: {exc}{where}"


GENERATORS = {**{k: ("polytope", f) for k, f in POLYTOPE_GENERATORS.items()},
              **{k: ("quadratic", f) for k, f in QUADRATIC_GENERATORS.items()}}


def case_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of set ``index`` of a campaign with ``seed`` (reproducible alone)."""
    return np.random.default_rng(np.random.SeedSequence([seed, index]))


def run_one(camp: Campaign, gname: str, index: int) -> None:
    family, make = GENERATORS[gname]
    rng = case_rng(camp.seed, index)
    case = make(rng, index // len(GENERATORS))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # overflow warnings are expected from extreme rows
        if family == "polytope":
            _run_polytope(camp, gname, index, case, rng)
        else:
            _run_quadratic(camp, gname, index, case, rng)
    camp.sets += 1


def run_campaign(sets: int, seed: int, budget: float = float("inf"), generators=None,
                 index: int | None = None, progress=None) -> Campaign:
    """Set k goes to generator k mod (number of generators), so any prefix of the campaign
    covers every generator; stops after ``sets`` sets or ``budget`` seconds."""
    names = list(GENERATORS)
    chosen = names if generators is None else list(generators)
    camp = Campaign(seed)
    started = time.perf_counter()
    indices = [index] if index is not None else range(sets * len(names))
    for k in indices:
        gname = names[k % len(names)]
        if gname not in chosen:
            continue
        if camp.sets >= sets or time.perf_counter() - started > budget:
            break
        run_one(camp, gname, k)
        if progress is not None:
            progress(camp)
    camp.elapsed = time.perf_counter() - started
    return camp


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m unfalsified_opt.testing.fuzz",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--sets", type=int, default=200, help="random sets in total")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--budget", type=float, default=float("inf"),
                        help="stop after this many seconds (checked between sets)")
    parser.add_argument("--quick", action="store_true",
                        help="at most 60 s and one set per generator unless --sets says less")
    parser.add_argument("--generator", action="append", choices=sorted(GENERATORS),
                        help="only this generator (repeatable)")
    parser.add_argument("--index", type=int, help="reproduce one set of the campaign")
    parser.add_argument("--json", type=Path, help="also write the table and failures here")
    args = parser.parse_args(argv)
    sets, budget = args.sets, args.budget
    if args.quick:
        sets, budget = min(sets, len(GENERATORS)), min(budget, 60.0)
    camp = run_campaign(sets, args.seed, budget, args.generator, args.index)
    print(camp.table())
    print(f"\n{camp.sets} sets, seed {args.seed}, {camp.elapsed:.1f} s; must be 0: "
          + ", ".join(f"{k}={v}" for k, v in camp.must_be_zero().items()))
    for f in camp.failures[:50]:
        print(f"FAIL {f.column} {f.generator}/{f.rule}/{f.backend} index {f.index}: "
              f"{f.detail}\n  reproduce: {f.reproduce()}")
    if len(camp.failures) > 50:
        print(f"... {len(camp.failures) - 50} more failures (see --json)")
    if args.json is not None:
        args.json.write_text(json.dumps(camp.to_json(), indent=1))
    return 1 if any(camp.must_be_zero().values()) else 0


if __name__ == "__main__":
    sys.exit(main())
