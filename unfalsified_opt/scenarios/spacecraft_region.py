"""Exact membership of a grid of controllers in the spacecraft's unfalsified set (the region
figures), by rows in blocks and only for the points still inside.

The figure's first version formed every (row, point) value at once: 57,000 rows × 400 points
per block, 180 MB per product, 22 s for one panel at the end of the default run. A point that
a block of rows excludes needs no later block, and most points leave after the first blocks,
so here each block is evaluated on the survivors only.
"""

from __future__ import annotations

import numpy as np

ROW_BLOCK = 2048
POINT_BLOCK = 512
"""Default rows × points per product: 8 MB of values for the max over rows."""


def region_mask(S, theta1: np.ndarray, theta2: np.ndarray, until: float, *,
                row_block: int = ROW_BLOCK, point_block: int = POINT_BLOCK) -> np.ndarray:
    """Exact membership on the grid ``theta1`` × ``theta2`` (``indexing="ij"``), from every
    stored row stamped at or before ``until``: inside the box and φ̃ᵀQ̂φ̃ ≤ 0 for each row,
    φ̃ = ((θ − o)/d, 1) (``S.to_coordinates``). Each value is the same 9-term sum
    Σᵢⱼ Q̂ᵢⱼ φ̃ᵢ φ̃ⱼ the figure's first version formed, as one matrix product per block."""
    rows = S.rows()
    keep = rows.t <= until
    flat = rows.Q[keep].reshape(int(np.count_nonzero(keep)), -1)
    T1, T2 = np.meshgrid(theta1, theta2, indexing="ij")
    points = np.stack([T1.ravel(), T2.ravel()], axis=1)
    phi = np.hstack([S.to_coordinates(points), np.ones((T1.size, 1))])
    in_box = np.flatnonzero(np.all((points >= S.lower) & (points <= S.upper), axis=1))
    inside = np.zeros(T1.size, dtype=bool)
    for first in range(0, in_box.size, point_block):
        alive = in_box[first:first + point_block]
        for start in range(0, flat.shape[0], row_block):
            if alive.size == 0:
                break
            outer = np.einsum("pi,pj->ijp", phi[alive], phi[alive]).reshape(9, -1)
            alive = alive[np.max(flat[start:start + row_block] @ outer, axis=0) <= 0.0]
        inside[alive] = True
    return inside.reshape(T1.shape)
