"""Computed-torque law of the unfalsified robot-arm controller (corrected eq. 3.93/3.97).

u = H(θ̂,q)[q̈_d + 2λq̃̇ + λ²q̃] + C(θ̂,q,q̇)q̇ = Y(q, q̇, a_ref) θ̂,  q̃ = q_d − q.
"""

from __future__ import annotations

import numpy as np

from ..plants.two_link_arm import regressor


def reference_acceleration(q, qdot, q_d, qdot_d, qddot_d, lam: float) -> np.ndarray:
    return (np.asarray(qddot_d) + 2.0 * lam * (np.asarray(qdot_d) - qdot)
            + lam * lam * (np.asarray(q_d) - q))


def computed_torque(theta_hat, q, qdot, q_d, qdot_d, qddot_d, lam: float) -> np.ndarray:
    a_ref = reference_acceleration(q, qdot, q_d, qdot_d, qddot_d, lam)
    return regressor(q, qdot, a_ref) @ theta_hat
