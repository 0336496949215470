"""Outer bounding box of a HalfspaceSet: 2n LPs, each a relaxation bound padded for round-off."""

from __future__ import annotations

import time

import numpy as np

from ..sets.halfspace import BoundingBox
from ..solution import Status
from . import _working_set as ws
from ._common import box_rows, resolve_backend, scale_of

PAD = 1e-7
"""Relative padding that turns each LP value into a safe outer bound."""


def bounding_box(S, *, solver=None, tol=1e-8, enlarge=0.0) -> BoundingBox:
    started = time.perf_counter()
    backend = resolve_backend(solver)
    rows = S._arrays()
    n = S.n
    lower, upper = S.lower - enlarge, S.upper + enlarge
    rhs = rows.h + enlarge * rows.kappa
    centre = 0.5 * (lower + upper)
    slack_c = rhs - rows.G @ centre
    start_ws = ws.initial_working_set(slack_c)
    sigma = scale_of(slack_c[start_ws], upper - lower)
    box_A, box_b = box_rows(centre, lower, upper, sigma)
    result_lo, result_hi = np.empty(n), np.empty(n)
    n_solves = 0
    for j in range(n):
        for sign, target in ((1.0, result_lo), (-1.0, result_hi)):
            q = np.zeros(n)
            q[j] = sign

            def violation(u):
                return rows.G @ (centre + sigma * u) - rhs

            out = ws.solve(backend, q=q, P=None, fixed_A=box_A, fixed_b=box_b,
                           rows_A=lambda idx: rows.G[idx],
                           rows_b=lambda idx: slack_c[idx] / sigma,
                           violation=violation, working_set=start_ws, tol=tol)
            n_solves += out.n_solves
            if out.status == Status.INFEASIBLE:
                return BoundingBox("infeasible", None, None, time.perf_counter() - started,
                                   n_solves)
            if out.x is None:
                return BoundingBox(str(out.status), None, None, time.perf_counter() - started,
                                   n_solves)
            # The relaxation's objective bounds the full problem's; pad it outward.
            value = centre[j] + sigma * out.x[j]
            target[j] = value - sign * PAD * (1.0 + abs(value)) - sign * tol
    return BoundingBox("optimal", np.maximum(result_lo, lower), np.minimum(result_hi, upper),
                       time.perf_counter() - started, n_solves)
