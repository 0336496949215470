"""The transfer review's fixes (issue 11; bank/transfer.py, monograph §3.3.2): slow/fast splits keep
eigenvalue clusters whole and refuse ill-conditioned modal bases with a slow_below that works,
Schur failures become InvalidInputError, common-C/D uses delta-operator coordinates, and a
Transfer object is checked against the bank's candidates."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from bank_test_helpers import ForcedSwitches, NullCost, drive

from unfalsified_opt import Bank, controllers, costs
from unfalsified_opt.bank import transfer as transfer_module
from unfalsified_opt.bank.transfer import (
    MODAL_COND,
    OBSERVABILITY_COND,
    CommonRealisationError,
    IllConditionedSplitError,
    SlowFastSplit,
    TransferMismatchError,
    continuous_rates,
    delta_observability,
    make_transfer,
)
from unfalsified_opt.controllers.lti import LTIController
from unfalsified_opt.errors import InvalidInputError

DT = 0.01


def block_diagonal(split: SlowFastSplit) -> float:
    s = split.n_slow
    return float(np.abs(split.A_modal[:s, s:]).max(initial=0.0)
                 + np.abs(split.A_modal[s:, :s]).max(initial=0.0))


# ---- slow/fast: clusters, conditioning, Schur failures ------------------------------------------

@pytest.mark.parametrize("d", [0.0, 1e-6, 1e-3, 0.04])
def test_near_repeated_poles_at_the_boundary_stay_together(d):
    """100(s+1)²/(s(s+10−d)(s+10+d)), slow_below = 10: the pair at 10 ± d rad/s (within 1 % of
    the boundary) is one cluster, so both are slow and the modal basis is the orthogonal Z."""
    k = controllers.from_lti(([100, 200, 100], np.polymul([1, 0], np.poly([-10 + d, -10 - d]))),
                             DT, name="K")
    split = SlowFastSplit(k, 10.0)
    assert split.n_slow == 3 and split.cond == pytest.approx(1.0)
    # slow_below just below the pair's rate: the whole cluster is fast, only the integrator slow
    low = SlowFastSplit(k, 9.0)
    assert low.n_slow == 1 and low.A_s[0, 0] == pytest.approx(1.0)
    assert low.cond < 1e4 and block_diagonal(low) < 1e-9


def test_a_jordan_block_split_by_rounding_is_one_cluster():
    """A 3 × 3 Jordan block at 5 rad/s plus a mode at 0.2 rad/s: rounding splits the block into
    three eigenvalues ~eps^(1/3) apart; a boundary through the block's rate keeps all three on one
    side, one below it puts them all fast."""
    J = np.array([[-5.0, 1.0, 0.0], [0.0, -5.0, 1.0], [0.0, 0.0, -5.0]])
    A = scipy.linalg.block_diag(J, [[-0.2]])
    k = controllers.from_lti((A, np.ones((4, 2)), np.ones((1, 4)), np.array([[0.3, -0.3]])), DT,
                             name="J")
    for b in (5.0, 5.0 * (1 + 1e-12)):
        assert SlowFastSplit(k, b).n_slow == 4
    fast = SlowFastSplit(k, 1.0)
    assert fast.n_slow == 1 and fast.cond < 1e3 and block_diagonal(fast) < 1e-9


def strongly_coupled():
    A = np.array([[-9.7, 3e4, 0.0], [0.0, -10.3, 0.0], [0.0, 0.0, -0.5]])
    return controllers.from_lti((A, np.ones((3, 2)), np.ones((1, 3)), np.array([[0.5, -0.5]])),
                                DT, name="K")


def test_an_ill_conditioned_split_is_refused_with_a_slow_below_that_works():
    """Modes at 9.7 and 10.3 rad/s (6 % apart: not one cluster) coupled by 3e4: separating them
    needs cond(V) ≈ 2.5e9. The error names slow_below values, and each of them works."""
    k = strongly_coupled()
    with pytest.raises(IllConditionedSplitError, match=r"cond\(V\) = 2\.\de\+09 > 1e\+08") as err:
        SlowFastSplit(k, 10.0)
    assert isinstance(err.value, InvalidInputError)
    message = str(err.value)
    hint = message.split("try slow_below = ")[1]
    values = [float(v) for v in hint.split(" or ")]
    assert values and all(not 9.7 <= v <= 10.3 for v in values)
    for v in values:
        split = SlowFastSplit(k, v)
        assert split.cond <= MODAL_COND and block_diagonal(split) < 1e-6 * 3e4
    # the same refusal reaches Bank's constructor, not the first switch
    pi = controllers.pid(5, 2, 0.0, 0.01, DT, form="parallel", name="PI")
    with pytest.raises(IllConditionedSplitError, match="'K'"):
        Bank([pi, k], DT, costs.eq_2_8(), ForcedSwitches({5: 1}, DT), transfer="slow_fast",
             transfer_options={"slow_below": 10.0})


def test_a_schur_failure_is_an_invalid_input_error(monkeypatch):
    """Whatever LAPACK refuses (here simulated) comes out as IllConditionedSplitError, never as
    numpy's LinAlgError."""
    k = strongly_coupled()

    def failing_schur(*args, **kwargs):
        raise np.linalg.LinAlgError("Leading eigenvalues do not satisfy sort condition")

    monkeypatch.setattr(transfer_module.scipy.linalg, "schur", failing_schur)
    with pytest.raises(IllConditionedSplitError, match="ordered Schur form failed.*sort condition"):
        SlowFastSplit(k, 10.0)


