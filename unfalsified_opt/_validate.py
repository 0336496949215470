"""Input checks shared by the sets; each raises InvalidInputError saying what to fix."""

from __future__ import annotations

import numpy as np

from .errors import InvalidInputError


def finite_vector(value, name: str, length: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numeric: {exc}") from exc
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise InvalidInputError(f"{name} must be a 1-D array, got shape {arr.shape}")
    if length is not None and arr.shape[0] != length:
        raise InvalidInputError(f"{name} must have length {length}, got {arr.shape[0]}")
    if not np.isfinite(arr).all():
        raise InvalidInputError(f"{name} contains NaN or inf at positions "
                                f"{np.flatnonzero(~np.isfinite(arr))[:5].tolist()}")
    return arr


def finite_matrix(value, name: str, n_columns: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numeric: {exc}") from exc
    if arr.ndim == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[1] != n_columns:
        raise InvalidInputError(
            f"{name} must have shape (m, {n_columns}) for a {n_columns}-parameter set, "
            f"got {arr.shape}"
        )
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[:5].tolist()
        raise InvalidInputError(f"{name} contains NaN or inf at (row, column) {bad}")
    return arr


def per_row(value, name: str, m: int, default: float | None = None) -> np.ndarray:
    """A scalar broadcast to m rows, or an array of length m; finite."""
    if value is None:
        if default is None:
            raise InvalidInputError(f"{name} is required")
        return np.full(m, default)
    if isinstance(value, float | int) and np.isfinite(value):
        return np.full(m, float(value))
    arr = finite_vector(value, name)
    if arr.shape[0] == 1 and m != 1:
        return np.full(m, arr[0])
    if arr.shape[0] != m:
        raise InvalidInputError(f"{name} must be a scalar or have length {m}, got {arr.shape[0]}")
    return arr


def theta_vector(theta, n: int) -> np.ndarray:
    return finite_vector(theta, "theta", length=n)


def time_stamps(t, m: int) -> np.ndarray:
    """One time stamp per row: ``None`` (NaN: unstamped), a scalar, or a length-m array."""
    if t is None:
        return np.full(m, np.nan)
    return per_row(t, "t", m)


def integer_tags(tag, m: int) -> np.ndarray:
    """One integer tag per row: ``None`` (−1), an integer, or a length-m integer array."""
    if tag is None:
        return np.full(m, -1, dtype=np.int64)
    if isinstance(tag, np.ndarray) and tag.dtype.kind in "iu" and tag.shape == (m,):
        return tag
    arr = per_row(tag, "tag", m)
    if (arr != np.round(arr)).any():
        raise InvalidInputError("tag must hold integers")
    return arr.astype(np.int64)
