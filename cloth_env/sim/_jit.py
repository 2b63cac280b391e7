"""JIT flags in one place.

Every kernel is compiled through these decorators, so caching, fastmath and threading are
decided here and nowhere else. ``cache=True`` freezes module globals as constants, so kernels
take every parameter as an argument.
"""

from __future__ import annotations

import numba
import numpy as np
from numba.core import types
from numba.core.compiler import CompilerBase, DefaultPassBuilder
from numba.core.compiler_machinery import AnalysisPass, register_pass
from numba.core.typed_passes import IRLegalization
from numba.extending import overload

# fastmath stays off: the kernels are checked against NumPy references to 1e-12 and must not
# reassociate sums; vectorisation comes from prange's no-alias information instead.
_FLAGS = dict(cache=True, fastmath=False, nogil=True, error_model="numpy", boundscheck=False)

njit = numba.njit(**_FLAGS)
"""Serial kernel or device helper (inlined into its callers by LLVM)."""

njit_inline = numba.njit(forceinline=True, **_FLAGS)
"""Device helper that LLVM must inline: a call left inside a loop keeps the loop scalar."""

njit_parallel = numba.njit(parallel=True, **_FLAGS)
"""Kernel whose outer loop is a ``prange``: parallel over threads and marked no-alias."""

prange = numba.prange

# Serial drivers call parallel kernels. Loaded from the cache, such a driver does not start the
# threading layer and its first parallel region segfaults; get_num_threads() starts it
# (public API, idempotent), so every module that compiles through this file is safe.
numba.get_num_threads()


@register_pass(mutates_CFG=False, analysis_only=True)
class _MarkNoAlias(AnalysisPass):
    """Mark every pointer argument ``noalias``, as Numba does for the gufunc of a ``prange``."""

    _name = "cloth_env_mark_noalias"

    def __init__(self):
        AnalysisPass.__init__(self)

    def run_pass(self, state):
        state.flags.noalias = True
        return False


class _NoAliasCompiler(CompilerBase):
    def define_pipelines(self):
        pm = DefaultPassBuilder.define_nopython_pipeline(self.state)
        pm.add_pass_after(_MarkNoAlias, IRLegalization)
        pm.finalize()
        return [pm]


# Fused multiply-add only ("contract"): one rounding instead of two, no reassociation.
_FAST = dict(_FLAGS, fastmath={"contract"})

# Kernels only ever called from other kernels: no Python/C wrappers to compile (shorter cold start).
_INTERNAL = dict(no_cpython_wrapper=True, no_cfunc_wrapper=True)

njit_noalias = numba.njit(pipeline_class=_NoAliasCompiler, **_INTERNAL, **_FAST)
"""Serial kernel whose array arguments never overlap: LLVM may then vectorise its loops without
a ``prange`` region (≈1 µs per region, ≈10 µs with 2 busy threads). Callers must pass distinct,
non-overlapping arrays; the kernels that use it only receive buffers the solver allocated."""

njit_fma = numba.njit(forceinline=True, **_INTERNAL, **_FAST)
"""Device helper of the ``njit_noalias`` kernels: same floating-point flags, always inlined (a
call left in a loop keeps it scalar; LLVM's cost model declined to inline the tearing variant)."""


def lit(ref, value):
    """``value`` as a constant of ``ref``'s float type (``ref``: a float scalar or array).

    Numba types every float literal as float64, and float64 wins in mixed arithmetic: in a
    float32 kernel ``1.0 / length`` or ``x = 0.0`` would silently promote the code to float64.
    Kernels that serve both precisions write ``lit(length, 1.0) / length`` instead; for float64
    it is the same constant as the literal (the float64 code is unchanged)."""
    return np.asarray(ref).dtype.type(value)


@overload(lit, inline="always")
def _lit(ref, value):
    ty = ref.dtype if isinstance(ref, types.Array) else ref
    if isinstance(ty, types.Float):
        return lambda ref, value: ty(value)
    return None
