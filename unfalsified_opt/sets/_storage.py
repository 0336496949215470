"""Growable per-row storage: named NumPy arrays sharing one leading (row) dimension.

Appending doubles the capacity when full (amortised O(1), no Python object per row); views of
the live rows are slices, so the hot path never copies.
"""

from __future__ import annotations

import numpy as np


class GrowableRows:
    """Columns ``name -> array of shape (capacity, *row_shape)``; ``m`` rows are live."""

    def __init__(self, layout: dict[str, tuple[tuple[int, ...], type]], capacity: int):
        self._layout = dict(layout)
        self.m = 0
        self._arrays = {name: np.empty((capacity, *shape), dtype=dtype)
                        for name, (shape, dtype) in self._layout.items()}

    @property
    def capacity(self) -> int:
        return next(iter(self._arrays.values())).shape[0]

    def reserve(self, extra: int) -> None:
        need = self.m + extra
        capacity = self.capacity
        if need <= capacity:
            return
        while capacity < need:
            capacity *= 2
        for name, (shape, dtype) in self._layout.items():
            grown = np.empty((capacity, *shape), dtype=dtype)
            grown[: self.m] = self._arrays[name][: self.m]
            self._arrays[name] = grown

    def append(self, columns: dict[str, np.ndarray]) -> slice:
        """Write every column's rows at the end (all columns must be given, equal lengths)."""
        k = next(iter(columns.values())).shape[0]
        self.reserve(k)
        start, stop = self.m, self.m + k
        for name in self._layout:
            self._arrays[name][start:stop] = columns[name]
        self.m = stop
        return slice(start, stop)

    def live(self, name: str) -> np.ndarray:
        """A view of the live rows of one column (read-only use)."""
        return self._arrays[name][: self.m]

    def compact(self, keep: np.ndarray) -> None:
        """Keep the rows where ``keep`` (a boolean mask over the live rows) is True, in order."""
        kept = int(np.count_nonzero(keep))
        for arr in self._arrays.values():
            arr[:kept] = arr[: self.m][keep]
        self.m = kept

    def truncate(self, m: int) -> None:
        self.m = min(self.m, int(m))
