"""Planar two-link manipulator of Slotine & Li (monograph §3.4.5, SPEC §3.1, corrected eq. 3.92).

H(θ,q)q̈ + C(θ,q,q̇)q̇ = u_a, horizontal plane (no gravity), with
H₁₁ = θ₁ + 2θ₃cos q₂ + 2θ₄sin q₂, H₁₂ = H₂₁ = θ₂ + θ₃cos q₂ + θ₄sin q₂, H₂₂ = θ₂,
h = θ₃sin q₂ − θ₄cos q₂, C = [[−h q̇₂, −h(q̇₁+q̇₂)], [h q̇₁, 0]].

The functions work on plain floats and small arrays: they are called several times per sample
(RK4 stages), where NumPy's per-call overhead would dominate 2×2 arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ArmParameters:
    """Physical parameters (eq. 3.90): link 1 and the link-2-plus-end-effector body."""

    m1: float = 1.0
    l1: float = 1.0
    I1: float = 0.12
    lc1: float = 0.5
    me: float = 2.0
    Ie: float = 0.25
    lce: float = 0.6
    delta_e_deg: float = 30.0

    def theta(self) -> np.ndarray:
        """θ = [I₁ + m₁l_c1² + I_e + m_e l_ce² + m_e l₁², I_e + m_e l_ce², m_e l₁l_ce cos δ_e,
        m_e l₁l_ce sin δ_e]."""
        d = math.radians(self.delta_e_deg)
        t2 = self.Ie + self.me * self.lce**2
        return np.array([
            self.I1 + self.m1 * self.lc1**2 + t2 + self.me * self.l1**2,
            t2,
            self.me * self.l1 * self.lce * math.cos(d),
            self.me * self.l1 * self.lce * math.sin(d),
        ])


def inertia(theta, q) -> np.ndarray:
    c, s = math.cos(q[1]), math.sin(q[1])
    h12 = theta[1] + theta[2] * c + theta[3] * s
    return np.array([[theta[0] + 2 * theta[2] * c + 2 * theta[3] * s, h12], [h12, theta[1]]])


def coriolis(theta, q, qdot) -> np.ndarray:
    h = theta[2] * math.sin(q[1]) - theta[3] * math.cos(q[1])
    return np.array([[-h * qdot[1], -h * (qdot[0] + qdot[1])], [h * qdot[0], 0.0]])


def regressor(q, qdot, qddot) -> np.ndarray:
    """Y(q, q̇, a) with Y θ = H(θ,q) a + C(θ,q,q̇) q̇ (corrected eq. 3.92)."""
    return slotine_li_regressor(q, qdot, qdot, qddot)


def slotine_li_regressor(q, qdot, qdot_r, qddot_r) -> np.ndarray:
    """Y_s with Y_s θ = H(θ,q) q̈_r + C(θ,q,q̇) q̇_r (eq. 3.129)."""
    c, s = math.cos(q[1]), math.sin(q[1])
    a1, a2 = qddot_r[0], qddot_r[1]
    v1, v2 = qdot_r[0], qdot_r[1]
    w1, w2 = qdot[0], qdot[1]
    k1 = w2 * v1 + (w1 + w2) * v2  # coefficient of h in (C q̇_r)₁, with sign −
    k2 = w1 * v1  # coefficient of h in (C q̇_r)₂
    return np.array([
        [a1, a2, (2 * a1 + a2) * c - k1 * s, (2 * a1 + a2) * s + k1 * c],
        [0.0, a1 + a2, a1 * c + k2 * s, a1 * s - k2 * c],
    ])


def forward_dynamics(theta, q, qdot, torque) -> tuple[float, float]:
    """q̈ = H⁻¹(u_a − C q̇), by the explicit 2×2 inverse."""
    c, s = math.cos(q[1]), math.sin(q[1])
    h11 = theta[0] + 2 * theta[2] * c + 2 * theta[3] * s
    h12 = theta[1] + theta[2] * c + theta[3] * s
    h22 = theta[1]
    h = theta[2] * s - theta[3] * c
    r1 = torque[0] + h * qdot[1] * qdot[0] + h * (qdot[0] + qdot[1]) * qdot[1]
    r2 = torque[1] - h * qdot[0] * qdot[0]
    det = h11 * h22 - h12 * h12
    return (h22 * r1 - h12 * r2) / det, (h11 * r2 - h12 * r1) / det


def inertia_positive_definite(theta) -> bool:
    """H(θ,q) ≻ 0 for every q ⇔ θ₂ > 0 and θ₂(θ₁ − θ₂) > θ₃² + θ₄²."""
    return bool(theta[1] > 0 and theta[1] * (theta[0] - theta[1]) > theta[2] ** 2 + theta[3] ** 2)
