"""Slotine–Li adaptive law, the robot-arm baseline (eq. 3.128–3.130, signs for q̃ = q_d − q).

u = Y_s(q, q̇, q̇_r, q̈_r) θ̂ + K_D s,  s = q̃̇ + Λq̃,  q̇_r = q̇_d + Λq̃,  θ̂̇ = Γ Y_sᵀ s.
The adaptation is integrated by forward Euler at the controller's sample rate.
"""

from __future__ import annotations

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
