"""Compiled task metrics of ClothDrag: one serial call over every cloth of a batch.

:mod:`cloth_env.envs.task` validates and shapes the arguments; these kernels do the per-particle
and per-spring work that NumPy did with ~20 temporaries per step. They reproduce the NumPy
formulas bit for bit (tests/envs/test_task_kernels.py checks them against tests/naive.py):

* norms as ``sqrt((a0² + a1²) + a2²)`` (``np.linalg.norm(axis=-1)``: ``add.reduce`` over 3);
* the mean over particles with NumPy's pairwise summation (``_pairwise_sum`` copies its order);
* coverage compares a dot product with a threshold. NumPy took it from BLAS (FMA, its own
  order), so a dot within ``AMBIGUOUS`` of the threshold flags the cloth and the caller redoes
  that cloth with the NumPy formula (:func:`fix_ambiguous`, plain NumPy): the booleans, hence
  the coverage, stay NumPy's exactly.

:func:`evaluate` is serial; :func:`evaluate_parallel` spreads a large batch over the threads
(the vector env uses it from 8 cloths on), with the same arithmetic per cloth. Every parameter
is an argument (``cache=True`` freezes globals).
"""

from __future__ import annotations

import math

import numpy as np

from ..sim._jit import njit, njit_inline, njit_parallel, prange

AMBIGUOUS = 1e-9  # |dot - cos(cell)| below this: BLAS's rounding could decide (error ~1e-16)
_PW_BLOCKSIZE = 128  # NumPy's pairwise-summation block (numpy/_core/src/umath/loops_utils.h.src)


@njit_inline
def _norm3(a0, a1, a2):
    return math.sqrt((a0 * a0 + a1 * a1) + a2 * a2)


@njit_inline
def _block_sum(a, lo, n):
    """NumPy's leaf of ≤ 128 values: a plain loop below 8, else 8 accumulators combined as a tree."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    end = n - n % 8
    while i < end:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit
def _pairwise_sum(a, n, stack):
    """Sum of ``a[:n]`` in NumPy's order: halves (rounded down to a multiple of 8) above 128
    values, summed left + right. Iterative on ``stack`` ((64, 3) int64): a recursive function
    does not survive Numba's on-disk cache."""
    if n <= _PW_BLOCKSIZE:
        return _block_sum(a, 0, n)
    vals = np.empty(stack.shape[0])
    top = 0
    stack[0, 0], stack[0, 1], stack[0, 2] = 0, n, 0  # (first index, count, phase)
    while True:
        m = stack[top, 1]
        if m > _PW_BLOCKSIZE:  # descend into the left half
            stack[top, 2] = 1
            half = m // 2
            half -= half % 8
            top += 1
            stack[top, 0], stack[top, 1], stack[top, 2] = stack[top - 1, 0], half, 0
            continue
        v = _block_sum(a, stack[top, 0], m)
        while True:  # hand v to the parents: a finished left half starts its right half
            top -= 1
            if top < 0:
                return v
            if stack[top, 2] == 1:
                vals[top] = v
                stack[top, 2] = 2
                half = stack[top, 1] // 2
                half -= half % 8
                top += 1
                stack[top, 0] = stack[top - 1, 0] + half
                stack[top, 1] = stack[top - 1, 1] - half
                stack[top, 2] = 0
                break
            v = vals[top] + v


@njit_inline
def _distance(x, ref, b, rb, scratch, stack):
    """Mean over particles of |x[b, p] - ref[rb, p]| (``add.reduce`` starts from its identity 0)."""
    n = x.shape[1]
    for p in range(n):
        scratch[p] = _norm3(x[b, p, 0] - ref[rb, p, 0], x[b, p, 1] - ref[rb, p, 1],
                            x[b, p, 2] - ref[rb, p, 2])
    return (0.0 + _pairwise_sum(scratch, n, stack)) / n


@njit_inline
def _strain(x, alive, b, springs, rest):
    """Largest (|d|/L0 - 1)·alive over springs (S, 2); NaN if any is NaN (as ``np.max``)."""
    best = -np.inf
    for s in range(springs.shape[0]):
        i, j = springs[s, 0], springs[s, 1]
        e = (_norm3(x[b, j, 0] - x[b, i, 0], x[b, j, 1] - x[b, i, 1], x[b, j, 2] - x[b, i, 2])
             / rest[s] - 1.0) * alive[b, s]
        if e > best or math.isnan(e):
            best = e
            if math.isnan(e):
                break
    return best


