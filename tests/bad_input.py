"""Shared by the bad-input tests (tests/envs/test_bad_input.py, tests/sim/test_bad_input.py).

Issue #13 §5: every public argument, given a wrong type or an out-of-range value, raises
``TypeError`` (wrong type) or ``ValueError`` (out of range, NaN/inf, wrong shape) whose message
names the argument and the allowed values; valid NumPy scalars are accepted.

The tables are keyed by argument name and checked against the real signatures
(``dataclasses.fields`` / ``inspect.signature``) by :func:`check_table`: an argument added later
without an entry fails the test that checks its table. Wrong-type errors are
``cloth_env.sim._validate.ArgumentTypeError``, a ``TypeError`` that is also a ``ValueError`` (the
CLI scripts report bad input by catching ``ValueError``).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from typing import Any, NamedTuple

import numpy as np
import pytest

from cloth_env.sim import build_grid_cloth
from cloth_env.sim._validate import ArgumentTypeError

NAN, INF = math.nan, math.inf
T, V = TypeError, ValueError


class Bad(NamedTuple):
    value: Any
    exc: type  # T: wrong type, V: right type, value out of range
    extra: dict | None = None  # other arguments the case needs
    name: str | None = None  # text the message must contain, if not the argument's name


def _expand(table: dict[str, list]) -> list[tuple[str, Bad]]:
    return [(name, Bad(*b) if not isinstance(b, Bad) else b) for name, bads in table.items() for b in bads]


def _ids(cases) -> list[str]:
    return [f"{name}={b.value!r:.30}" for name, b in cases]


def assert_raises_naming(exc: type, name: str, fn, *args, **kwargs) -> None:
    """``fn`` raises ``exc`` and its message names ``name`` and what is allowed."""
    with pytest.raises((TypeError, ValueError)) as info:
        fn(*args, **kwargs)
    e = info.value
    assert isinstance(e, exc), f"{type(e).__name__} instead of {exc.__name__}: {e}"
    if exc is V:  # out of range is a plain ValueError; only wrong types are TypeErrors
        assert not isinstance(e, TypeError), f"a wrong value raised a TypeError: {e}"
    else:
        assert isinstance(e, ArgumentTypeError) or not isinstance(e, ValueError), e
    msg = str(e)
    assert name in msg, f"message does not name {name!r}: {msg}"
    assert any(w in msg for w in ("must", "allowed", "need", "use")), f"message does not say what is allowed: {msg}"


# Reusable rows. A number field gets a string, a bool and None (wrong types) and the values its range
# excludes; a count also gets an integral float (a count is an int).
def _positive(none_ok=False, inf_ok=False):
    return ([("0.5", T), (True, T), (np.bool_(True), T), (1 + 2j, T), ([0.5], T)] + ([] if none_ok else [(None, T)])
            + [(0.0, V), (-1.0, V), (NAN, V)] + ([] if inf_ok else [(INF, V)]))


def _non_negative(none_ok=False, inf_ok=False):
    return ([("0.5", T), (True, T), ([0.5], T)] + ([] if none_ok else [(None, T)])
            + [(-1e-3, V), (NAN, V), (-INF, V)] + ([] if inf_ok else [(INF, V)]))


def _count(lo, hi=None, none_ok=False):
    rows = [("3", T), (float(lo + 1), T), (True, T), (np.float64(lo + 1), T)] + ([] if none_ok else [(None, T)])
    return rows + [(lo - 1, V)] + ([] if hi is None else [(hi + 1, V)])


def _vec3(none_ok=False):
    return ([("abc", T), ({"x": 1.0}, T), ((1.0, "a", 2.0), T), ((True, 0.0, 0.0), T), (np.zeros(3, object), T)]
            + ([] if none_ok else [(None, T)]) + [((0.0, 0.0), V), (0.5, V), ((0.0, NAN, 0.0), V), ((INF, 0, 0), V)])


def _flag(none_ok=False):
    return [(1, T), (0, T), ("yes", T), (np.float64(1.0), T)] + ([] if none_ok else [(None, T)])


def _choice(bad_name):
    return [(3, T), (None, T), ([bad_name], T), (bad_name, V)]


def _model():
    return build_grid_cloth(rows=6, cols=6)


def _params(fn) -> set[str]:
    return {p.name for p in inspect.signature(fn).parameters.values()
            if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL) and p.name != "self"}


def _init_fields(cls) -> set[str]:
    return {f.name for f in dataclasses.fields(cls) if f.init}


def check_table(what: str, names: set[str], table: dict, no_range: set[str], where: str) -> None:
    """``table`` (in the test file ``where``) has wrong-type cases for every argument of ``names``
    and out-of-range ones for those not in ``no_range``, and no entry for arguments that are gone."""
    missing, stale = sorted(names - set(table)), sorted(set(table) - names)
    assert not missing, f"{what}: add bad values for the new argument(s) {missing} to {where}"
    assert not stale, f"{what}: the table has entries for arguments that no longer exist: {stale}"
    for name, bad in _expand(table):
        assert bad.exc in (T, V), (name, bad)
    for name in names:
        kinds = {Bad(*b).exc if not isinstance(b, Bad) else b.exc for b in table[name]}
        assert T in kinds, f"{what}.{name}: no wrong-type case"
        assert V in kinds or name in no_range, f"{what}.{name}: no out-of-range case"
