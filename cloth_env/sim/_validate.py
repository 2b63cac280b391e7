"""Argument checks shared by the public constructors. Every error names the argument and range.

Conventions: a value of the wrong type (a string for a number, a bool for a number, None where
None is not allowed, a non-numeric array) raises :class:`ArgumentTypeError`, a ``TypeError`` that
is also a ``ValueError`` (so callers that report bad input by catching ``ValueError``, such as the
CLI scripts, keep working); a value of the right type outside its range (or NaN/inf, or an array
of the wrong shape) raises ``ValueError``. Messages read ``"<name> must be <allowed>, got <repr>
(<type>)"``. NumPy scalars (``np.float32(0.5)``, ``np.int64(3)``) are accepted like Python numbers;
bools are not numbers here (``True`` is not a stiffness).
"""

from __future__ import annotations

import math
import numbers
import operator
from collections.abc import Mapping
from typing import Any

import numpy as np


class ArgumentTypeError(TypeError, ValueError):
    """A public argument has the wrong type (also a ``ValueError``: see the module docstring)."""


def describe(value: Any) -> str:
    """``repr`` (shortened) and type name of ``value``, for error messages."""
    r = repr(value)
    if len(r) > 80:
        r = r[:77] + "..."
    return f"{r} ({type(value).__name__})"


def _fail_type(name: str, expect: str, value: Any) -> ArgumentTypeError:
    return ArgumentTypeError(f"{name} must be {expect}, got {describe(value)}")


def _fail_value(name: str, expect: str, value: Any) -> ValueError:
    return ValueError(f"{name} must be {expect}, got {describe(value)}")


def _is_real(value: Any) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, numbers.Real):  # int, float, np.integer, np.floating, Fraction
        return True
    return isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf"


def _or_none(expect: str, none: bool) -> str:
    return f"None or {expect}" if none else expect


def real(name: str, value: Any, *, allow_inf: bool = False, none: bool = False,
         expect: str | None = None) -> float | None:
    """``value`` as a float; rejects bools, strings, None (unless ``none``), NaN and (unless
    ``allow_inf``) ±inf. ``expect`` overrides the allowed-values part of the message."""
    if none and value is None:
        return None
    expect = _or_none(expect or ("a real number (inf allowed)" if allow_inf else "a finite real number"), none)
    if not _is_real(value):
        raise _fail_type(name, expect, value)
    try:
        v = float(value)
    except OverflowError:  # an int beyond the float range
        raise _fail_value(name, expect, value) from None
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise _fail_value(name, expect, value)
    return v


def positive(name: str, value: Any, *, allow_inf: bool = False, none: bool = False) -> float | None:
    expect = "a real number > 0 (inf allowed)" if allow_inf else "a finite real number > 0"
    v = real(name, value, allow_inf=allow_inf, none=none, expect=expect)
    if v is not None and not v > 0.0:
        raise _fail_value(name, _or_none(expect, none), value)
    return v


def non_negative(name: str, value: Any, *, allow_inf: bool = False, none: bool = False) -> float | None:
    expect = "a real number >= 0 (inf allowed)" if allow_inf else "a finite real number >= 0"
    v = real(name, value, allow_inf=allow_inf, none=none, expect=expect)
    if v is not None and v < 0.0:
        raise _fail_value(name, _or_none(expect, none), value)
    if v == 0.0:
        # -0.0 is a valid 0 but not to NumPy's samplers (uniform(-a, a) has high - low = -0.0,
        # normal(0, -0.0) a negative scale): normalise it. Every other value keeps its bits.
        v = 0.0
    return v


def in_range(name: str, value: Any, lo: float, hi: float, *, none: bool = False) -> float | None:
    expect = f"a real number in [{lo}, {hi}]"
    v = real(name, value, none=none, expect=expect)
    if v is not None and not lo <= v <= hi:
        raise _fail_value(name, _or_none(expect, none), value)
    return v


def integer(name: str, value: Any, lo: int, hi: int | None = None, *, none: bool = False) -> int | None:
    """``value`` as an int in [lo, hi]; accepts Python and NumPy integers, rejects bools and floats
    (even integral ones: a count is not a measurement)."""
    if none and value is None:
        return None
    expect = _or_none(f"an int in [{lo}, {hi}]" if hi is not None else f"an int >= {lo}", none)
    if isinstance(value, (bool, np.bool_)):
        raise _fail_type(name, expect, value)
    try:
        v = operator.index(value)  # int, np.integer, 0-d integer arrays
    except TypeError:
        raise _fail_type(name, expect, value) from None
    if v < lo or (hi is not None and v > hi):
        raise _fail_value(name, expect, value)
    return v


def boolean(name: str, value: Any, *, none: bool = False) -> bool | None:
    """``value`` as a bool; only ``True``/``False`` (or ``np.bool_``), not 0/1 or strings."""
    if none and value is None:
        return None
    if not isinstance(value, (bool, np.bool_)):
        raise _fail_type(name, _or_none("True or False", none), value)
    return bool(value)


def choice(name: str, value: Any, options, *, none: bool = False):
    """``value`` if it is one of ``options`` (strings), else a ``ValueError`` listing them."""
    if none and value is None:
        return None
    options = list(options)
    expect = _or_none(f"one of {options}", none)
    if not isinstance(value, str):
        raise _fail_type(name, expect, value)
    if value not in options:
        raise _fail_value(name, expect, value)
    return value


