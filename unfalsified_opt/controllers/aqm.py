"""Active queue management policies (monograph §3.4.4.1–2) behind one small interface.

A policy is called once per sample of the router (170 Hz in §3.4.4) with the measured queue q_k
and returns u_k, the drop probability it asks for; the plant clips it into [0, 1] (eq. 3.85).

- :class:`RED`: the EWMA of eq. 3.70 and the drop curve of eq. 3.71;
- :class:`AdaptiveRED`: RED whose p_max is tuned every ``interval`` s by multiplicative
  decrease (÷α) below min_th and multiplicative increase (×β) above max_th (ref. [32],
  Feng et al.'s self-configuring RED; α = 2, β = 3, 0.5 s in §3.4.4);
- :class:`FixedPI`: p = (k_P + k_I/s)(q − r) (eq. 3.72), the integral ZOH-discretised;
- :class:`SwitchingAQM`: a bank of candidate controllers (e.g. the PIDs of eq. 3.74 in the form
  of eq. 3.76) switched on the data; it takes any object with the ``Bank`` methods ``control``,
  ``step`` and ``active`` (controllers/ does not import bank/).
"""

from __future__ import annotations

from typing import Protocol

from .._validate import finite_number
from ..errors import InvalidInputError


class AQMParameterError(InvalidInputError):
    """An AQM parameter outside its range (p_max ∉ [0, 1], min_th ≥ max_th, W_q ∉ (0, 1], ...)."""


def _number(value, name: str) -> float:
    return finite_number(value, name, AQMParameterError)


class AQMPolicy(Protocol):
    """What the TCP/AQM loop needs of a policy."""

    name: str

    def reset(self) -> None:
        """Back to the state before the first sample."""

    def step(self, t: float, q: float) -> float:
        """u_k from the queue q_k measured at t_k (called once per sample, in order)."""


def red_probability(avg: float, min_th: float, max_th: float, p_max: float) -> float:
    """Eq. 3.71: 0 below min_th, linear up to p_max on [min_th, max_th), 1 from max_th on."""
    if avg < min_th:
        return 0.0
    if avg < max_th:
        return (avg - min_th) / (max_th - min_th) * p_max
    return 1.0


class RED:
    """Random Early Detection: avg ← (1 − W_q) avg + W_q q once per sample (eq. 3.70), then
    p = eq. 3.71. The EWMA runs per router sample (the fluid model has no packet arrivals)."""

    def __init__(self, w_q: float, min_th: float, max_th: float, p_max: float, *,
                 name: str = "RED"):
        self.w_q = _number(w_q, "W_q")
        if not 0.0 < self.w_q <= 1.0:
            raise AQMParameterError(f"W_q must lie in (0, 1] (an EWMA weight), got {self.w_q}")
        self.min_th = _number(min_th, "min_th")
        self.max_th = _number(max_th, "max_th")
        if self.min_th < 0.0:
            raise AQMParameterError(f"min_th must be >= 0 packets, got {self.min_th}")
        if not self.min_th < self.max_th:
            raise AQMParameterError(
                f"min_th ({self.min_th:g}) must be below max_th ({self.max_th:g})")
        self.p_max = _number(p_max, "p_max")
        if not 0.0 <= self.p_max <= 1.0:
            raise AQMParameterError(f"p_max must lie in [0, 1] (a probability), got {self.p_max}")
        self.name = name
        self.reset()

    def reset(self) -> None:
        self.avg = 0.0
        self.current_p_max = self.p_max

    def step(self, t: float, q: float) -> float:
        self.avg = (1.0 - self.w_q) * self.avg + self.w_q * float(q)
        return red_probability(self.avg, self.min_th, self.max_th, self.current_p_max)