@njit_inline
def _coverage(x, b, cx, cy, cz, reach, dirs, cos_cell, covered):
    """(fraction of ``dirs`` within the cell of a particle near the sphere, ambiguous?)."""
    n, m = x.shape[1], dirs.shape[0]
    covered[:] = False
    ambiguous = False
    for p in range(n):
        dx, dy, dz = x[b, p, 0] - cx, x[b, p, 1] - cy, x[b, p, 2] - cz
        dist = _norm3(dx, dy, dz)
        if not dist < reach:
            continue
        inv = max(dist, 1e-12)
        ux, uy, uz = dx / inv, dy / inv, dz / inv
        for k in range(m):
            dot = (ux * dirs[k, 0] + uy * dirs[k, 1]) + uz * dirs[k, 2]
            if dot > cos_cell:
                covered[k] = True
            if abs(dot - cos_cell) <= AMBIGUOUS:
                ambiguous = True
    count = 0
    for k in range(m):
        count += covered[k]
    return count / m, ambiguous


def coverage_numpy(x, center, radius, margin, directions, cell_deg):
    """The reference formula of the coverage; the kernels defer to it where BLAS's rounding of
    the dot product decides."""
    d = x - np.asarray(center)[..., None, :]
    dist = np.linalg.norm(d, axis=-1)  # (the unit vectors' dot with each direction, then the cell test)
    hit = ((d / np.maximum(dist, 1e-12)[..., None]) @ directions.T) > math.cos(math.radians(cell_deg))
    return (hit & (dist < np.asarray(radius)[..., None] + margin)[..., None]).any(axis=-2).mean(axis=-1)


def fix_ambiguous(out, ambiguous, xs, centers, radii, margin, directions, cell_deg) -> None:
    """Cloths where a dot product lay within rounding of the cell threshold: NumPy decides, so the
    coverage ``out`` is the reference formula's exactly (rare: a measure-zero set of states)."""
    for b in np.flatnonzero(ambiguous):
        out[b] = coverage_numpy(xs[b], centers[b if len(centers) > 1 else 0],
                                radii[b if len(radii) > 1 else 0], margin, directions, cell_deg)


@njit
def mean_distance(x, ref, out):
    """``out[b]`` = mean distance of cloth ``b`` of ``x`` (B, N, 3) to ``ref`` (1 or B, N, 3)."""
    scratch = np.empty(x.shape[1])
    stack = np.empty((64, 3), dtype=np.int64)
    for b in range(x.shape[0]):
        out[b] = _distance(x, ref, b, b if ref.shape[0] > 1 else 0, scratch, stack)


@njit
def max_strain(x, alive, springs, rest, out):
    """``out[b]`` = largest strain of the alive springs of cloth ``b``; ``alive`` (B, S)."""
    for b in range(x.shape[0]):
        out[b] = _strain(x, alive, b, springs, rest)


@njit
def sphere_coverage(x, centers, reach, dirs, cos_cell, out, ambiguous):
    """``out[b]`` = covered fraction of ``dirs`` (M, 3) for cloth ``b``; ``centers`` (1 or B, 3),
    ``reach`` (1 or B,) = radius + margin; ``ambiguous[b]``: redo ``b`` in NumPy."""
    covered = np.zeros(dirs.shape[0], dtype=np.bool_)
    for b in range(x.shape[0]):
        c = b if centers.shape[0] > 1 else 0
        r = b if reach.shape[0] > 1 else 0
        out[b], ambiguous[b] = _coverage(x, b, centers[c, 0], centers[c, 1], centers[c, 2], reach[r],
                                         dirs, cos_cell, covered)


@njit
def _cloth(x, ref, alive, b, springs, rest, handle_springs, centers, reach, dirs, cos_cell, scratch,
           stack, covered, distance, coverage, strain, detached, ambiguous):
    """Every metric of cloth ``b`` (``scratch``, ``stack``, ``covered``: its buffers)."""
    distance[b] = _distance(x, ref, b, b if ref.shape[0] > 1 else 0, scratch, stack)
    c = b if centers.shape[0] > 1 else 0
    r = b if reach.shape[0] > 1 else 0
    coverage[b], ambiguous[b] = _coverage(x, b, centers[c, 0], centers[c, 1], centers[c, 2],
                                          reach[r], dirs, cos_cell, covered)
    strain[b] = _strain(x, alive, b, springs, rest)
    held = False
    for s in handle_springs:
        if alive[b, s] > 0.5:
            held = True
            break
    detached[b] = not held


