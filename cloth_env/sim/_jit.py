"""JIT flags in one place.

Every kernel is compiled through these decorators, so caching, fastmath and threading are
decided here and nowhere else. ``cache=True`` freezes module globals as constants, so kernels
take every parameter as an argument.
"""

from __future__ import annotations

import numba

# fastmath stays off: the kernels are checked against NumPy references to 1e-12 and must not
# reassociate sums; vectorisation comes from prange's no-alias information instead.
_FLAGS = dict(cache=True, fastmath=False, nogil=True, error_model="numpy", boundscheck=False)

njit = numba.njit(**_FLAGS)
"""Serial kernel or device helper (inlined into its callers by LLVM)."""

njit_parallel = numba.njit(parallel=True, **_FLAGS)
"""Kernel whose outer loop is a ``prange``: parallel over threads and marked no-alias."""

prange = numba.prange
