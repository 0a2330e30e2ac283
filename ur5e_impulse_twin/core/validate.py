"""Small checks shared by the core: finite numbers, positive values, 3-vectors."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ModelError


def finite(name: str, value: float) -> float:
    """Return ``value`` as float, or raise ModelError if it is not a finite number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a number (got {value!r})") from None
    if not math.isfinite(x):
        raise ModelError(f"{name} must be finite (got {x})")
    return x


def positive(name: str, value: float) -> float:
    """Return ``value`` if finite and > 0, else raise ModelError."""
    x = finite(name, value)
    if x <= 0.0:
        raise ModelError(f"{name} must be > 0 (got {x:g})")
    return x


def non_negative(name: str, value: float) -> float:
    """Return ``value`` if finite and >= 0, else raise ModelError."""
    x = finite(name, value)
    if x < 0.0:
        raise ModelError(f"{name} must be >= 0 (got {x:g})")
    return x


def positive_or_inf(name: str, value: float) -> float:
    """Return ``value`` if > 0 (``inf`` allowed: a fixed environment), else raise ModelError."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a number (got {value!r})") from None
    if math.isnan(x) or x <= 0.0:
        raise ModelError(f"{name} must be > 0 or inf (got {x:g})")
    return x


def vector(name: str, value: ArrayLike, size: int = 3) -> NDArray[np.float64]:
    """Return ``value`` as a finite float vector of length ``size``, else raise ModelError."""
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be {size} numbers (got {value!r})") from None
    if v.size != size:
        raise ModelError(f"{name} must have {size} values (got {v.size})")
    if not np.all(np.isfinite(v)):
        raise ModelError(f"{name} must be finite (got {v.tolist()})")
    return v


def unit_vector(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """Return ``value`` normalised to length 1, else raise ModelError for a zero vector."""
    v = vector(name, value, 3)
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ModelError(f"{name} must not be the zero vector")
    return v / n


def floats(name: str, values: Sequence[float]) -> NDArray[np.float64]:
    """Return a 1-D array of finite floats (at least one), else raise ModelError."""
    try:
        v = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be numbers (got {values!r})") from None
    if v.size == 0:
        raise ModelError(f"{name} needs at least one value")
    if not np.all(np.isfinite(v)):
        raise ModelError(f"{name} must be finite (got {v.tolist()})")
    return v
