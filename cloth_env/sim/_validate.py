"""Argument checks shared by the public constructors. Every error names the argument and range."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def positive(name: str, value: Any, *, allow_inf: bool = False) -> float:
    v = real(name, value, allow_inf=allow_inf)
    if not v > 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def non_negative(name: str, value: Any, *, allow_inf: bool = False) -> float:
    v = real(name, value, allow_inf=allow_inf)
    if v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def real(name: str, value: Any, *, allow_inf: bool = False) -> float:
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def in_range(name: str, value: Any, lo: float, hi: float) -> float:
    v = real(name, value)
    if not lo <= v <= hi:
        raise ValueError(f"{name} must be in [{lo}, {hi}], got {value!r}")
    return v


def integer(name: str, value: Any, lo: int, hi: int | None = None) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    v = int(value)
    if v < lo or (hi is not None and v > hi):
        upper = "inf" if hi is None else hi
        raise ValueError(f"{name} must be an integer in [{lo}, {upper}], got {value!r}")
    return v


def vector(name: str, value: Any, size: int = 3) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of {size} real numbers, got {value!r}") from None
    if a.shape != (size,):
        raise ValueError(f"{name} must have {size} components, got shape {np.shape(value)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return a


def unit_vector(name: str, value: Any) -> np.ndarray:
    a = vector(name, value)
    n = float(np.linalg.norm(a))
    if n < 1e-12:
        raise ValueError(f"{name} must be a non-zero vector, got {value!r}")
    return a / n


def finite_array(name: str, value: Any, shape: tuple[int, ...] | None = None) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if shape is not None and a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must contain only finite values (no NaN/inf)")
    return a
