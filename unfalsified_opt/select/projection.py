"""Projection of a point onto a HalfspaceSet (QP; the minimal-change, bumpless selection).

The QP projects onto the set shrunk by a margin, so that its answer certifies despite solver
round-off. The margin is adaptive: per row at least twice the set's rounding bound at the box's
largest |θ| (far from the origin the rounding, not the solver, is the limit), and never more
than the set is thick: when the shrunk problem has no solution, emptiness is decided by a proof
on the unshrunk rows (``emptiness.prove_empty``), and a set that is not proven empty is
projected onto again with the margin cut to half the depth of the phase-I point (zero for a set
with empty interior). The point returned is certified by ``S.certify`` on that point.
"""

from __future__ import annotations

import time

import numpy as np

from .._validate import theta_vector, tolerance
from ..solution import DEFAULT_TOL, Solution, Status
from . import _working_set as ws
from ._common import box_rows, qp_backend, resolve_backend, scale_of
from .emptiness import prove_empty

DEFAULT_MARGIN = 1e-7
"""Least distance (θ units) by which the rows and the box are shrunk for the QP."""

_EPS = float(np.finfo(float).eps)


def project(S, theta, *, solver=None, margin=DEFAULT_MARGIN, tol=DEFAULT_TOL) -> Solution:
    started = time.perf_counter()
    point = theta_vector(theta, S.n)
    margin = tolerance(margin, "margin")
    tol = tolerance(tol)
    here = S.certify(point, tol)
    if here.certified:
        return Solution(Status.OPTIMAL, point, 0.0, "distance", "none", certified=True,
                        max_violation=here.max_violation,
                        total_time=time.perf_counter() - started)
    backend = resolve_backend(solver)
    lower, upper = S.lower, S.upper
    reach = np.maximum(np.abs(lower), np.abs(upper))
    cap = 0.25 * float(np.min(upper - lower))
    row_margin = np.minimum(np.maximum(margin, 2.0 * S.rounding_bound(reach)), cap)
    box_margin = min(max(margin, 4.0 * _EPS * float(np.max(reach))), cap)
    outcomes = []
    out, theta_out = _shrunk_projection(S, point, qp_backend(backend), row_margin, box_margin,
                                        here.slack, tol)
    outcomes.append(out)
    if theta_out is None:
        proof = prove_empty(S, backend, tol=tol)
        if proof.outcome is not None:
            outcomes.append(proof.outcome)
        if proof.empty:
            return _failure(Status.INFEASIBLE, -proof.bound, outcomes, out.working_set, started,
                            "the set is empty: every point violates a row or the box by at "
                            f"least {proof.bound:.3g} (LP-dual proof)")
        if not proof.depth >= -tol * S.length_scale:
            return _failure(Status.UNDECIDED, float("nan"), outcomes, out.working_set, started,
                            f"{ws.answered_by(out)} returned {out.status} and emptiness could "
                            "not be proven either: emptiness is undecided")
        half_depth = 0.5 * max(proof.depth, 0.0)  # thinner than the margin: shrink less
        out, theta_out = _shrunk_projection(S, point, qp_backend(backend),
                                            np.minimum(row_margin, half_depth),
                                            min(box_margin, half_depth), here.slack, tol)
        outcomes.append(out)
        if theta_out is None:
            return _failure(ws.unproven(out.status), float("nan"), outcomes, out.working_set,
                            started,
                            f"{ws.answered_by(out)} returned {out.status} on a set that is not "
                            "empty (its phase-I point has depth "
                            f"{proof.depth:.3g})")
    certificate = S.certify(theta_out, tol)
    optimal = certificate.certified and out.status == Status.OPTIMAL
    status = Status.OPTIMAL if optimal else Status.OPTIMAL_INACCURATE
    return Solution(status, theta_out, float(np.linalg.norm(theta_out - point)), "distance",
                    certified=certificate.certified, max_violation=certificate.max_violation,
                    working_set=ws.trim(out.working_set, certificate.slack),
                    total_time=time.perf_counter() - started, **ws.timing(*outcomes))


def _shrunk_projection(S, point, backend, row_margin, box_margin, slack0, tol):
    """The working-set QP onto the set shrunk by the margins: (outcome, θ or None)."""
    rows = S._arrays()
    lower, upper = S.lower, S.upper
    start_ws = ws.initial_working_set(slack0)
    # The box violation counts as a slack: with a zero-width box it is the only scale there is.
    sigma = max(scale_of(slack0[start_ws], upper - lower), S.box_violation(point))
    box_A, box_b = box_rows(point, lower + box_margin, upper - box_margin, sigma)
    shrink = rows.kappa * row_margin

    def violation(u):
        return shrink - (rows.h - rows.G @ (point + sigma * u))

    out = ws.solve(backend, q=np.zeros(S.n), P=np.eye(S.n), fixed_A=box_A, fixed_b=box_b,
                   rows_A=lambda idx: rows.G[idx],
                   rows_b=lambda idx: (slack0[idx] - shrink[idx]) / sigma,
                   violation=violation, working_set=start_ws, tol=tol * S.length_scale,
                   rhs_scale=1.0 / sigma)
    return out, (None if out.x is None else point + sigma * out.x)



def _failure(status, figure, outcomes, working_set, started, message) -> Solution:
    return Solution(status, None, figure, "distance", working_set=working_set,
                    total_time=time.perf_counter() - started, message=message,
                    **ws.timing(*outcomes))
