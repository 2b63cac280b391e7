"""Bounds on the largest frequency of a cloth, which set the explicit integrators' substeps.

Two bounds of ω_max² = λ_max(M⁻¹K) over the free particles (pins and the handle are kinematic,
so their rows are removed: Dirichlet conditions) and of the dashpot rate λ_max(M⁻¹C):

* ``"gershgorin"``: the largest row sum ``2 Σ k / m_i``. Cheap, and 1.5× too high on the default
  cloth (2 205 against a true 1 462 rad/s).
* ``"spectral"``: the largest eigenvalue of the scalar, spring-weighted graph Laplacian
  ``L = Σ_s k_s (e_i − e_j)(e_i − e_j)ᵀ`` scaled by ``M^-½`` on both sides. It bounds the
  spectrum of the real stiffness matrix in **every** configuration: a spring's Hessian is
  ``k[u uᵀ + g (I − u uᵀ)]`` with geometric factor ``g = 1 − L0/|d| < 1``, so its quadratic form
  ``k[((Δv)·u)² + g|Δv⊥|²] ≤ k|Δv|²``, i.e. ``K(x) ≤ L ⊗ I₃`` for all positions x. The same holds
  for the dashpots (``ν((Δv)·u)² ≤ ν|Δv|²``). During an episode the bound can only get looser:
  a torn spring subtracts a positive semi-definite term from L, and contacts are projections
  (they set positions and velocities; they add no stiffness).

The spectral bound takes a dense symmetric eigen-solve of an ``n_free × n_free`` matrix (≈10 ms
for a 16×16 cloth); above :data:`DENSE_LIMIT` free particles it falls back to Gershgorin. Results
are cached per model and per distinct cloth (material scales), because the vector env builds
reset solvers and re-parameterises cloths on every reset.
"""

from __future__ import annotations

import weakref

import numpy as np
from threadpoolctl import ThreadpoolController

from .model import FAMILIES, ClothModel

BOUNDS = ("gershgorin", "spectral")
DENSE_LIMIT = 2500  # free particles: above it the O(n³) eigen-solve costs seconds
# model → (stiffness Laplacians, dashpot Laplacians, {scales bytes: (ω_max, dashpot rate)}).
# Models are immutable and hash by identity, so the cache dies with its model.
_CACHE: "weakref.WeakKeyDictionary[ClothModel, tuple]" = weakref.WeakKeyDictionary()


def _scaled_family_laplacians(model: ClothModel, per_spring: np.ndarray) -> np.ndarray:
    """``(n_families, n_free, n_free)``: ``M^-½ L_f M^-½`` of each family's springs, kinematic
    particles removed."""
    free = model.inv_mass > 0
    idx = np.full(model.n_particles, -1)
    idx[free] = np.arange(int(free.sum()))
    nf = int(free.sum())
    out = np.zeros((len(FAMILIES), nf, nf))
    i, j = idx[model.springs[:, 0]], idx[model.springs[:, 1]]
    for f in range(len(FAMILIES)):
        sel = model.family == f
        a, b, w = i[sel], j[sel], per_spring[sel]
        for p in (a, b):  # diagonal: each end that is free
            np.add.at(out[f], (p[p >= 0], p[p >= 0]), w[p >= 0])
        both = (a >= 0) & (b >= 0)  # off-diagonal: springs between two free particles
        np.add.at(out[f], (a[both], b[both]), -w[both])
        np.add.at(out[f], (b[both], a[both]), -w[both])
    s = np.sqrt(model.inv_mass[free])
    return out * s[None, :, None] * s[None, None, :]


_BLAS: list[ThreadpoolController] = []  # made on first use: it scans the loaded libraries once


def _largest(a: np.ndarray) -> float:
    # One BLAS thread: for these small dense problems (n ≈ 254) OpenBLAS's threads only wait for
    # each other, and on a loaded 2-core machine a call took 2.4 s with them against 40 ms without
    # (measured on 50 ClothDrag-v2 training cloths); the env computes one per new scene. One
    # controller for every call: `threadpool_limits(...)` rescans the process's libraries each
    # time (≈ 2 ms, a third of a call).
    if not a.size:
        return 0.0
    if not _BLAS:
        _BLAS.append(ThreadpoolController())
    with _BLAS[0].limit(limits=1, user_api="blas"):
        return float(np.linalg.eigvalsh(a)[-1])


def spectral_bounds(model: ClothModel, drag: float | None, stiffness_scale: np.ndarray,
                    damping_scale: np.ndarray, mass_scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per cloth (rows of the scale arrays, shapes ``(b, n_families)`` and ``(b,)``): the spectral
    bounds ω_max (rad/s) and damping rate (1/s, dashpots plus the medium ``drag``)."""
    b = mass_scale.shape[0]
    drag = float(drag or 0.0)
    nf = int(np.count_nonzero(model.inv_mass > 0))
    if nf == 0:
        return np.zeros(b), np.full(b, drag)
    if nf > DENSE_LIMIT:
        from .params import ClothParams, cloth_bounds
        return cloth_bounds(model, drag, ClothParams(stiffness_scale, damping_scale, mass_scale))
    if model not in _CACHE:
        _CACHE[model] = (_scaled_family_laplacians(model, model.stiffness),
                         _scaled_family_laplacians(model, model.damping), {})
    lk, lc, seen = _CACHE[model]
    omega, c = np.empty(b), np.empty(b)
    for r in range(b):
        key = np.concatenate([stiffness_scale[r], damping_scale[r], mass_scale[r:r + 1]]).astype(float).tobytes()
        if key not in seen:
            w2 = _largest(np.tensordot(stiffness_scale[r], lk, 1)) / mass_scale[r]
            cr = _largest(np.tensordot(damping_scale[r], lc, 1)) / mass_scale[r]
            seen[key] = (float(np.sqrt(max(w2, 0.0))), max(cr, 0.0))
        omega[r], c[r] = seen[key]
    return omega, c + drag


def model_bounds(model: ClothModel, drag: float | None, bound: str) -> tuple[float, float]:
    """ω_max (rad/s) and damping rate (1/s, with ``drag``) of the unscaled cloth."""
    if bound == "gershgorin":
        return model.omega_max(), model.damping_rate_max() + float(drag or 0.0)
    ones = np.ones((1, len(FAMILIES)))
    w, c = spectral_bounds(model, drag, ones, ones, np.ones(1))
    return float(w[0]), float(c[0])
