"""The per-sample plant and controller steps on Python floats (issue 15, item 2) against
reference formulas written out here independently of the library: the two-link arm's H and C
matrices (SPEC §3.1, corrected eq. 3.92), u = H a + C q̇, the Slotine–Li law from H and C, and
``sim.rk4_step``. The whole 5 s robot-arm runs are compared with the figures the code before
the float steps gave (commit a8cc991)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unfalsified_opt.config import load_config
from unfalsified_opt.controllers.computed_torque import computed_torque, computed_torque_floats
from unfalsified_opt.controllers.slotine_li import (
    SlotineLiGains,
    slotine_li_step,
    slotine_li_step_floats,
)
from unfalsified_opt.plants.two_link_arm import ArmParameters, forward_dynamics
from unfalsified_opt.scenarios.robot_arm import ArmCase, case_metrics, simulate_case
from unfalsified_opt.sim import rk4_step, rk4_step_floats

REL = 1e-12


def reference_h(theta, q2):
    t1, t2, t3, t4 = theta
    c, s = math.cos(q2), math.sin(q2)
    return np.array([[t1 + 2 * t3 * c + 2 * t4 * s, t2 + t3 * c + t4 * s],
                     [t2 + t3 * c + t4 * s, t2]])


def reference_c(theta, q2, qdot):
    h = theta[2] * math.sin(q2) - theta[3] * math.cos(q2)
    return np.array([[-h * qdot[1], -h * (qdot[0] + qdot[1])], [h * qdot[0], 0.0]])


def draws(seed, n=200):
    """Random arm states, references and parameter vectors, including the heavy payload's
    magnitudes and large joint angles (many turns)."""
    rng = np.random.default_rng(seed)
    light, heavy = ArmParameters().theta(), ArmParameters(me=20.0, Ie=2.5).theta()
    for i in range(n):
        theta = (light, heavy)[i % 2] * rng.uniform(0.5, 2.0, 4)
        q = rng.normal(0.0, 1.0 if i % 3 else 30.0, 2)
        qdot, q_d, qdot_d, qddot_d = rng.normal(0.0, 3.0, (4, 2))
        yield theta, q, qdot, q_d, qdot_d, qddot_d


def close(actual, expected, scale=None):
    """Relative agreement to REL, relative to the largest term that entered the result."""
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    scale = np.max(np.abs(expected)) if scale is None else scale
    np.testing.assert_allclose(actual, expected, rtol=0, atol=REL * max(scale, 1e-300))


def test_forward_dynamics_on_floats_solves_h_qddot_plus_c_qdot_equals_torque():
    rng = np.random.default_rng(11)
    for theta, q, qdot, *_ in draws(1):
        torque = rng.normal(0.0, 100.0, 2)
        H, C = reference_h(theta, q[1]), reference_c(theta, q[1], qdot)
        expected = np.linalg.solve(H, torque - C @ qdot)
        got = forward_dynamics(theta.tolist(), q.tolist(), qdot.tolist(), torque.tolist())
        assert all(type(v) is float for v in got)
        close(got, expected, scale=np.linalg.cond(H) * np.max(np.abs(expected)))


def test_computed_torque_on_floats_is_h_times_the_reference_acceleration_plus_c_qdot():
    lam = 20.0
    for theta, q, qdot, q_d, qdot_d, qddot_d in draws(2):
        a_ref = qddot_d + 2 * lam * (qdot_d - qdot) + lam**2 * (q_d - q)
        H, C = reference_h(theta, q[1]), reference_c(theta, q[1], qdot)
        expected = H @ a_ref + C @ qdot
        scale = np.max(np.abs(H)) * np.max(np.abs(a_ref)) + np.max(np.abs(C @ qdot))
        got = computed_torque_floats(theta.tolist(), q.tolist(), qdot.tolist(), q_d.tolist(),
                                     qdot_d.tolist(), qddot_d.tolist(), lam)
        assert all(type(v) is float for v in got)
        close(got, expected, scale)
        close(computed_torque(theta, q, qdot, q_d, qdot_d, qddot_d, lam), expected, scale)


def test_slotine_li_step_on_floats_matches_the_law_written_with_h_and_c():
    """u = H q̈_r + C q̇_r + K_D s; θ̂⁺ = θ̂ + dt Γ Y_sᵀ s, where (Y_sᵀ s)_i is
    sᵀ(H(e_i) q̈_r + C(e_i) q̇_r): H and C are linear in θ, so no regressor is needed."""
    gains, dt = SlotineLiGains(), 1e-3
    for theta, q, qdot, q_d, qdot_d, qddot_d in draws(3):
        e, edot = q_d - q, qdot_d - qdot
        s = edot + gains.lam * e
        qdot_r, qddot_r = qdot_d + gains.lam * e, qddot_d + gains.lam * edot
        H, C = reference_h(theta, q[1]), reference_c(theta, q[1], qdot)
        u_expected = H @ qddot_r + C @ qdot_r + gains.kd * s
        unit = np.eye(4)
        ys_t_s = np.array([s @ (reference_h(unit[i], q[1]) @ qddot_r
                                + reference_c(unit[i], q[1], qdot) @ qdot_r) for i in range(4)])
        theta_expected = theta + dt * np.asarray(gains.gamma) * ys_t_s
        u, theta_next = slotine_li_step_floats(gains, theta.tolist(), q.tolist(), qdot.tolist(),
                                               q_d.tolist(), qdot_d.tolist(), qddot_d.tolist(),
                                               dt)
        u_scale = (np.max(np.abs(H)) * np.max(np.abs(qddot_r))
                   + np.max(np.abs(C)) * np.max(np.abs(qdot_r)) + gains.kd * np.max(np.abs(s)))
        close(u, u_expected, u_scale)
        close(theta_next, theta_expected, np.max(np.abs(theta)))
        u_old, theta_old = slotine_li_step(gains, theta, q, qdot, q_d, qdot_d, qddot_d, dt)
        close(u, u_old, u_scale)
        close(theta_next, theta_old, np.max(np.abs(theta)))


def arm_rhs_numpy(t, x, u, theta, tau=0.05):
    """The arm with a first-order actuator on NumPy arrays, q̈ by solving H q̈ = τ − C q̇."""
    torque = x[4:6] + np.array([math.sin(20 * math.pi * t), 2 * math.sin(13 * math.pi * t)])
    qdd = np.linalg.solve(reference_h(theta, x[1]), torque - reference_c(theta, x[1], x[2:4])
                          @ x[2:4])
    return np.concatenate([x[2:4], qdd, (u - x[4:6]) / tau])


def arm_rhs_floats(t, x, u, theta, tau=0.05):
    torque = (x[4] + math.sin(20 * math.pi * t), x[5] + 2 * math.sin(13 * math.pi * t))
    qdd = forward_dynamics(theta, x[0:2], x[2:4], torque)
    return x[2], x[3], qdd[0], qdd[1], (u[0] - x[4]) / tau, (u[1] - x[5]) / tau


def test_rk4_on_floats_equals_rk4_on_arrays_bit_for_bit_on_the_same_right_hand_side():
    rng = np.random.default_rng(5)
    for theta, q, qdot, *_ in draws(4, 50):
        x = np.concatenate([q, qdot, rng.normal(0.0, 50.0, 2)])
        u = rng.normal(0.0, 50.0, 2)
        t = float(rng.uniform(0.0, 5.0))
        for substeps in (1, 3):
            arrays = rk4_step(lambda *a: np.array(arm_rhs_floats(*a)), t, x, u,
                              theta.tolist(), 1e-3, substeps)
            floats = rk4_step_floats(arm_rhs_floats, t, x.tolist(), u.tolist(), theta.tolist(),
                                     1e-3, substeps)
            assert all(type(v) is float for v in floats)
            np.testing.assert_array_equal(np.array(floats), arrays)
            # and the arm written with H and C: the same step to rounding
            reference = rk4_step(arm_rhs_numpy, t, x, u, theta, 1e-3, substeps)
            close(floats, reference, np.max(np.abs(x)) + 1e-3 * np.max(np.abs(
                arm_rhs_numpy(t, x, u, theta))))


# Figures of the 5 s runs with the code before the float steps (commit a8cc991). They agree to
# rounding, not to the bit: the controller's Y θ̂ is now summed term by term where the matrix
# product may use another order, and the closed loop carries that rounding along (measured over
# the four tracking and torque figures: at most 3.7e-15 relative with the ideal actuator,
# 5.7e-11 with the 20 Hz one, whose set is relaxed to levels near 10⁴). Every event happens at
# the same sample with the same rows.
BEFORE = {
    "unfalsified_ideal": {
        "rms_error_rad": [0.045286750953328035, 0.044753294642309385],
        "max_error_rad": [0.40014474066020567, 0.4],
        "rms_torque_nm": [866.8034232020004, 337.1039922642454],
        "max_torque_nm": [1675.3445445931193, 717.6905925364902],
        "theta_settle_time_s": 0.0715, "falsifications": 186, "events": 195,
        "rows_at_events_sum": 82394,
        "final_theta": [30.072076825177124, 9.732502109730307, 10.38561177969595,
                        5.986681398906357]},
    "unfalsified_20Hz": {
        "rms_error_rad": [0.04942881006047693, 0.06565761613686363],
        "max_error_rad": [0.4018074787251445, 0.4],
        "rms_torque_nm": [959.4089432352777, 387.43896671695484],
        "max_torque_nm": [14257.689303484243, 7452.826559180289],
        "theta_settle_time_s": None, "falsifications": 39, "events": 65,
        "rows_at_events_sum": 2166,
        "final_theta": [79.83533738243628, 27.85856617388902, -22.351162014927613,
                        -7.509140178707107]},
    "slotine_li_ideal": {
        "rms_error_rad": [0.10594978415780425, 0.08879636035760072],
        "max_error_rad": [0.40575323026125953, 0.4],
        "rms_torque_nm": [972.0916526643397, 375.27628894518995],
        "max_torque_nm": [3339.0135822536404, 1282.021930894514],
        "theta_settle_time_s": None},
}


@pytest.mark.parametrize("label", sorted(BEFORE))
def test_five_second_runs_give_the_figures_of_the_code_before_the_float_steps(label):
    config = load_config("robot-arm")
    controller, actuator = label.rsplit("_", 1)
    case = ArmCase(controller, math.inf if actuator == "ideal" else float(actuator[:-2]))
    result = simulate_case(config, case)
    metrics = case_metrics(result, config)
    before = BEFORE[label]
    assert metrics["bounded"]
    for key in ("rms_error_rad", "max_error_rad", "rms_torque_nm", "max_torque_nm"):
        assert metrics[key] == pytest.approx(before[key], rel=1e-9), key
    assert metrics["theta_settle_time_s"] == pytest.approx(before["theta_settle_time_s"])
    if controller == "unfalsified":
        assert metrics["falsifications"] == before["falsifications"]
        assert len(result.events) == before["events"]
        assert sum(e.n_constraints for e in result.events) == before["rows_at_events_sum"]
        assert result.theta_hat[-1] == pytest.approx(before["final_theta"], rel=1e-6)
    # the logs keep their layout: NaN-free on a bounded run, true θ on every sample
    assert result.q.shape == (5000, 2) and result.u.shape == (5000, 2)
    assert result.theta_hat.shape == (5000, 4) and np.isfinite(result.u).all()
    light, heavy = ArmParameters().theta(), ArmParameters(me=20.0, Ie=2.5).theta()
    np.testing.assert_allclose(result.theta_true[0], light)
    np.testing.assert_allclose(result.theta_true[600], heavy)


# ---------------------------------------------------------------- spacecraft frequency checks
def spacecraft_models():
    from unfalsified_opt.scenarios import spacecraft

    config = load_config("spacecraft")
    return config, {c: spacecraft.true_model(config, c) for c in spacecraft.CHANNELS}, \
        spacecraft.weights(config)


def test_batched_frequency_peaks_have_the_bits_of_frequency_check():
    from unfalsified_opt.plants.spacecraft import frequency_check, frequency_grid, frequency_peaks

    _, models, W = spacecraft_models()
    rng = np.random.default_rng(9)
    thetas = np.exp(rng.uniform(np.log([1e-5, 1e-3]), np.log([1e4, 1e4]), (300, 2)))
    thetas[:3, 1] = 0.0  # C_d = 0: np.polymul drops the zero leading coefficient
    for model in models.values():
        omega = frequency_grid(model, 300)
        peak_e, peak_u = frequency_peaks(model, thetas, W, omega, chunk=7)
        for theta, e, u in zip(thetas, peak_e, peak_u, strict=True):
            check = frequency_check(model, theta, W, omega)
            assert e == check["peak_e"] and u == check["peak_u"]


def test_safety_grid_finds_what_the_one_by_one_frequency_checks_find():
    """The grid's counts and examples against a loop of frequency_check over the same points
    (the code before the batched peaks), on a set that falsifies some good controllers."""
    from unfalsified_opt.plants.spacecraft import frequency_check, frequency_grid
    from unfalsified_opt.scenarios import spacecraft
    from unfalsified_opt.sets.quadratic import QuadraticSet

    config, models, W = spacecraft_models()
    S = QuadraticSet.box(np.array([1e-3, 0.0]), np.array([1e4, 1e4]))
    S.add_halfspaces(np.array([[1.0, 0.0]]), np.array([0.15]))  # falsifies θ₁ > 0.15
    for channel, model in models.items():
        lower, upper = [0.01, 1.0], [1.0, 100.0]
        grid = spacecraft.safety_grid(config, channel, S, 12, 11, n_freq=200, lower=lower,
                                      upper=upper)
        omega = frequency_grid(model, 200)
        good = [np.array([a, b]) for a in np.geomspace(0.01, 1.0, 12)
                for b in np.geomspace(1.0, 100.0, 11)
                if frequency_check(model, np.array([a, b]), W, omega)["meets"]]
        falsified = [t for t in good if not S.contains(t)]
        assert grid["truly_meeting"] == len(good) > 0
        assert grid["truly_meeting_but_falsified"] == len(falsified) > 0
        assert grid["falsified_examples"] == [t.tolist() for t in falsified[:5]]


def test_region_mask_by_blocks_is_exact_membership_of_every_grid_point():
    """Against φ̃ᵀQ̂φ̃ ≤ 0 evaluated point by point over the rows stamped by ``until`` (rows
    from a short elevation run: nonconvex control rows and convex error rows), with blocks
    small enough that points leave at different blocks."""
    from unfalsified_opt.scenarios import spacecraft, spacecraft_region

    config = load_config("spacecraft")
    config["simulation"]["duration"] = 300.0
    result = spacecraft.simulate_channel(config, "elevation", rng=np.random.default_rng(4))
    S = result.unfalsified_set
    theta1, theta2 = np.geomspace(5e-6, 1e4, 23), np.geomspace(1e-3, 1e4, 19)
    rows = S.rows()
    for until, row_block, point_block in ((200.0, 64, 50), (299.9, 1000, 37)):
        expected = np.zeros((theta1.size, theta2.size), dtype=bool)
        Q = rows.Q[rows.t <= until]
        for i, a in enumerate(theta1):
            for j, b in enumerate(theta2):
                theta = np.array([a, b])
                if np.all((theta >= S.lower) & (theta <= S.upper)):
                    phi = np.append(S.to_coordinates(theta), 1.0)
                    expected[i, j] = np.all(np.einsum("mij,i,j->m", Q, phi, phi) <= 0.0)
        mask = spacecraft_region.region_mask(S, theta1, theta2, until, row_block=row_block,
                                             point_block=point_block)
        assert 0 < expected.sum() < expected.size
        np.testing.assert_array_equal(mask, expected)


def test_filter_bank_with_static_gains_steps_as_the_realisation_with_a_dead_state():
    """A static gain (num, den) has no state now; scipy's tf2ss gives it one that no input
    reaches and no output sees. The spacecraft's band bank (a gain of 1 and 18 band-passes)
    and its W₂ (a gain) step to the same outputs as banks built from tf2ss's realisations."""
    import scipy.signal

    from unfalsified_opt.scenarios import spacecraft
    from unfalsified_opt.signals import DiscreteFilter, FilterBank

    config = load_config("spacecraft")
    bands = spacecraft.band_filters(config)
    with_dead_states = [scipy.signal.tf2ss(*band) for band in bands]
    bank = FilterBank(bands, 0.1, channels=3)
    reference = FilterBank(with_dead_states, 0.1, channels=3)
    assert bank.A.shape[0] == reference.A.shape[0] - 1
    w2 = spacecraft.weights(config).w2()
    gain, gain_reference = (DiscreteFilter(w2, 0.1, channels=4),
                            DiscreteFilter(scipy.signal.tf2ss(*w2), 0.1, channels=4))
    assert gain.A.shape == (0, 0) and gain_reference.A.shape == (1, 1)
    rng = np.random.default_rng(8)
    for _ in range(300):
        u = rng.normal(size=3)
        np.testing.assert_array_equal(bank.step(u), reference.step(u))
        g = rng.normal(size=4)
        np.testing.assert_array_equal(gain.step(g), gain_reference.step(g))
