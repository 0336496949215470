"""Slotine–Li adaptive law, the robot-arm baseline (eq. 3.128–3.130, signs for q̃ = q_d − q).

u = Y_s(q, q̇, q̇_r, q̈_r) θ̂ + K_D s,  s = q̃̇ + Λq̃,  q̇_r = q̇_d + Λq̃,  θ̂̇ = Γ Y_sᵀ s.
The adaptation is integrated by forward Euler at the controller's sample rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..plants.two_link_arm import slotine_li_regressor


@dataclass(frozen=True)
class SlotineLiGains:
    kd: float = 100.0
    lam: float = 20.0
    gamma: tuple[float, ...] = (0.03, 0.05, 0.1, 0.3)


def slotine_li_step(gains: SlotineLiGains, theta_hat, q, qdot, q_d, qdot_d, qddot_d, dt: float):
    """One sample of the law: returns (u, θ̂ for the next sample)."""
    e = np.asarray(q_d) - q
    edot = np.asarray(qdot_d) - qdot
    s = edot + gains.lam * e
    qdot_r = np.asarray(qdot_d) + gains.lam * e
    qddot_r = np.asarray(qddot_d) + gains.lam * edot
    Ys = slotine_li_regressor(q, qdot, qdot_r, qddot_r)
    u = Ys @ theta_hat + gains.kd * s
    theta_next = theta_hat + dt * np.asarray(gains.gamma) * (Ys.T @ s)
    return u, theta_next


def slotine_li_step_floats(gains: SlotineLiGains, theta_hat, q, qdot, q_d, qdot_d, qddot_d,
                           dt: float) -> tuple[tuple[float, float], tuple[float, ...]]:
    """``slotine_li_step`` on sequences of Python floats, as the per-sample loop calls it:
    Y_s θ̂ and Y_sᵀ s written out (no NumPy call per sample). Equal to ``slotine_li_step`` to
    rounding (fixed summation order)."""
    lam = gains.lam
    e1, e2 = q_d[0] - q[0], q_d[1] - q[1]
    ed1, ed2 = qdot_d[0] - qdot[0], qdot_d[1] - qdot[1]
    s1, s2 = ed1 + lam * e1, ed2 + lam * e2
    v1, v2 = qdot_d[0] + lam * e1, qdot_d[1] + lam * e2
    a1, a2 = qddot_d[0] + lam * ed1, qddot_d[1] + lam * ed2
    c, sn = math.cos(q[1]), math.sin(q[1])
    w1, w2 = qdot[0], qdot[1]
    k1 = w2 * v1 + (w1 + w2) * v2
    k2 = w1 * v1
    # the columns of Y_s (its first row, then its second; Y_s[1, 0] = 0)
    y13, y14 = (2 * a1 + a2) * c - k1 * sn, (2 * a1 + a2) * sn + k1 * c
    y22, y23, y24 = a1 + a2, a1 * c + k2 * sn, a1 * sn - k2 * c
    t1, t2, t3, t4 = theta_hat
    u1 = a1 * t1 + a2 * t2 + y13 * t3 + y14 * t4 + gains.kd * s1
    u2 = y22 * t2 + y23 * t3 + y24 * t4 + gains.kd * s2
    g1, g2, g3, g4 = gains.gamma
    theta_next = (t1 + dt * g1 * (a1 * s1),
                  t2 + dt * g2 * (a2 * s1 + y22 * s2),
                  t3 + dt * g3 * (y13 * s1 + y23 * s2),
                  t4 + dt * g4 * (y14 * s1 + y24 * s2))
    return (u1, u2), theta_next