@njit
def evaluate(x, ref, alive, springs, rest, handle_springs, centers, reach, dirs, cos_cell,
             distance, coverage, strain, detached, ambiguous):
    """Every per-particle and per-spring metric of a step in one pass over the cloths: drape
    distance, sphere coverage, largest strain and whether every handle spring is torn
    (``handle_springs``: their indices)."""
    scratch = np.empty(x.shape[1])
    stack = np.empty((64, 3), dtype=np.int64)
    covered = np.zeros(dirs.shape[0], dtype=np.bool_)
    for b in range(x.shape[0]):
        _cloth(x, ref, alive, b, springs, rest, handle_springs, centers, reach, dirs, cos_cell, scratch,
               stack, covered, distance, coverage, strain, detached, ambiguous)


@njit_parallel
def evaluate_parallel(x, ref, alive, springs, rest, handle_springs, centers, reach, dirs, cos_cell,
                      scratch, stack, covered, distance, coverage, strain, detached, ambiguous):
    """:func:`evaluate` with the cloths spread over the threads; ``scratch`` (B, N), ``stack``
    (B, 64, 3), ``covered`` (B, M): one row of buffers per cloth (allocated
    by the caller, so no thread shares one). Same arithmetic per cloth, so the same bits."""
    for i in prange(x.shape[0]):
        b = np.int64(i)  # the prange index is unsigned; `b if ... else 0` would become a float
        _cloth(x, ref, alive, b, springs, rest, handle_springs, centers, reach, dirs, cos_cell,
               scratch[b], stack[b], covered[b], distance, coverage, strain, detached,
               ambiguous)


@njit_inline
def _clip_into(src, low, high, out, start):
    """``out[start + j] = float32(clip(src[j], low[start + j], high[start + j]))``, the bounds
    compared in float64; selects, so NaN passes through (as ``np.clip``) and the loop vectorises."""
    for j in range(src.shape[0]):
        v = src[j]
        lo = np.float64(low[start + j])
        hi = np.float64(high[start + j])
        c = lo if v < lo else v
        c = hi if c > hi else c
        out[start + j] = np.float32(c)


@njit
def observation(x, v, goal, sphere, material, time, low, high, out):
    """``out[b]`` (float32) = [x[b], v[b], goal[b], sphere[b], material[b], time[b]] clipped to
    [low, high]; ``x``, ``v``: (B, 3N) rows; ``goal`` (the target drape), ``sphere``,
    ``material``: 1 or B rows; ``time`` (B, 1); absent parts are None."""
    for b in range(x.shape[0]):
        k = 0
        _clip_into(x[b], low, high, out[b], k)
        k += x.shape[1]
        if v is not None:
            _clip_into(v[b], low, high, out[b], k)
            k += v.shape[1]
        if goal is not None:
            _clip_into(goal[b if goal.shape[0] > 1 else 0], low, high, out[b], k)
            k += goal.shape[1]
        if sphere is not None:
            _clip_into(sphere[b if sphere.shape[0] > 1 else 0], low, high, out[b], k)
            k += sphere.shape[1]
        if material is not None:
            _clip_into(material[b if material.shape[0] > 1 else 0], low, high, out[b], k)
            k += material.shape[1]
        if time is not None:
            _clip_into(time[b], low, high, out[b], k)


@njit
def handle_velocity(action, handle, speed, dt, low, high, out):
    """``task.action_to_velocity`` for (B, 3) actions and handle positions: the action clipped to
    [-1, 1] times ``speed``, then per axis the part that keeps the handle inside [low, high]
    after ``dt`` (the same float64 operations in the same order, so the same bits)."""
    for b in range(action.shape[0]):
        for c in range(3):
            a = action[b, c]
            a = -1.0 if a < -1.0 else a
            a = 1.0 if a > 1.0 else a
            vel = a * speed
            target = handle[b, c] + vel * dt
            if target >= low[c] and target <= high[c]:
                out[b, c] = vel
            else:
                clipped = low[c] if target < low[c] else target
                clipped = high[c] if clipped > high[c] else clipped
                out[b, c] = (clipped - handle[b, c]) / dt


