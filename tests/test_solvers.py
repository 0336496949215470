"""Solver registry, the default fallback chain, and how backend failures surface."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from unfalsified_opt import HalfspaceSet, SolverBackendError, Status, UnknownSolverError
from unfalsified_opt.solvers import ConvexProblem, available_solvers, get_backend
from unfalsified_opt.solvers.fallback import FallbackChain


class BrokenBackend:
    """Returns a solver error for everything (as DAQP does when it cycles)."""

    name = "broken"
    capabilities = frozenset({"lp", "qp"})

    def solve(self, problem):
        raw = get_backend("clarabel").solve(problem)
        return dataclasses.replace(raw, status=Status.SOLVER_ERROR, x=None)


class CrashingBackend:
    name = "crashing"
    capabilities = frozenset({"lp", "qp"})

    def solve(self, problem):
        raise SolverBackendError("crashing failed on purpose; try solver='clarabel'")


def slab_set():
    S = HalfspaceSet.box([0.0, 0.0], [10.0, 10.0])
    S.add_slabs([[1.0, 0.0], [0.0, 1.0]], [5.0, 5.0], [1.0, 1.0])
    return S


def test_registry_lists_installed_backends_and_rejects_unknown_names():
    names = available_solvers()
    assert {"daqp", "clarabel", "highs", "cvxpy"} <= set(names)
    with pytest.raises(UnknownSolverError, match="available: daqp, clarabel"):
        get_backend("mosek-ish")


def test_default_is_a_chain_from_daqp_to_clarabel():
    chain = get_backend(None)
    assert chain.name == "daqp→clarabel"
    sol = slab_set().chebyshev_center()
    assert sol.ok and sol.solver == "daqp"


def test_chain_passes_an_undecided_problem_to_the_next_backend():
    chain = FallbackChain([BrokenBackend(), get_backend("clarabel")])
    sol = slab_set().chebyshev_center(chain, previous=[5.0, 5.0])
    assert sol.ok and sol.solver == "clarabel"
    assert sol.figure == pytest.approx(1.0, rel=2e-3)


def test_chain_stops_at_a_proof_of_infeasibility():
    calls = []

    class Counting:
        name = "counting"
        capabilities = frozenset({"lp"})

        def solve(self, problem):
            calls.append(problem.kind)
            return get_backend("clarabel").solve(problem)

    chain = FallbackChain([get_backend("daqp"), Counting()])
    infeasible = ConvexProblem(q=np.zeros(1), A=np.array([[1.0], [-1.0]]),
                               b=np.array([-1.0, -1.0]))
    assert chain.solve(infeasible).status == Status.INFEASIBLE
    assert calls == []


def test_a_lone_failing_backend_gives_an_uncertified_status_not_a_point():
    sol = slab_set().chebyshev_center(BrokenBackend())
    assert not sol.ok and sol.theta is None and sol.status == Status.SOLVER_ERROR
    assert "broken returned solver_error" in sol.message


def test_a_crashing_backend_raises_an_error_naming_another():
    with pytest.raises(SolverBackendError, match="try solver='clarabel'"):
        slab_set().chebyshev_center(CrashingBackend())


def test_lp_only_backend_hands_the_tie_break_qp_to_clarabel():
    sol = slab_set().chebyshev_center("highs", previous=[5.0, 5.0])
    assert sol.ok and sol.solver == "highs+clarabel"


def test_registry_has_osqp_with_a_recorded_fallback_and_routes_cvxpy():
    assert "osqp" in available_solvers()
    chain = get_backend("osqp")
    assert chain.name == "osqp→clarabel" and "warm_start" in chain.capabilities
    assert get_backend("cvxpy:CLARABEL").name == "cvxpy"
    with pytest.raises(UnknownSolverError, match="cvxpy has no solver 'NOPE'"):
        get_backend("cvxpy:nope")


def test_qp_only_backend_hands_the_lp_stage_to_the_default_chain():
    from unfalsified_opt.solvers.osqp_ import OsqpBackend

    sol = slab_set().chebyshev_center(OsqpBackend(), previous=[5.0, 5.0])
    assert sol.ok and sol.solver.startswith("daqp")


def test_working_set_rounds_warm_start_highs_and_agree_with_cold():
    from unfalsified_opt.solvers.highs_ import HighsBackend
    from unfalsified_opt.testing.streams import slab_set as stream_set

    S, *_ , theta_true = stream_set(np.random.default_rng(7), 4, 1000)
    warm = S.chebyshev_center(HighsBackend(), previous=theta_true + 0.05, tie_break=False)
    cold = S.chebyshev_center(HighsBackend(warm_start=False), previous=theta_true + 0.05,
                              tie_break=False)
    assert warm.ok and cold.ok and warm.n_solves == cold.n_solves > 1
    assert warm.figure == pytest.approx(cold.figure, rel=1e-9)
    assert warm.iterations < cold.iterations


class InaccurateBackend:
    """Answers with a slightly moved point flagged optimal_inaccurate (as DAQP after cycling)."""

    name = "inaccurate"
    capabilities = frozenset({"lp", "qp"})

    def solve(self, problem):
        raw = get_backend("clarabel").solve(problem)
        return dataclasses.replace(raw, status=Status.OPTIMAL_INACCURATE)


def test_chain_asks_the_next_backend_for_an_optimal_answer_after_an_inaccurate_one():
    lp = ConvexProblem(q=np.array([1.0]), A=np.array([[-1.0], [1.0]]), b=np.array([1.0, 1.0]))
    chain = FallbackChain([InaccurateBackend(), get_backend("daqp")])
    raw = chain.solve(lp)
    assert raw.status == Status.OPTIMAL and raw.backend == "daqp"
    alone = FallbackChain([InaccurateBackend(), BrokenBackend()]).solve(lp)
    assert alone.status == Status.OPTIMAL_INACCURATE and alone.backend == "inaccurate"


def test_second_order_cones_go_only_to_backends_that_solve_them():
    from unfalsified_opt.testing.conformance import _inscribed_ball

    lens = _inscribed_ball([(np.eye(2), [0.5, 0.0]), (np.eye(2), [-0.5, 0.0])])
    assert lens.kind == "socp"
    for name in ("daqp", "highs"):
        with pytest.raises(SolverBackendError, match="does not solve socp problems"):
            get_backend(name).solve(lens)
    raw = get_backend(None).solve(lens)  # the default chain skips DAQP for cones
    assert raw.backend == "clarabel" and np.allclose(raw.x, [0.0, 0.0, 0.5], atol=1e-6)