@pytest.mark.parametrize("seed", range(40))
def test_slow_below_at_every_mode_rate_splits_or_refuses(seed):
    """Random 2–5 state discrete controllers (complex pairs, unstable modes), slow_below set to
    each mode's own rate (and ±1e-12 of it): either a block-diagonal split whose slow poles are
    exactly the modes with rate ≤ slow_below (conjugates together), or an InvalidInputError."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 6))
    A = rng.normal(size=(n, n)) * 0.5 + np.eye(n) * 0.5
    k = LTIController(A, rng.normal(size=(n, 2)), rng.normal(size=(1, n)),
                      rng.normal(size=(1, 2)), DT, "K")
    rates = continuous_rates(A, DT)
    for rate in rates[np.isfinite(rates)]:
        for b in (rate, rate * (1 - 1e-12), rate * (1 + 1e-12)):
            try:
                split = SlowFastSplit(k, b)
            except InvalidInputError:
                continue
            slow_rates = continuous_rates(split.A_s, DT)
            fast_rates = continuous_rates(split.A_f, DT)
            assert np.all(slow_rates <= b * (1 + 1e-6))
            assert np.all(fast_rates > b * (1 - 1e-6))
            assert block_diagonal(split) < 1e-8 * max(1.0, split.cond)
            lam = np.linalg.eigvals(split.A_s)
            # conjugates on one side: the slow block's spectrum is closed under conjugation
            np.testing.assert_allclose(np.sort_complex(lam), np.sort_complex(lam.conj()),
                                       atol=1e-8)


# ---- common-C/D in delta coordinates ----------------------------------------------------------

@pytest.mark.parametrize("dt", [1e-4, 1e-3, 1e-2])
def test_common_cd_is_accepted_at_small_dt_and_continues_u(dt):
    """Fourth-order, observable, distinct poles 1–4 rad/s: the delta-operator coordinates stay
    well conditioned as dt → 0, Ĉ = C O⁻¹ = [1 0 0 0], and u(t_s⁺) is the old controller's."""
    n = 4
    A = np.diag(np.exp(-np.arange(1.0, n + 1) * dt))
    C = np.ones((1, n))
    D = np.array([[1.0, -1.0]])
    ka = LTIController(A, np.ones((n, 2)), C, D, dt, "Ka")
    kb = LTIController(A, 2.0 * np.ones((n, 2)), C, D, dt, "Kb")
    shift = np.vstack([C @ np.linalg.matrix_power(A, k) for k in range(n)])
    if dt <= 1e-3:  # the shift form [C; CA; …] called this bank unobservable
        assert np.linalg.cond(shift) > OBSERVABILITY_COND
    t = make_transfer("common_cd", [ka, kb])
    for c in (ka, kb):
        obs = delta_observability(c, t.omega)
        assert np.linalg.cond(obs) < 1e4
        np.testing.assert_allclose(C @ np.linalg.inv(obs), [[1.0, 0.0, 0.0, 0.0]], atol=1e-9)
    bank = Bank([ka, kb], dt, NullCost(), ForcedSwitches({20: 1}, dt), transfer="common_cd")
    plain = Bank([ka, kb], dt, NullCost(), ForcedSwitches({10**6: 1}, dt))
    u, _ = drive(bank, 25, dt)
    u_old, _ = drive(plain, 25, dt)
    assert u[21] == pytest.approx(u_old[21], abs=1e-9)


