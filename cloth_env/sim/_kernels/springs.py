"""Spring forces (the report's formula) and tearing, one pass over springs."""

from __future__ import annotations

import math

from .._jit import njit_parallel, prange


@njit_parallel
def spring_forces(x, v, alive, si, sj, rest, k, nu, fs, max_force, max_strain):
    """Write into ``fs[s]`` the force spring ``s`` exerts on its first particle ``si[s]``.

    ``F = (k (|d| - L0) + ν (v_b - v_a)·u) u`` with ``d = x_b - x_a``, ``u = d/|d|``; the second
    particle gets ``-F``. ``alive`` (1.0/0.0) multiplies the force. With ``max_force`` or
    ``max_strain`` given (not None), a live spring whose |F| or strain exceeds it is torn: its
    ``alive`` becomes 0.0 and it exerts no force from this substep on.
    """
    for s in prange(si.shape[0]):
        a = si[s]
        b = sj[s]
        dx = x[b, 0] - x[a, 0]
        dy = x[b, 1] - x[a, 1]
        dz = x[b, 2] - x[a, 2]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        # Coincident particles have no direction: u = 0 gives zero force instead of NaN.
        inv = 1.0 / length if length > 1e-12 else 0.0
        ux = dx * inv
        uy = dy * inv
        uz = dz * inv
        dvu = (v[b, 0] - v[a, 0]) * ux + (v[b, 1] - v[a, 1]) * uy + (v[b, 2] - v[a, 2]) * uz
        f = (k[s] * (length - rest[s]) + nu[s] * dvu) * alive[s]
        if max_force is not None:
            if abs(f) > max_force:
                alive[s] = 0.0
                f = 0.0
        if max_strain is not None:
            if alive[s] > 0.0 and length - rest[s] > max_strain * rest[s]:
                alive[s] = 0.0
                f = 0.0
        fs[s, 0] = f * ux
        fs[s, 1] = f * uy
        fs[s, 2] = f * uz
