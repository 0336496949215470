"""What every set representation shares: the box prior Θ₀ and the count of prior rows."""

from __future__ import annotations

import numpy as np


class BoxPrior:
    """Read-only views of ``_lower``, ``_upper``, ``_n`` and ``_n_prior`` (set by subclasses)."""

    _lower: np.ndarray
    _upper: np.ndarray
    _n: int
    _n_prior: int

    @property
    def n(self) -> int:
        """Dimension of θ."""
        return self._n

    @property
    def lower(self) -> np.ndarray:
        return self._lower.copy()

    @property
    def upper(self) -> np.ndarray:
        return self._upper.copy()

    @property
    def n_prior(self) -> int:
        """Rows of Θ₀ that survive ``reset()``."""
        return self._n_prior
