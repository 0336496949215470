"""Synthetic constraint streams shaped like the robot arm's: slabs |Yθ − u| ≤ d̄ around a true θ."""

from __future__ import annotations

import numpy as np

from ..sets.halfspace import HalfspaceSet


def slab_stream(rng: np.random.Generator, n: int, n_rows: int, *, half_width: float = 100.0,
                theta_true: np.ndarray | None = None, noise: float = 0.5, width: float = 1.0):
    """(A, b, w, θ_true): ``n_rows`` slabs whose rows have the scale spread of regressor data and
    whose right-hand sides are consistent with θ_true up to ``noise``·``width``."""
    theta_true = rng.uniform(-0.2, 0.2, n) * half_width if theta_true is None else theta_true
    scales = np.geomspace(1.0, 50.0, n)
    A = rng.normal(size=(n_rows, n)) * scales
    b = A @ theta_true + rng.uniform(-noise, noise, n_rows) * width
    return A, b, np.full(n_rows, width), theta_true


def slab_set(rng: np.random.Generator, n: int, n_slabs: int, **kwargs):
    """A HalfspaceSet holding ``n_slabs`` slabs (2 rows each) from :func:`slab_stream`."""
    half = kwargs.get("half_width", 100.0)
    A, b, w, theta_true = slab_stream(rng, n, n_slabs, **kwargs)
    S = HalfspaceSet.box(-half * np.ones(n), half * np.ones(n), capacity=2 * n_slabs)
    S.add_slabs(A, b, w, t=np.arange(n_slabs, dtype=float))
    return S, A, b, w, theta_true