# -- ClothDrag-v2's objective: how much of the sphere's cap the cloth covers, at rest ---------------
@njit_inline
def _cap_cover(x, b, cx, cy, cz, radius, dirs, margin, height, scale, nearest):
    """Mean over cap points ``p_k = c + r·dirs[k]`` of ``exp(-g_k / scale)``, with ``g_k`` the
    smallest gap ``max(h - height, 0) + max(l - margin, 0)`` over particles: ``h`` the particle's
    height above the sphere, ``l = r·|x̂ - dirs[k]|`` its lateral (chord) distance from the
    point. Cloth lying on the sphere (``h`` ≤ ``height``) with a particle within ``margin`` (the
    gap between the particles of a cloth lying flat) covers a point fully; cloth standing off
    the surface like a tent loses a factor e per ``scale`` of height."""
    n, m = x.shape[1], dirs.shape[0]
    for k in range(m):
        nearest[k] = np.inf
    # Only particles within margin + 8·scale of a point laterally can earn it more than e^-8:
    # a dot-product test on the unit vectors skips the rest without a square root.
    reach = margin + 8.0 * scale
    min_dot = 1.0 - 0.5 * (reach / radius) * (reach / radius)
    for p in range(n):
        px, py, pz = x[b, p, 0] - cx, x[b, p, 1] - cy, x[b, p, 2] - cz
        dist = _norm3(px, py, pz)
        h = max(dist - radius - height, 0.0)
        if h > 8.0 * scale:  # too high above the sphere to count
            continue
        inv = 1.0 / max(dist, 1e-12)
        ux, uy, uz = px * inv, py * inv, pz * inv
        for k in range(m):
            dot = ux * dirs[k, 0] + uy * dirs[k, 1] + uz * dirs[k, 2]
            if dot < min_dot:
                continue
            lateral = radius * math.sqrt(max(2.0 - 2.0 * dot, 0.0))
            gap = h + max(lateral - margin, 0.0)
            if gap < nearest[k]:
                nearest[k] = gap
    total = 0.0
    for k in range(m):
        total += math.exp(-nearest[k] / scale)  # exp(-inf) = 0: a point no particle is near
    return total / m


@njit_inline
def _mean_speed(v, b, free):
    """Mean |v| over the free particles (``free``: their indices) of cloth ``b``."""
    total = 0.0
    for p in free:
        total += _norm3(v[b, p, 0], v[b, p, 1], v[b, p, 2])
    return total / max(free.shape[0], 1)


@njit
def _cover_cloth(x, v, alive, b, springs, rest, handle_springs, free, centers, radii, reach, dirs,
                 cos_cell, margin, height, scale, nearest, covered, cap_cover, coverage, speed, strain,
                 detached, ambiguous):
    """Every metric of cloth ``b`` under the cover objective (``nearest``, ``covered``: its buffers)."""
    c = b if centers.shape[0] > 1 else 0
    r = b if radii.shape[0] > 1 else 0
    cap_cover[b] = _cap_cover(x, b, centers[c, 0], centers[c, 1], centers[c, 2], radii[r], dirs,
                              margin, height, scale, nearest)
    coverage[b], ambiguous[b] = _coverage(x, b, centers[c, 0], centers[c, 1], centers[c, 2],
                                          reach[r], dirs, cos_cell, covered)
    speed[b] = _mean_speed(v, b, free)
    strain[b] = _strain(x, alive, b, springs, rest)
    held = False
    for s in handle_springs:
        if alive[b, s] > 0.5:
            held = True
            break
    detached[b] = not held


@njit
def evaluate_cover(x, v, alive, springs, rest, handle_springs, free, centers, radii, reach, dirs,
                   cos_cell, margin, height, scale, cap_cover, coverage, speed, strain, detached, ambiguous):
    """The cover objective's metrics of a step in one pass over the cloths: the soft cap cover,
    the (binary) sphere coverage, the free particles' mean speed, the largest strain and whether
    the handle is torn off."""
    nearest = np.empty(dirs.shape[0])
    covered = np.zeros(dirs.shape[0], dtype=np.bool_)
    for b in range(x.shape[0]):
        _cover_cloth(x, v, alive, b, springs, rest, handle_springs, free, centers, radii, reach, dirs,
                     cos_cell, margin, height, scale, nearest, covered, cap_cover, coverage, speed, strain,
                     detached, ambiguous)


@njit_parallel
def evaluate_cover_parallel(x, v, alive, springs, rest, handle_springs, free, centers, radii, reach,
                            dirs, cos_cell, margin, height, scale, nearest, covered, cap_cover, coverage,
                            speed, strain, detached, ambiguous):
    """:func:`evaluate_cover` with the cloths spread over the threads (``nearest`` (B, M),
    ``covered`` (B, M): one row of buffers per cloth). Same arithmetic per cloth."""
    for i in prange(x.shape[0]):
        b = np.int64(i)
        _cover_cloth(x, v, alive, b, springs, rest, handle_springs, free, centers, radii, reach, dirs,
                     cos_cell, margin, height, scale, nearest[b], covered[b], cap_cover, coverage, speed,
                     strain, detached, ambiguous)