class Choices(list):
    """The allowed strings of argument ``name``, as a list whose ``in`` test raises
    :class:`ArgumentTypeError` for a value that is neither a string nor None.

    For ``metadata["render_modes"]``: ``gymnasium.make`` tests ``render_mode not in
    env_creator.metadata["render_modes"]`` before it calls the entry point (and then
    ``render_mode.endswith(...)``, an ``AttributeError`` for ``render_mode=3``), so this test is
    the first of this package's code a bad ``render_mode`` meets. For strings and None it is a
    plain list's ``in``."""

    def __init__(self, name: str, options) -> None:
        super().__init__(options)
        self.name = name

    def __contains__(self, value: Any) -> bool:
        if value is not None and not isinstance(value, str):
            raise _fail_type(self.name, f"None or one of {list(self)}", value)
        return super().__contains__(value)


def instance(name: str, value: Any, types, expect: str, *, none: bool = False):
    """``value`` if it is an instance of ``types``; ``expect`` describes them (e.g. "a Scene")."""
    if none and value is None:
        return None
    if not isinstance(value, types):
        raise _fail_type(name, _or_none(expect, none), value)
    return value


def mapping(name: str, value: Any, expect: str = "a dict", *, none: bool = False) -> dict | None:
    """A shallow ``dict`` copy of a mapping ``value``."""
    if none and value is None:
        return None
    if not isinstance(value, Mapping):
        raise _fail_type(name, _or_none(expect, none), value)
    return dict(value)


def _numeric(name: str, value: Any, expect: str) -> np.ndarray:
    """``value`` as a NumPy array of ints or floats (no copy if it already is one); strings,
    None, dicts, bools and object arrays raise :class:`ArgumentTypeError`."""
    if value is None or isinstance(value, (str, bytes, Mapping, set, frozenset)):
        raise _fail_type(name, expect, value)
    if isinstance(value, (list, tuple)) and any(isinstance(e, (bool, np.bool_, str, bytes)) for e in value):
        raise _fail_type(name, expect, value)
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        raise _fail_type(name, expect, value) from None
    if a.dtype.kind not in "iuf":
        raise _fail_type(name, expect, value)
    return a


def vector(name: str, value: Any, size: int = 3, *, none: bool = False) -> np.ndarray | None:
    """``value`` as a float64 array of ``size`` finite components."""
    if none and value is None:
        return None
    expect = _or_none(f"a sequence of {size} finite real numbers", none)
    a = _numeric(name, value, expect).astype(np.float64).reshape(-1)
    if a.shape != (size,):
        raise ValueError(f"{name} must be {expect}, got {describe(value)} with {a.size} components")
    if not np.all(np.isfinite(a)):
        raise _fail_value(name, expect, value)
    return a


def int_vector(name: str, value: Any, size: int, lo: int, hi: int, expect: str | None = None) -> tuple[int, ...]:
    """``value`` as a tuple of ``size`` ints in [lo, hi] (Python or NumPy ints, not floats)."""
    expect = expect or f"a sequence of {size} ints in [{lo}, {hi}]"
    a = _numeric(name, value, expect)
    if a.dtype.kind not in "iu":
        raise _fail_type(name, expect, value)
    a = a.reshape(-1)
    if a.size != size or np.any(a < lo) or np.any(a > hi):
        raise _fail_value(name, expect, value)
    return tuple(int(v) for v in a)


def bool_array(name: str, value: Any, shape: tuple[int, ...], expect: str | None = None) -> np.ndarray:
    """``value`` as a NumPy bool array of ``shape`` (bools only, not 0/1)."""
    expect = expect or f"a bool array of shape {shape}"
    try:
        a = None if isinstance(value, (str, bytes, Mapping)) else np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        a = None
    if a is None or a.dtype != np.bool_:
        raise _fail_type(name, expect, value)
    if a.shape != tuple(shape):
        raise ValueError(f"{name} must be {expect}, got shape {a.shape}")
    return a


def unit_vector(name: str, value: Any) -> np.ndarray:
    a = vector(name, value)
    n = float(np.linalg.norm(a))
    if n < 1e-12:
        raise _fail_value(name, "a non-zero vector of 3 finite real numbers", value)
    return a / n


def array(name: str, value: Any, shape: tuple[int, ...] | None = None, *, finite: bool = False,
          expect: str | None = None) -> np.ndarray:
    """``value`` as a float64 array (no copy if it already is one) of ``shape`` (if given);
    ``finite``: no NaN/inf either."""
    if expect is None:
        what = "array" if shape is None else f"array of shape {shape}"
        expect = f"a {'finite ' if finite else ''}real {what}"
    a = np.asarray(_numeric(name, value, expect), dtype=np.float64)
    if shape is not None and a.shape != tuple(shape):
        raise ValueError(f"{name} must be {expect}, got shape {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be {expect}, got non-finite values (NaN/inf)")
    return a


def finite_array(name: str, value: Any, shape: tuple[int, ...] | None = None) -> np.ndarray:
    return array(name, value, shape, finite=True)