class AdaptiveRED(RED):
    """RED with p_max adapted every ``interval`` s (ref. [32]): avg < min_th → p_max ← p_max/α;
    avg > max_th → p_max ← min(β p_max, 1); in between p_max is kept. ``p_max_floor`` keeps p_max
    from decaying to 0 during a long empty-queue period (ref. [32] leaves it open)."""

    def __init__(self, w_q: float, min_th: float, max_th: float, p_max: float, *,
                 alpha: float = 2.0, beta: float = 3.0, interval: float = 0.5,
                 p_max_floor: float = 0.01, name: str = "adaptive RED"):
        super().__init__(w_q, min_th, max_th, p_max, name=name)
        self.alpha = _number(alpha, "alpha")
        self.beta = _number(beta, "beta")
        if not (self.alpha > 1.0 and self.beta > 1.0):
            raise AQMParameterError(f"alpha and beta must be > 1 (a decrease ÷alpha, an increase "
                                    f"×beta), got {self.alpha}, {self.beta}")
        self.interval = _number(interval, "interval")
        if not self.interval > 0.0:
            raise AQMParameterError(f"interval must be positive, got {self.interval}")
        self.p_max_floor = _number(p_max_floor, "p_max_floor")
        if not 0.0 < self.p_max_floor <= self.p_max:
            raise AQMParameterError(f"p_max_floor must lie in (0, p_max], got {self.p_max_floor}")
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._next = getattr(self, "interval", 0.5)
        self.adaptations: list[tuple[float, float]] = []

    def step(self, t: float, q: float) -> float:
        self.avg = (1.0 - self.w_q) * self.avg + self.w_q * float(q)
        if t >= self._next - 1e-9:
            self._next += self.interval
            old = self.current_p_max
            if self.avg < self.min_th:
                self.current_p_max = max(old / self.alpha, self.p_max_floor)
            elif self.avg > self.max_th:
                self.current_p_max = min(old * self.beta, 1.0)
            if self.current_p_max != old:
                self.adaptations.append((float(t), self.current_p_max))
        return red_probability(self.avg, self.min_th, self.max_th, self.current_p_max)


class FixedPI:
    """p = (k_P + k_I/s)(q − r) (eq. 3.72) at sample time dt: u_k = k_P e_k + k_I x_k,
    x_{k+1} = x_k + dt e_k (the exact ZOH of the integrator), e = q − r."""

    def __init__(self, kp: float, ki: float, reference: float, dt: float, *,
                 name: str = "PI"):
        self.kp = _number(kp, "k_P")
        self.ki = _number(ki, "k_I")
        self.reference = _number(reference, "reference")
        self.dt = _number(dt, "dt")
        if not self.dt > 0.0:
            raise AQMParameterError(f"dt must be positive, got {self.dt}")
        self.name = name
        self.reset()

    def reset(self) -> None:
        self._x = 0.0

    def step(self, t: float, q: float) -> float:
        e = float(q) - self.reference
        u = self.kp * e + self.ki * self._x
        self._x += self.dt * e
        return u


class SwitchingAQM:
    """Safe switching control (§3.4.4.2): ``bank`` (a ``unfalsified_opt.bank.Bank`` of
    candidates with inputs (r, y) = (reference, q)) computes u_k with the candidate in the loop
    and then ingests (u_k, q_k) to update every candidate's cost and switch. u_k is what the
    controller asked for, before the plant's clipping (eq. 3.85), so the active candidate's
    fictitious reference equals r (Lemma 3.4's r̃_{K} ≡ r)."""

    def __init__(self, bank, reference: float, *, name: str = "switching"):
        for attr in ("control", "step", "active", "reset"):
            if not hasattr(bank, attr):
                raise AQMParameterError(f"bank has no {attr!r}: give a unfalsified_opt.Bank")
        self.bank = bank
        self.reference = _number(reference, "reference")
        self.name = name

    def reset(self) -> None:
        self.bank.reset()

    @property
    def active(self) -> int:
        return self.bank.active

    def step(self, t: float, q: float) -> float:
        u = self.bank.control(self.reference, q)
        self.bank.step(t, u, q, r=self.reference)
        return u
