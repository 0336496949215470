"""Spacecraft attitude channel (monograph §3.4.2, SPEC §3.2): rigid body, optionally one
flexible appendage mode whose pole lies below its zero, under PD control.

    P(s) = 1/(J s²) · (ω_p²/ω_z²) (s² + 2ζω_z s + ω_z²) / (s² + 2ζω_p s + ω_p²),
    ω_z = ω_p / √(1 − μ)   (μ: modal fraction)

PD law u = C_p(r − y) − C_d ẏ with θ = (1/C_p, C_d/C_p). Closed loop, with K(s) = C_p + C_d s:
T_er = (1 + P C_d s)/(1 + P K),  T_ur = C_p/(1 + P K).
Polynomials are NumPy coefficient arrays, highest power first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ChannelModel:
    inertia: float
    mode_frequency_hz: float | None = None
    modal_fraction: float = 0.3
    damping: float = 0.005

    def transfer(self) -> tuple[np.ndarray, np.ndarray]:
        """(num, den) of the torque-to-angle transfer function."""
        rigid_den = self.inertia * np.array([1.0, 0.0, 0.0])
        if self.mode_frequency_hz is None:
            return np.array([1.0]), rigid_den
        wp = 2.0 * math.pi * self.mode_frequency_hz
        wz = wp / math.sqrt(1.0 - self.modal_fraction)
        z = self.damping
        num = (wp**2 / wz**2) * np.array([1.0, 2 * z * wz, wz**2])
        den = np.polymul(rigid_den, [1.0, 2 * z * wp, wp**2])
        return num, den

    def state_space(self):
        """(A, B, C) with states whose first two outputs are the angle and its rate."""
        num, den = self.transfer()
        import scipy.signal

        A, B, C, D = scipy.signal.tf2ss(num, den)
        # ẏ = C ẋ = C A x + C B u, and C B = 0 for this strictly proper (relative degree 2) P
        return A, B, np.vstack([C, C @ A])


def pd_gains(theta) -> tuple[float, float]:
    """(C_p, C_d) from θ = (1/C_p, C_d/C_p)."""
    return 1.0 / theta[0], theta[1] / theta[0]


def closed_loop(model: ChannelModel, theta):
    """(characteristic polynomial, numerator of T_er, numerator of T_ur)."""
    num, den = model.transfer()
    cp, cd = pd_gains(theta)
    char = np.polyadd(den, np.polymul(num, [cd, cp]))
    t_er = np.polyadd(den, np.polymul(num, [cd, 0.0]))
    t_ur = cp * den
    return char, t_er, t_ur


def is_stable(model: ChannelModel, theta) -> bool:
    char, _, _ = closed_loop(model, theta)
    return bool(np.all(np.roots(char).real < 0))


@dataclass(frozen=True)
class Weights:
    """|W₁⁻¹(jω)| = M |jω + ε| / |jω + ω_b| (sensitivity bound), |W₂⁻¹| = U (control bound)."""

    peak: float
    corner_hz: float
    floor_ratio: float
    control_bound: float

    @property
    def corner(self) -> float:
        return 2.0 * math.pi * self.corner_hz

    def w1(self) -> tuple[np.ndarray, np.ndarray]:
        """W₁(s) = (s + ω_b) / (M (s + ε)) as (num, den)."""
        eps = self.corner * self.floor_ratio
        return np.array([1.0, self.corner]), self.peak * np.array([1.0, eps])

    def w2(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([1.0 / self.control_bound]), np.array([1.0])

    def w1_inverse_magnitude(self, omega) -> np.ndarray:
        num, den = self.w1()
        s = 1j * np.asarray(omega)
        return np.abs(np.polyval(den, s) / np.polyval(num, s))

    def w2_inverse_magnitude(self, omega) -> np.ndarray:
        return np.full(np.shape(omega), self.control_bound)


def frequency_check(model: ChannelModel, theta, weights: Weights, omega) -> dict:
    """Closed-loop stability and the weighted peaks max|T_er W₁|, max|T_ur W₂| on ``omega``.

    A controller meets the specification iff it is stable and both peaks are below 1.
    """
    char, t_er, t_ur = closed_loop(model, theta)
    s = 1j * np.asarray(omega)
    c = np.polyval(char, s)
    ter = np.abs(np.polyval(t_er, s) / c)
    tur = np.abs(np.polyval(t_ur, s) / c)
    stable = bool(np.all(np.roots(char).real < 0))
    peak_e = float(np.max(ter / weights.w1_inverse_magnitude(omega)))
    peak_u = float(np.max(tur / weights.w2_inverse_magnitude(omega)))
    return {"stable": stable, "peak_e": peak_e, "peak_u": peak_u,
            "meets": stable and peak_e < 1.0 and peak_u < 1.0, "T_er": ter, "T_ur": tur}


def closed_loop_batch(model: ChannelModel, thetas) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``closed_loop`` for every row of ``thetas`` (N, 2): three (N, deg + 1) coefficient
    arrays, each row the polynomial ``closed_loop`` gives, padded with leading zeros to the
    degree of the plant's denominator. Every coefficient is the same one- or two-term sum
    of products that ``np.polymul``/``np.polyadd`` form, so the bits agree."""
    num, den = model.transfer()
    thetas = np.asarray(thetas, dtype=float).reshape(-1, 2)
    cp = 1.0 / thetas[:, 0]
    cd = thetas[:, 1] / thetas[:, 0]
    m = num.size
    derivative = num[None, :] * cd[:, None]  # num · C_d s, one power above num · C_p
    char = np.tile(den, (thetas.shape[0], 1))
    t_er = char.copy()
    pd = np.zeros((thetas.shape[0], m + 1))
    pd[:, :m] += derivative
    pd[:, 1:] += num[None, :] * cp[:, None]
    char[:, -(m + 1):] += pd
    t_er[:, -(m + 1):-1] += derivative
    return char, t_er, cp[:, None] * den[None, :]


