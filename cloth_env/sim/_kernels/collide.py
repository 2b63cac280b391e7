"""Collision response for one particle against every collider of the scene.

A collider kind that the scene lacks is passed as None and compiled out.
Packed rows (see ``colliders.py``): plane ``[nx ny nz offset mu]``, sphere ``[cx cy cz r mu]``,
capsule ``[ax ay az bx by bz r mu]``, box ``[cx cy cz hx hy hz mu]``; ``mu < 0`` means stick.

Per-cloth colliders (:class:`~cloth_env.sim.ClothParams`): each collider is then a 2-D array
``(batch, width)`` instead of one row, and cloth ``b`` reads its row ``[b]``. The choice is made
per type at compile time (:func:`cloth_row`), so shared colliders compile to the same code as
before and per-cloth ones only add a loop-invariant row offset.
"""

from __future__ import annotations

import math

import numpy as np
from numba.core import types
from numba.extending import overload

from .._jit import lit, njit_inline, njit_parallel, prange


def cloth_row(rows, b):
    """Row of cloth ``b``: ``rows[b]`` for a per-cloth ``(batch, width)`` array, else ``rows``
    itself (one row shared by every cloth). Resolved on the argument's type when compiled."""
    return rows[b] if np.ndim(rows) == 2 else rows


@overload(cloth_row, inline="always")
def _cloth_row(rows, b):
    if isinstance(rows, types.Array) and rows.ndim == 2:
        return lambda rows, b: rows[b]
    return lambda rows, b: rows


# The contact code is written as selects on values computed unconditionally, not as branches:
# AVX-512 vectorises branches through masks, but on AVX2 LLVM left the branchy version of the
# particle loop scalar (3–4× the spring-substep cost of the loop without colliders). Every
# select keeps the branchy code's result bit for bit, so the NumPy references still hold.
@njit_inline
def _contact(px, py, pz, vx, vy, vz, nx, ny, nz, phi, mu):
    """Project a particle at signed distance ``phi < 0`` onto the surface with outward normal n,
    remove the inward normal velocity and apply Coulomb friction to the tangential part."""
    zero = lit(px, 0.0)  # constants in the particle's precision (float32 kernels stay float32)
    one = lit(px, 1.0)
    px -= phi * nx
    py -= phi * ny
    pz -= phi * nz
    vn = vx * nx + vy * ny + vz * nz
    inward = vn < zero
    tx = vx - vn * nx
    ty = vy - vn * ny
    tz = vz - vn * nz
    vt = math.sqrt(tx * tx + ty * ty + tz * tz)
    scale = one - mu * (-vn) / vt  # (vt = 0: not used, see below)
    scale = zero if scale < zero else scale
    slides = vt > zero
    stick = mu < zero
    # inward: stick → 0; sliding → t·scale; at rest tangentially → t.
    wx = zero if stick else (tx * scale if slides else tx)
    wy = zero if stick else (ty * scale if slides else ty)
    wz = zero if stick else (tz * scale if slides else tz)
    return (px, py, pz, wx if inward else vx, wy if inward else vy, wz if inward else vz)


@njit_inline
def _select(hit, a, b):
    """``a`` where ``hit`` else ``b``, for the 6-tuples (x, y, z, vx, vy, vz)."""
    return (a[0] if hit else b[0], a[1] if hit else b[1], a[2] if hit else b[2],
            a[3] if hit else b[3], a[4] if hit else b[4], a[5] if hit else b[5])


@njit_inline
def _round(px, py, pz, vx, vy, vz, cx, cy, cz, r, mu):
    """Sphere of radius r around (cx, cy, cz)."""
    dx = px - cx
    dy = py - cy
    dz = pz - cz
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    apart = d > lit(d, 1e-12)
    nx = dx / d if apart else lit(d, 0.0)
    ny = dy / d if apart else lit(d, 0.0)
    nz = dz / d if apart else lit(d, 1.0)
    hit = _contact(px, py, pz, vx, vy, vz, nx, ny, nz, d - r, mu)
    return _select(d < r, hit, (px, py, pz, vx, vy, vz))


@njit_inline
def plane_contact(px, py, pz, vx, vy, vz, row):
    """One plane ``[nx ny nz offset mu]``."""
    nx = row[0]
    ny = row[1]
    nz = row[2]
    phi = nx * px + ny * py + nz * pz - row[3]
    hit = _contact(px, py, pz, vx, vy, vz, nx, ny, nz, phi, row[4])
    return _select(phi < lit(phi, 0.0), hit, (px, py, pz, vx, vy, vz))


