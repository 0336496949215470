"""Review counterexamples for the switch-time state transfer (bank/transfer.py, monograph §3.3.2).

Every test here FAILS on the code it was written against and is marked xfail(strict=True): when a
fix makes one pass, strict xfail turns it red so the marker is removed with the fix. The oracles
share no code with the library's transfer: plain loops over the controllers' own matrices, and
eq. 3.31 evaluated by hand."""

from __future__ import annotations

import numpy as np
import pytest
from bank_test_helpers import ForcedSwitches, NullCost, drive

from unfalsified_opt import Bank, controllers
from unfalsified_opt.bank.transfer import SlowFastSplit, continuous_rates, make_transfer
from unfalsified_opt.controllers.lti import LTIController
from unfalsified_opt.errors import InvalidInputError


def run(ctrls, switches, transfer, n, dt, options=None):
    """The bank on seeded smooth (r, y): u per sample and z = (r, y)."""
    bank = Bank(ctrls, dt, NullCost(), ForcedSwitches(switches, dt), transfer=transfer,
                transfer_options=options)
    return (bank, *drive(bank, n, dt))


@pytest.mark.parametrize("d", [1e-3, 0.0])
def test_slow_fast_split_between_close_poles_keeps_u_bounded(d):
    """K = 100(s+1)²/(s(s+10−d)(s+10+d)) with slow_below = 10 rad/s (the bumpless TOML's value),
    switched into from a PI at dt = 0.01. |u| ≤ 4.3 before the switch; after it the library's u
    reaches ~200 (d = 1e-3) and ~5e5 (d = 0, a double pole split in two by rounding). Eq. 3.31
    with ξ = 0 (allowed by eq. 3.32) keeps max |u| after the switch at 3.68 on the same data.
    Expected: a bounded bump (within 10x of the pre-switch |u|) or a refused split."""
    dt = 0.01
    old = controllers.pid(5, 2, 0.0, 0.01, dt, form="parallel", name="PI")
    new = controllers.from_lti(([100, 200, 100], np.polymul([1, 0], np.poly([-10 + d, -10 - d]))),
                               dt, name="K")
    try:
        bank, u, z = run([old, new], {200: 1}, "slow_fast", 400, dt, {"slow_below": 10.0})
    except InvalidInputError:
        return  # refusing an ill-conditioned split is an acceptable answer
    # The oracle, by hand: eq. 3.31 with ξ = 0 in the library's own modal basis, then a plain loop.
    split = bank.transfer.splits[1]
    x = split.V[:, :split.n_slow] @ (np.linalg.pinv(split.C_s) @ (u[200:201] - new.D @ z[200]))
    u_ref = []
    for zk in z[201:]:
        u_ref.append((new.C @ x + new.D @ zk).item())
        x = new.A @ x + new.B @ zk
    before = np.abs(u[:201]).max()
    assert np.abs(u_ref).max() < 10 * before  # the oracle itself is bounded: 3.68 vs 4.33
    assert np.abs(u[201:]).max() < 10 * before


def test_slow_below_at_a_complex_pairs_rate_is_not_a_crash():
    """A 4-state discrete controller (seeded) whose complex pair has rate 68.80 rad/s (as printed by
    ``continuous_rates``); slow_below set to exactly that rate. scipy.linalg.schur's sort callable
    classifies the two conjugates differently after reordering and raises LinAlgError ('Leading
    eigenvalues do not satisfy sort condition') out of Bank(...)."""
    dt = 0.01
    rng = np.random.default_rng(2272)
    n = int(rng.integers(2, 5))
    A = rng.normal(size=(n, n)) * 0.5 + np.eye(n) * 0.5
    k = LTIController(A, rng.normal(size=(n, 2)), rng.normal(size=(1, n)), rng.normal(size=(1, 2)),
                      dt, "K")
    lam = np.linalg.eigvals(A)
    rate = float(continuous_rates(A, dt)[np.argmax(np.abs(lam.imag) > 0)])  # 68.80 rad/s
    try:
        SlowFastSplit(k, rate)
    except InvalidInputError:
        pass  # a clear refusal is fine; numpy.linalg.LinAlgError is not


def test_common_cd_accepts_an_observable_fourth_order_bank_at_1_ms():
    """A = diag(e^{-dt}, e^{-2dt}, e^{-3dt}, e^{-4dt}), C = [1 1 1 1]: distinct poles, C nonzero on
    every mode, so (C, A) is observable (PBH) and a common C = [1 0 0 0] realisation exists for
    any two such controllers with one D. At dt = 1e-3 the library's observability matrix has
    condition 1.33e10 > 1e10 and CommonRealisationError says it is 'not observable from u'. At
    dt = 1e-2 the same bank is accepted and u(t_s⁺) is the old controller's next output."""
    dt = 1e-3
    n = 4
    A = np.diag(np.exp(-np.arange(1.0, n + 1) * dt))
    C = np.ones((1, n))
    D = np.array([[1.0, -1.0]])
    # PBH observability: rank [A − λI; C] = n for every eigenvalue λ.
    for lam in np.diag(A):
        assert np.linalg.matrix_rank(np.vstack([A - lam * np.eye(n), C]), tol=1e-9) == n
    ka = LTIController(A, np.ones((n, 2)), C, D, dt, "Ka")
    kb = LTIController(A, 2.0 * np.ones((n, 2)), C, D, dt, "Kb")
    bank, u, z = run([ka, kb], {20: 1}, "common_cd", 25, dt)
    x, u_old = np.zeros(n), []
    for zk in z:  # the old controller alone, plain loop
        u_old.append((ka.C @ x + ka.D @ zk).item())
        x = ka.A @ x + ka.B @ zk
    assert u[21] == pytest.approx(u_old[21], abs=1e-9)


def test_bank_checks_a_transfer_object_against_its_candidates():
    """make_transfer promises the method is 'checked against them now (not at the first switch)'.
    A SlowFastTransfer built for [K2, K1] and handed to Bank([K1, K2]) is accepted; at the switch
    K1 → K2 it resets K2 with K1's split and u jumps by −14.5 where eq. 3.35 on the sample grid
    gives D₂·Δz = 0.17. (With a candidate of another order the same misuse raises a bare
    ValueError from numpy at the first switch, mid-run.) Expected: refused at construction."""
    dt = 0.001
    k1 = controllers.pid(80, 50, 0.5, 0.01, dt, form="parallel", name="K1")
    k2 = controllers.pid(5, 2, 1.25, 0.01, dt, form="parallel", name="K2")
    other = make_transfer("slow_fast", [k2, k1], slow_below=10.0)
    try:
        _, u, z = run([k1, k2], {10: 1}, other, 20, dt)
    except InvalidInputError:
        return
    assert u[11] - u[10] == pytest.approx(k2.D[0] @ (z[11] - z[10]), abs=1e-9)