def test_common_cd_still_refuses_an_unobservable_controller():
    """Two modes at one pole seen through one output (a repeated pole, not a Jordan block) are
    not observable: refused, at dt = 1 ms as at 10 ms, with a message saying so."""
    for dt in (1e-3, 1e-2):
        A = np.diag(np.exp(-np.array([1.0, 1.0, 3.0]) * dt))
        C = np.array([[1.0, 2.0, 1.0]])
        D = np.array([[0.5, -0.5]])
        ka = LTIController(A, np.ones((3, 2)), C, D, dt, "Ka")
        A_ok = np.diag(np.exp(-np.array([1.0, 2.0, 3.0]) * dt))
        kb = LTIController(A_ok, np.ones((3, 2)), C, D, dt, "Kb")
        make_transfer("common_cd", [kb, kb])
        with pytest.raises(CommonRealisationError, match="'Ka' is not observable from u"):
            make_transfer("common_cd", [kb, ka])
        zero_c = LTIController(A_ok, np.ones((3, 2)), np.array([[1.0, 1.0, 0.0]]), D, dt, "Kz")
        with pytest.raises(CommonRealisationError, match="'Kz' is not observable"):
            make_transfer("common_cd", [kb, zero_c])


# ---- a Transfer object belongs to its candidates ----------------------------------------------

def pids(dt=0.001):
    return [controllers.pid(80, 50, 0.5, 0.01, dt, form="parallel", name="K1"),
            controllers.pid(5, 2, 1.25, 0.01, dt, form="parallel", name="K2")]


def test_a_transfer_built_for_other_candidates_is_refused():
    k1, k2 = pids()
    cost = costs.eq_2_8()
    swapped = make_transfer("slow_fast", [k2, k1], slow_below=10.0)
    with pytest.raises(TransferMismatchError, match="built for the candidates K2.*K1.*not for this "
                       "bank's K1 \\(order 2\\), K2"):
        Bank([k1, k2], 0.001, cost, ForcedSwitches({10: 1}, 0.001), transfer=swapped)
    assert isinstance(TransferMismatchError("x"), InvalidInputError)
    # another order: refused at construction (it used to be numpy's ValueError mid-run)
    pi = controllers.pid(5, 2, 0.0, 0.01, 0.001, form="parallel", name="K2")
    with pytest.raises(TransferMismatchError, match="candidate 2 \\('K2'\\) has another dt or"):
        Bank([k1, pi], 0.001, cost, ForcedSwitches({10: 1}, 0.001), transfer=make_transfer(
            "slow_fast", [k1, k2], slow_below=10.0))
    common = make_transfer("common_cd", [k1, k2])
    with pytest.raises(TransferMismatchError, match="'common_cd'"):
        Bank([k1, k2, k1], 0.001, cost, ForcedSwitches({10: 1}, 0.001), transfer=common)


def test_a_transfer_built_for_equal_candidates_is_accepted():
    """Equal controllers (rebuilt, not the same objects) are the same candidates; 'none' and
    'reset' objects work on any bank."""
    sf = make_transfer("slow_fast", pids(), slow_below=10.0)
    k1, k2 = pids()
    bank = Bank([k1, k2], 0.001, costs.eq_2_8(), ForcedSwitches({10: 1}, 0.001), transfer=sf)
    u, z = drive(bank, 20, 0.001)
    assert u[11] - u[10] == pytest.approx(k2.D[0] @ (z[11] - z[10]), abs=1e-9)  # eq. 3.35
    for name in ("none", "reset"):
        any_bank = make_transfer(name, [k2])
        Bank([k1, k2], 0.001, costs.eq_2_8(), ForcedSwitches({10: 1}, 0.001), transfer=any_bank)