@njit_inline
def sphere_contact(px, py, pz, vx, vy, vz, row):
    """One sphere ``[cx cy cz r mu]``."""
    return _round(px, py, pz, vx, vy, vz, row[0], row[1], row[2], row[3], row[4])


@njit_inline
def capsule_contact(px, py, pz, vx, vy, vz, row):
    """One capsule ``[ax ay az bx by bz r mu]``: a sphere around the nearest point of the segment."""
    ax = row[0]
    ay = row[1]
    az = row[2]
    abx = row[3] - ax
    aby = row[4] - ay
    abz = row[5] - az
    ab2 = abx * abx + aby * aby + abz * abz
    t = lit(ab2, 0.0)
    if ab2 > lit(ab2, 1e-24):
        t = ((px - ax) * abx + (py - ay) * aby + (pz - az) * abz) / ab2
        t = min(max(t, lit(ab2, 0.0)), lit(ab2, 1.0))
    return _round(px, py, pz, vx, vy, vz, ax + t * abx, ay + t * aby, az + t * abz, row[6], row[7])


@njit_inline
def box_contact(px, py, pz, vx, vy, vz, row):
    """One axis-aligned box ``[cx cy cz hx hy hz mu]``: a particle inside leaves through the
    nearest face (ties: x before y before z)."""
    qx = px - row[0]
    qy = py - row[1]
    qz = pz - row[2]
    ex = row[3] - abs(qx)
    ey = row[4] - abs(qy)
    ez = row[5] - abs(qz)
    zero = lit(ex, 0.0)
    one = lit(ex, 1.0)
    inside = (ex > zero) & (ey > zero) & (ez > zero)  # `&`, not `and`: no branches
    fx = (ex <= ey) & (ex <= ez)
    fy = (not fx) & (ey <= ez)
    fz = not (fx | fy)
    nx = (one if qx >= zero else -one) if fx else zero
    ny = (one if qy >= zero else -one) if fy else zero
    nz = (one if qz >= zero else -one) if fz else zero
    e = ex if fx else (ey if fy else ez)
    hit = _contact(px, py, pz, vx, vy, vz, nx, ny, nz, -e, row[6])
    return _select(inside, hit, (px, py, pz, vx, vy, vz))


@njit_inline
def collide_point(px, py, pz, vx, vy, vz, planes, spheres, capsules, boxes, b=0):
    """All colliders in order: planes, spheres, capsules, boxes, for a particle of cloth ``b``.
    Each argument is a packed array (one row per collider), a tuple of such rows, or None (kind
    absent, compiled out); per-cloth colliders: a ``(n, batch, width)`` array or a tuple of
    ``(batch, width)`` arrays (see :func:`cloth_row`)."""
    if planes is not None:
        for row in planes:
            px, py, pz, vx, vy, vz = plane_contact(px, py, pz, vx, vy, vz, cloth_row(row, b))
    if spheres is not None:
        for row in spheres:
            px, py, pz, vx, vy, vz = sphere_contact(px, py, pz, vx, vy, vz, cloth_row(row, b))
    if capsules is not None:
        for row in capsules:
            px, py, pz, vx, vy, vz = capsule_contact(px, py, pz, vx, vy, vz, cloth_row(row, b))
    if boxes is not None:
        for row in boxes:
            px, py, pz, vx, vy, vz = box_contact(px, py, pz, vx, vy, vz, cloth_row(row, b))
    return px, py, pz, vx, vy, vz


@njit_inline
def collide_particle(p, x, v, planes, spheres, capsules, boxes, cloth):
    """Resolve the contacts of particle ``p`` (of cloth ``cloth``) in place."""
    px, py, pz, vx, vy, vz = collide_point(x[p, 0], x[p, 1], x[p, 2], v[p, 0], v[p, 1], v[p, 2],
                                           planes, spheres, capsules, boxes, cloth)
    x[p, 0] = px
    x[p, 1] = py
    x[p, 2] = pz
    v[p, 0] = vx
    v[p, 1] = vy
    v[p, 2] = vz


@njit_parallel
def collide(x, v, inv_mass, planes, spheres, capsules, boxes, n_per=1):
    """Resolve contacts of every free particle in place (kinematic particles are left alone).

    Integrators that do not fuse collisions into their update call this after each substep.
    Particle ``p`` belongs to cloth ``p // n_per`` (used by per-cloth colliders only).
    """
    for p in prange(x.shape[0]):
        if inv_mass[p] > 0.0:
            collide_particle(p, x, v, planes, spheres, capsules, boxes, p // n_per)
