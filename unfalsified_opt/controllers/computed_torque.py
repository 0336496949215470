"""Computed-torque law of the unfalsified robot-arm controller (corrected eq. 3.93/3.97).

u = H(θ̂,q)[q̈_d + 2λq̃̇ + λ²q̃] + C(θ̂,q,q̇)q̇ = Y(q, q̇, a_ref) θ̂,  q̃ = q_d − q.
"""

from __future__ import annotations

import math

import numpy as np

from ..plants.two_link_arm import regressor


def reference_acceleration(q, qdot, q_d, qdot_d, qddot_d, lam: float) -> np.ndarray:
    return (np.asarray(qddot_d) + 2.0 * lam * (np.asarray(qdot_d) - qdot)
            + lam * lam * (np.asarray(q_d) - q))


def computed_torque(theta_hat, q, qdot, q_d, qdot_d, qddot_d, lam: float) -> np.ndarray:
    a_ref = reference_acceleration(q, qdot, q_d, qdot_d, qddot_d, lam)
    return regressor(q, qdot, a_ref) @ theta_hat


def computed_torque_floats(theta_hat, q, qdot, q_d, qdot_d, qddot_d,
                           lam: float) -> tuple[float, float]:
    """``computed_torque`` on sequences of two (θ̂: four) Python floats, as the per-sample loop
    calls it: the product Y(q, q̇, a_ref) θ̂ written out, so one sample costs no NumPy call
    (a dozen of them on 2-element arrays would cost more than the arithmetic). Equal to
    ``computed_torque`` to rounding (the products are summed in a fixed order, where the
    matrix product may use another)."""
    g1 = 2.0 * lam
    g0 = lam * lam
    a1 = qddot_d[0] + g1 * (qdot_d[0] - qdot[0]) + g0 * (q_d[0] - q[0])
    a2 = qddot_d[1] + g1 * (qdot_d[1] - qdot[1]) + g0 * (q_d[1] - q[1])
    c, s = math.cos(q[1]), math.sin(q[1])
    w1, w2 = qdot[0], qdot[1]
    k1 = w2 * w1 + (w1 + w2) * w2  # −(C q̇)₁ / h, as in the regressor
    k2 = w1 * w1
    t1, t2, t3, t4 = theta_hat
    u1 = a1 * t1 + a2 * t2 + ((2 * a1 + a2) * c - k1 * s) * t3 + ((2 * a1 + a2) * s + k1 * c) * t4
    u2 = (a1 + a2) * t2 + (a1 * c + k2 * s) * t3 + (a1 * s - k2 * c) * t4
    return u1, u2
