"""Exact membership of a grid of controllers in the spacecraft's unfalsified set (the region
figures), by rows in blocks and only for the points still inside.

The figure's first version formed every (row, point) value at once: 57,000 rows × 400 points
per block, 180 MB per product, 22 s for one panel at the end of the default run. Here the
products are small blocks (in cache, and on one BLAS thread), and a point that a block of rows
excludes is not evaluated on the later blocks.
"""

from __future__ import annotations

import numpy as np

ROW_BLOCK = 64
POINT_BLOCK = 400
"""Default rows × points per product: 64 × 400 × 9 = 230,400 multiply-adds, below OpenBLAS's
2¹⁸ above which it splits a product over threads. On 2 busy cores that split made the same
products 10× slower (measured: 15 s against 1.1 s for 57,000 rows × 4,621 points)."""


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
        outer = np.einsum("pi,pj->ijp", phi[alive], phi[alive]).reshape(9, -1)
        for start in range(0, flat.shape[0], row_block):
            if alive.size == 0:
                break
            keep = np.max(flat[start:start + row_block] @ outer, axis=0) <= 0.0
            if not keep.all():
                alive, outer = alive[keep], outer[:, keep]
        inside[alive] = True
    return inside.reshape(T1.shape)
