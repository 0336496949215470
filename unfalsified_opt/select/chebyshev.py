"""Certified Chebyshev centre of a HalfspaceSet (SPEC §2.3, corrected eq. 3.120–3.123).

Stage 1 (LP): max δ s.t. ĝᵢᵀθ + κᵢδ ≤ ĥᵢ for the stored rows and the box, δ free (always
feasible). Stage 2 (QP, tie-break): min ‖θ − θ_prev‖² s.t. every row keeps slack
β·δ*: among the points at least β as deep as the centre, the one closest to the controller in the
loop. With β = 1 − 10⁻³ (the default) this breaks ties between equally good centres so the
controller does not jump; a smaller β gives a "deep projection" between the Chebyshev centre
(β → 1) and the plain projection (β → 0). Both stages run by constraint generation
in shifted, scaled coordinates θ = θ_c + σu (θ_c the previous point, σ the size of the slacks
there), which keeps the small problems well conditioned.

The point returned is certified by ``S.certify`` on that very point (the tie-broken one, or the
stage-1 centre if the tie-broken one does not certify), and the radius is recomputed from that
check's slacks. "infeasible" is returned only with a proof (``emptiness.prove_empty``; the figure
is then −bound, a negative upper bound on the signed radius). A backend's "infeasible", or
δ* < −tol, without a proof is a claim: the next backend of a fallback chain is asked (then
HiGHS), and if none gives a certified point or a proof the answer is ``undecided``.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import numpy as np

from .._validate import theta_vector, tolerance
from ..errors import InvalidInputError
from ..solution import DEFAULT_TOL, Certificate, Solution, Status
from . import _working_set as ws
from ._common import (
    box_rows,
    fraction,
    lp_backend,
    qp_backend,
    resolve_backend,
    retry_backends,
    row_hint,
    scale_of,
)
from .emptiness import EmptinessProof, prove_empty

TIE_BREAK_DEPTH = 1.0 - 1e-3
"""β: the tie-broken centre keeps at least this fraction of the maximal radius."""


def chebyshev_center(S, *, solver=None, previous=None, working_set=None, tie_break=True,
                     depth_fraction=TIE_BREAK_DEPTH, strategy="working_set",
                     tol=DEFAULT_TOL) -> Solution:
    started = time.perf_counter()
    if not isinstance(strategy, str) or strategy not in ("working_set", "full"):
        raise InvalidInputError(f"unknown strategy {strategy!r}; use 'working_set' or 'full'")
    if not isinstance(tie_break, bool | np.bool_):
        raise InvalidInputError(f"tie_break must be True or False, got {tie_break!r}")
    depth_fraction = fraction(depth_fraction, "depth_fraction")
    tol = tolerance(tol)
    hint = row_hint(working_set)
    centre = None if previous is None else theta_vector(previous, S.n)
    backend = S._default_backend() if solver is None else resolve_backend(solver)
    outcomes: list[ws.Outcome] = []
    failure = None
    claims = []
    candidates = [backend]
    while candidates:
        attempt = _attempt(S, candidates.pop(0), centre, hint, tie_break, depth_fraction,
                           strategy, tol)
        outcomes.extend(attempt.outcomes)
        if attempt.certificate is not None or attempt.proof is not None:
            return _finish(S, attempt, outcomes, started)
        if attempt.claimed_empty:
            claims.append(ws.answered_by(*attempt.outcomes))
        if failure is None:  # the retries are built only when needed (they import backends)
            failure = attempt
            candidates = retry_backends(backend)
    if claims:
        return _result(Status.UNDECIDED, None, float("nan"), outcomes, failure.working_set,
                       started, message=f"{', '.join(claims)} claimed the set empty but no "
                       "emptiness proof was found, nor a certified point: emptiness is undecided")
    if failure.theta is not None:
        return _result(Status.OPTIMAL_INACCURATE, failure.theta, failure.radius, outcomes,
                       failure.working_set, started, max_violation=failure.max_violation,
                       message=f"{ws.answered_by(*outcomes)}: the point does not certify")
    return _result(failure.status, None, float("nan"), outcomes, failure.working_set, started,
                   message=f"{ws.answered_by(*outcomes)} returned {failure.status}")


@dataclass
class _Attempt:
    """One backend's try: a certified point, a proof of emptiness, or neither."""

    outcomes: list
    status: Status
    working_set: np.ndarray
    theta: np.ndarray | None = None
    certificate: Certificate | None = None
    radius: float = float("nan")
    max_violation: float = float("nan")
    proof: EmptinessProof | None = None
    claimed_empty: bool = False


