"""Input checks shared by the sets; each raises InvalidInputError saying what to fix."""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidInputError


def real_array(value, name: str) -> np.ndarray:
    """``value`` as a float array; complex or non-numeric input is refused (NumPy
    would silently drop an imaginary part)."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numeric: {exc}") from exc
    if raw.dtype.kind == "c":
        raise InvalidInputError(f"{name} must be real, got a complex array")
    if raw.dtype.kind not in "biuf":
        if raw.dtype.kind == "O" and any(isinstance(v, complex) for v in raw.ravel().tolist()):
            raise InvalidInputError(f"{name} must be real, got complex entries")
        try:
            return raw.astype(float)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"{name} must be numeric: {exc}") from exc
    return raw.astype(float, copy=False)


def finite_vector(value, name: str, length: int | None = None) -> np.ndarray:
    arr = real_array(value, name)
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
    arr = real_array(value, name)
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
    if isinstance(value, float | int) and not isinstance(value, bool):
        try:
            number = float(value)  # a Python int beyond 1e308 overflows here, not later
        except OverflowError as exc:
            raise InvalidInputError(f"{name} is too large: {exc}") from exc
        if np.isfinite(number):
            return np.full(m, number)
    arr = finite_vector(value, name)
    if arr.shape[0] == 1 and m != 1:
        return np.full(m, arr[0])
    if arr.shape[0] != m:
        raise InvalidInputError(f"{name} must be a scalar or have length {m}, got {arr.shape[0]}")
    return arr


def theta_vector(theta, n: int) -> np.ndarray:
    """A finite float vector of length n. A float64 array of that shape (what the loop and the
    selections pass) is checked in one step and returned as it is, as ``finite_vector`` would
    (it converts nothing there); anything else gets its full check and messages."""
    if (type(theta) is np.ndarray and theta.dtype == np.float64 and theta.shape == (n,)
            and all(map(math.isfinite, theta.tolist()))):  # n entries: faster than NumPy's
        return theta
    return finite_vector(theta, "theta", length=n)


def time_stamps(t, m: int) -> np.ndarray:
    """One time stamp per row: ``None`` (NaN: unstamped), a scalar, or a length-m array."""
    if t is None:
        return np.full(m, np.nan)
    return per_row(t, "t", m)


TAG_LIMIT = 2**53
"""Tags are stored as int64 and may pass through float arithmetic: |tag| must stay below 2⁵³,
where every integer is exact (a tag of 2⁷⁰ was silently wrapped to −2⁶³)."""


def integer_tags(tag, m: int) -> np.ndarray:
    """One integer tag per row: ``None`` (−1), an integer, or a length-m integer array."""
    if tag is None:
        return np.full(m, -1, dtype=np.int64)
    if isinstance(tag, np.ndarray) and tag.dtype.kind in "iu" and tag.shape == (m,):
        if m and not int(np.max(np.abs(tag.astype(float)))) < TAG_LIMIT:
            raise InvalidInputError(f"tag must hold integers below 2**53 in magnitude, got "
                                    f"{tag[np.argmax(np.abs(tag.astype(float)))]!r}")
        return tag.astype(np.int64)
    arr = per_row(tag, "tag", m)
    if (arr != np.round(arr)).any():
        raise InvalidInputError("tag must hold integers")
    if m and not np.max(np.abs(arr)) < TAG_LIMIT:
        raise InvalidInputError(f"tag must hold integers below 2**53 in magnitude, got "
                                f"{arr[np.argmax(np.abs(arr))]:.17g}")
    return arr.astype(np.int64)


def point(theta, n: int) -> np.ndarray:
    """``theta_vector`` with a fast path for what the loop passes at every sample (a float64
    array of the right length, already checked when it was selected)."""
    if isinstance(theta, np.ndarray) and theta.dtype == np.float64 and theta.shape == (n,):
        return theta
    return theta_vector(theta, n)


def row_capacity(value) -> int:
    """A positive integer number of rows to preallocate."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise InvalidInputError(f"capacity must be a positive integer number of rows, "
                                f"got {value!r}")
    return int(value)


_LARGEST = float(np.finfo(float).max)


def tolerance(value, name: str = "tol") -> float:
    """A finite, non-negative real number (a tolerance, a margin). A Python float, what every
    event passes, is decided in one step."""
    if type(value) is float and 0.0 <= value <= _LARGEST:
        return value
    return checked_tolerance(value, name)


def checked_tolerance(value, name: str = "tol") -> float:
    """``tolerance`` for any input: the full check and its messages."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InvalidInputError(f"{name} must be a non-negative number, got {value!r}")
    value = float(value)
    if not (np.isfinite(value) and value >= 0):
        raise InvalidInputError(f"{name} must be finite and non-negative, got {value!r}")
    return value


def finite_number(value, name: str, error: type[Exception] = InvalidInputError) -> float:
    """A finite real number as a float (NumPy scalars too; booleans and text refused), else
    ``error`` (InvalidInputError or a subclass) naming ``name``."""
    if isinstance(value, bool | str | bytes):
        raise error(f"{name} must be a number, got {value!r}")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise error(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value):
        raise error(f"{name} must be finite ({name} is {value})")
    return value


def time_value(value, name: str = "t") -> float:
    """A real time (±inf allowed, NaN refused)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InvalidInputError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if np.isnan(value):
        raise InvalidInputError(f"{name} must be a time, got NaN (±inf are allowed)")
    return value


def row_index(value, m: int, name: str = "row") -> int:
    """An integer in 0..m−1 (NumPy integers accepted; floats and booleans refused)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InvalidInputError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if not 0 <= value < m:
        raise InvalidInputError(f"{name} {value} out of range 0..{m - 1}")
    return value