def frequency_peaks(model: ChannelModel, thetas, weights: Weights, omega,
                    chunk: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """max|T_er W₁| and max|T_ur W₂| on ``omega`` for every row of ``thetas`` (shape (N, 2)).

    The peaks of ``frequency_check`` for N controllers at once: a safety grid asks for
    thousands, and evaluating them one by one cost a Python round of polynomial calls per θ.
    The polynomials (``closed_loop_batch``) are evaluated by the Horner recursion of
    ``np.polyval`` on (chunk, len(omega)) arrays, small enough to stay in cache, so every peak
    has the bits ``frequency_check`` gives. Stability is not decided here (it needs the
    roots: ``is_stable``).
    """
    s = 1j * np.asarray(omega)
    inv_w1 = weights.w1_inverse_magnitude(omega)
    inv_w2 = weights.w2_inverse_magnitude(omega)
    char, t_er, t_ur = closed_loop_batch(model, thetas)
    peak_e = np.empty(char.shape[0])
    peak_u = np.empty(char.shape[0])
    for start in range(0, char.shape[0], chunk):
        rows = slice(start, start + chunk)
        c = _horner(char[rows], s)
        peak_e[rows] = np.max(np.abs(_horner(t_er[rows], s) / c) / inv_w1, axis=1)
        peak_u[rows] = np.max(np.abs(_horner(t_ur[rows], s) / c) / inv_w2, axis=1)
    return peak_e, peak_u


def _horner(coefficients, s) -> np.ndarray:
    """Row k: ``np.polyval(coefficients[k], s)``, the same operations in the same order
    (leading zeros leave Horner's partial sums as they were)."""
    y = np.zeros((coefficients.shape[0], s.size), dtype=complex)
    for column in coefficients.T:
        y *= s
        y += column[:, None]
    return y


def frequency_grid(model: ChannelModel, n_points: int = 2000) -> np.ndarray:
    """Log-spaced frequencies (rad/s) plus a dense band around the flexible mode, whose
    resonance (half-power width 2ζω) a plain log grid can miss."""
    base = np.logspace(-5, 1.5, n_points)
    if model.mode_frequency_hz is None:
        return base
    wp = 2.0 * math.pi * model.mode_frequency_hz
    wz = wp / math.sqrt(1.0 - model.modal_fraction)
    band = np.linspace(0.9 * wp, 1.1 * wz, n_points)
    return np.unique(np.concatenate([base, band]))