class _Evaluations:
    """The all-row products of one attempt, kept so that the point a stage returns is
    certified with the slack its last check computed (``S._certified``) instead of a second
    pass over every row. Only arrays that nothing else writes to are kept."""

    def __init__(self, S, rows, centre, sigma):
        self.S, self.rows, self.centre, self.sigma = S, rows, centre, sigma
        self.directional = bool(rows.kappa.size == 0 or rows.kappa.min() > 0)
        self.last: dict[int, tuple] = {}  # stage -> (x, θ, slack or Gθ − ĥ)
        self.least_slack = None  # (slack, its minimum) of the last stage-2 check

    def _evaluate(self, stage: int, x):
        """Ĝθ − ĥ (stage 1) or ĥ − Ĝθ (stage 2) at θ = c + σx[:n], kept for ``point``; the
        kept array when x is the point last evaluated."""
        kept = self.last.get(stage)
        if kept is not None and kept[0] is x:
            return kept[2]
        rows, n = self.rows, self.centre.shape[0]
        theta = self.centre + self.sigma * x[:n]
        values = rows.G @ theta
        if stage == 1:
            values -= rows.h
        else:
            np.subtract(rows.h, values, out=values)  # ĥ − Ĝθ, the same floats as h - G @ θ
        self.last[stage] = (x, theta, values)
        return values

    def stage1(self, x):
        """kappa·δ − (ĥ − Ĝθ), θ = c + σx[:n], δ = σx[n]: Ĝθ − ĥ + κδ, the same floats."""
        excess = self._evaluate(1, x)
        delta = self.sigma * x[self.centre.shape[0]]
        return excess + (delta if self.directional else self.rows.kappa * delta)

    def worst1(self, x):
        """``stage1(x).max()`` without forming the array when every row is directional:
        rounding is monotone, so the largest fl(eᵢ + δ) is fl(max eᵢ + δ) (NaN included)."""
        if not self.directional:
            return self.stage1(x).max()
        excess = self._evaluate(1, x)
        if not excess.size:
            return -np.inf
        return excess.max() + self.sigma * x[self.centre.shape[0]]

    def stage2(self, u, delta2):
        """kappa·δ₂ − (ĥ − Ĝθ), θ = c + σu."""
        slack = self._evaluate(2, u)
        return (delta2 if self.directional else self.rows.kappa * delta2) - slack

    def worst2(self, u, delta2):
        """``stage2(u, δ₂).max()``; for directional rows fl(δ₂ − min sᵢ) (rounding is
        monotone), and the minimum is kept for the radius at that point."""
        if not self.directional:
            return self.stage2(u, delta2).max()
        slack = self._evaluate(2, u)
        if not slack.size:
            return -np.inf
        least = slack.min()
        self.least_slack = (slack, least)
        return delta2 - least

    def least(self, slack):
        """The kept minimum of ``slack`` if the last stage-2 check computed it, else None."""
        kept = self.least_slack
        return kept[1] if kept is not None and kept[0] is slack else None

    def point(self, stage: int, x):
        """(θ, slack at θ) for the stage's answer x: the kept slack when x is the point its
        last check evaluated (the working-set loop returns only such points), else None."""
        kept = self.last.get(stage)
        if kept is None or kept[0] is not x:
            n = self.centre.shape[0]
            return self.centre + self.sigma * x[:n], None
        _, theta, values = kept
        return theta, (-values if stage == 1 else values)  # ĥ − Ĝθ = −(Ĝθ − ĥ) exactly

    def certificate(self, theta, slack, tol):
        if slack is None:
            return self.S.certify(theta, tol)
        return self.S._certified(theta, slack, tol)


