"""Shared by the transfer tests (not a test module): a cost that accepts any candidate, forced
switches, and a seeded smooth (r, y) stream driven through a bank."""

from __future__ import annotations

import numpy as np


class NullCost:
    """A cost reading only u and y (no candidate inverse or MFD: any controller is accepted; the
    transfer never reads costs)."""

    name = "null"
    needs = ("u", "y")

    def start(self, n, dt, **constants):
        self.n = n
        return self

    def update(self, sample):
        return np.zeros(self.n)


class ForcedSwitches:
    """Switching by schedule: {sample index k: the controller to switch to after sample k}."""

    eps = 0.0

    def __init__(self, switches: dict, dt: float):
        self.switches, self.dt = dict(switches), dt

    def select(self, t, costs, active, last):
        return self.switches.get(int(round(t / self.dt)), active)


def drive(bank, n: int, dt: float, seed: int = 0):
    """``n`` samples of seeded smooth (r, y) through ``bank``: u per sample and z = (r, y)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    r = np.sin(1.3 * t) + 0.2 * rng.normal(size=n).cumsum() * dt
    y = 0.5 * np.cos(0.7 * t) + 0.1 * rng.normal(size=n).cumsum() * dt
    u = np.empty(n)
    for k in range(n):
        u[k] = bank.control(r[k], y[k])
        bank.step(t[k], u[k], y[k], r=r[k])
    return u, np.stack([r, y], axis=1)