def _attempt(S, backend, previous, hint, tie_break, depth_fraction, strategy, tol) -> _Attempt:
    rows = S._arrays()
    n, m = S.n, rows.G.shape[0]
    lower, upper = S._lower, S._upper  # read only
    tol_abs = tol * S.length_scale
    centre = 0.5 * (lower + upper) if previous is None else previous
    slack_c = rows.G @ centre
    np.subtract(rows.h, slack_c, out=slack_c)  # ĥ − Ĝc, into the product's own array
    start_ws = np.arange(m) if strategy == "full" else ws.initial_working_set(slack_c, hint)
    sigma = scale_of(slack_c[start_ws], width=S._width)
    box_A, box_b = box_rows(centre, lower, upper, sigma)
    evaluations = _Evaluations(S, rows, centre, sigma)

    q1 = np.zeros(n + 1)
    q1[n] = -1.0
    out1 = ws.solve(
        lp_backend(backend), q=q1, P=None,
        fixed_A=_depth_box_matrix(n), fixed_b=box_b,
        rows_A=lambda idx: np.concatenate((rows.G[idx], rows.kappa[idx, None]), axis=1),
        rows_b=lambda idx: slack_c[idx] / sigma,
        violation=evaluations.stage1, worst=evaluations.worst1, working_set=start_ws,
        tol=tol_abs, rhs_scale=1.0 / sigma,
    )
    outcomes = [out1]
    # (stage, its answer, status, working set), most preferred first; a point and its slack
    # are formed only when it is certified (the centre's slack, a negated all-row array, is
    # not needed when the tie-broken point certifies)
    points = []
    delta_star = float("nan") if out1.x is None else float(sigma * out1.x[n])
    if out1.x is not None and tie_break and delta_star > tol_abs:
        qp = qp_backend(backend)
        delta2 = depth_fraction * delta_star
        box2_A, box2_b = box_rows(centre, lower + delta2, upper - delta2, sigma)
        out2 = ws.solve(
            qp, q=np.zeros(n), P=np.eye(n), fixed_A=box2_A, fixed_b=box2_b,
            rows_A=lambda idx: rows.G[idx],
            rows_b=((lambda idx: (slack_c[idx] - delta2) / sigma) if evaluations.directional
                    else (lambda idx: (slack_c[idx] - rows.kappa[idx] * delta2) / sigma)),
            violation=lambda u: evaluations.stage2(u, delta2),
            worst=lambda u: evaluations.worst2(u, delta2), working_set=out1.working_set,
            tol=tol_abs, rhs_scale=1.0 / sigma,
        )
        outcomes.append(out2)
        if out2.x is not None and out2.status.has_solution:
            worse = out2.status != Status.OPTIMAL or out1.status != Status.OPTIMAL
            points.append((2, out2.x, Status.OPTIMAL_INACCURATE if worse else Status.OPTIMAL,
                           out2.working_set))
    if out1.x is not None:
        points.append((1, out1.x, Status.OPTIMAL if out1.status == Status.OPTIMAL
                       else Status.OPTIMAL_INACCURATE, out1.working_set))
    first = None
    for stage, x, status, final_ws in points:
        theta, slack = evaluations.point(stage, x)
        certificate = evaluations.certificate(theta, slack, tol)
        radius = radius_at(theta, certificate.slack, rows.kappa, lower, upper,
                           directional=evaluations.directional,
                           least=evaluations.least(certificate.slack))
        attempt = _Attempt(outcomes, status, final_ws, theta, None, radius,
                           certificate.max_violation)
        if certificate.certified:
            attempt.certificate = certificate
            return attempt
        first = first or attempt
    claimed = out1.status == Status.INFEASIBLE or delta_star < -tol_abs
    proof = prove_empty(S, backend, tol=tol)
    if proof.outcome is not None:
        outcomes.append(proof.outcome)
    if proof.empty:
        return _Attempt(outcomes, Status.INFEASIBLE, out1.working_set, proof=proof)
    if first is not None and not claimed:
        return first
    return _Attempt(outcomes, out1.status, out1.working_set, claimed_empty=claimed)


@functools.lru_cache(maxsize=32)
def _depth_box_matrix(n: int) -> np.ndarray:
    """[I, 1; −I, 1]: the box rows of stage 1 (θ ± δ inside the box), built once per n."""
    A = np.concatenate((np.vstack([np.eye(n), -np.eye(n)]), np.ones((2 * n, 1))), axis=1)
    A.flags.writeable = False
    return A


def radius_at(theta, slack, kappa, lower, upper, *, directional: bool = False,
              least=None) -> float:
    """The signed radius at θ: the least distance to a box side or a directional row's boundary
    (np.min propagates NaN, where Python's min would skip it). ``directional`` says that every
    row is (κ > 0), which spares the mask; ``least`` is ``slack.min()`` if already known."""
    box = float(np.minimum(theta - lower, upper - theta).min())
    if directional:
        if least is None:
            least = slack.min() if slack.size else np.inf
        rows = float(least)
    else:
        rows = float(np.min(slack, where=kappa > 0, initial=np.inf))
    return box if box != box or box < rows else rows


def _finish(S, attempt: _Attempt, outcomes, started) -> Solution:
    if attempt.proof is not None:
        bound = attempt.proof.bound
        return _result(Status.INFEASIBLE, None, -bound, outcomes, attempt.working_set, started,
                       message="the set is empty: every point violates a row or the box by at "
                       f"least {bound:.3g} (LP-dual proof)")
    certificate = attempt.certificate
    return _result(attempt.status, attempt.theta, attempt.radius, outcomes,
                   ws.trim(attempt.working_set, certificate.slack), started, certified=True,
                   max_violation=certificate.max_violation)


def _result(status, theta, figure, outcomes, working_set, started, *, certified=False,
            max_violation=float("nan"), message="") -> Solution:
    return Solution(
        status=status, theta=theta, figure=float(figure), figure_name="radius",
        certified=certified, max_violation=max_violation, working_set=working_set,
        total_time=time.perf_counter() - started, message=message, **ws.timing(*outcomes),
    )
