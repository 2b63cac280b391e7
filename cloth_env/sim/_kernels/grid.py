"""Fast semi-implicit path for grid cloths: the same physics as ``springs.py`` + ``integrate.py``,
laid out as a stencil so LLVM vectorises both passes with contiguous loads instead of gathers.

Layout (built by :class:`GridLayout`): structure of arrays, one flat row-major index per particle.
Cloth ``b`` owns ``rows + 2`` grid rows; its two first rows are padding, so every stencil offset
(at most two rows) lands in padding that stays zero and finite - a neighbour cloth never leaks in,
and no index needs a bounds check or a wrap-around select. Spring slot ``(d, i)`` is the spring
from particle ``i`` along direction ``d`` (:data:`DIRECTIONS`); slots with no spring have
``k = nu = alive = 0``. Per substep, pass 1 stores each spring's ``g = f/|d|`` once; pass 2
gathers ``g·d`` from the 12 slots of each particle, integrates and resolves contacts into the
other position/velocity buffer (double buffering: the passes read one buffer and write the other,
so neighbours never see a half-updated state, and no kernel picks its buffer with an ``if``).

With a strain limit (``Solver(strain_limit=...)``), passes 3 and 4 follow pass 2 in every
substep: pass 3 measures each slot's excess stretch, pass 4 moves each particle by the weighted
mean of its springs' corrections, one Jacobi sweep each, ``sweeps`` times; the contacts then move
from pass 2 to the last pass 4.

The passes are serial ``njit_noalias`` functions (vectorised without a ``prange`` region per
substep). All substeps of a control step run in one compiled call; a batch of cloths is split
into groups (one per thread), each group runs all its substeps without synchronisation. Cloths
may run different numbers of substeps in one call (a resetting sub-env's whole start motion
next to the others' one step); :func:`balance` then splits them into contiguous runs of equal
work, one per thread.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._jit import lit, njit, njit_fma, njit_noalias, njit_parallel, prange
from .collide import collide_point

# (row, column) step of each slot's spring; same order as the families in ``build_grid_cloth``.
DIRECTIONS = ((0, 1), (1, 0), (1, 1), (1, -1), (0, 2), (2, 0))
PAD_ROWS = 2


@njit_fma
def _slot(i, q, x, y, z, vx, vy, vz, rest, k, nu, alive, g, max_force, max_strain):
    """Slot ``i`` of one direction, spring ``i → q``: the formula and tearing of ``springs.py``;
    stores ``g = f/|d|`` (the force on ``i`` is ``g·d``)."""
    dx = x[q] - x[i]
    dy = y[q] - y[i]
    dz = z[q] - z[i]
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    zero = lit(length, 0.0)  # constants in the buffers' precision (no float64 in float32 kernels)
    inv = lit(length, 1.0) / length if length > lit(length, 1e-12) else zero
    dvu = ((vx[q] - vx[i]) * dx + (vy[q] - vy[i]) * dy + (vz[q] - vz[i]) * dz) * inv
    al = alive[i]
    f = (k[i] * (length - rest[i]) + nu[i] * dvu) * al
    # Tearing as selects and unconditional stores (a store inside a branch kept the loop scalar).
    if max_force is not None:
        keep = not abs(f) > max_force  # (a NaN force does not tear, as in springs.py)
        al = al if keep else zero
        f = f if keep else zero
        alive[i] = al
    if max_strain is not None:
        keep = not ((al > zero) & (length - rest[i] > max_strain * rest[i]))  # `&`: no branch
        al = al if keep else zero
        f = f if keep else zero
        alive[i] = al
    g[i] = f * inv


@njit_noalias
def _springs(lo, hi, cols, x, y, z, vx, vy, vz, rest, k, nu, alive, g, max_force, max_strain):
    """Pass 1 over particles ``lo..hi``: ``g`` of the six slots starting at each particle.

    Indices are unsigned: Numba wraps negative signed indices with a select, which turns the
    neighbour loads ``i + offset`` into gathers; unsigned ones stay contiguous vector loads.
    """
    c = np.uint64(cols)
    one = np.uint64(1)
    two = np.uint64(2)
    for i in range(np.uint64(lo), np.uint64(hi)):
        _slot(i, i + one, x, y, z, vx, vy, vz, rest[0], k[0], nu[0], alive[0], g[0], max_force, max_strain)
        _slot(i, i + c, x, y, z, vx, vy, vz, rest[1], k[1], nu[1], alive[1], g[1], max_force, max_strain)
        _slot(i, i + c + one, x, y, z, vx, vy, vz, rest[2], k[2], nu[2], alive[2], g[2], max_force,
              max_strain)
        _slot(i, i + c - one, x, y, z, vx, vy, vz, rest[3], k[3], nu[3], alive[3], g[3], max_force,
              max_strain)
        _slot(i, i + two, x, y, z, vx, vy, vz, rest[4], k[4], nu[4], alive[4], g[4], max_force, max_strain)
        _slot(i, i + two * c, x, y, z, vx, vy, vz, rest[5], k[5], nu[5], alive[5], g[5], max_force,
              max_strain)


@njit_fma
def _gather(i, x, g, cols):
    """Spring force component on particle ``i``: ``+g·d`` of its own slots, ``-g·d`` of the slots
    that end at it (``d`` from the first end to the second)."""
    c = np.uint64(cols)
    one = np.uint64(1)
    two = np.uint64(2)
    xi = x[i]
    return (g[0][i] * (x[i + one] - xi) + g[0][i - one] * (x[i - one] - xi)
            + g[1][i] * (x[i + c] - xi) + g[1][i - c] * (x[i - c] - xi)
            + g[2][i] * (x[i + c + one] - xi) + g[2][i - c - one] * (x[i - c - one] - xi)
            + g[3][i] * (x[i + c - one] - xi) + g[3][i - c + one] * (x[i - c + one] - xi)
            + g[4][i] * (x[i + two] - xi) + g[4][i - two] * (x[i - two] - xi)
            + g[5][i] * (x[i + two * c] - xi) + g[5][i - two * c] * (x[i - two * c] - xi))


@njit_fma
def _store(i, px, py, pz, ux, uy, uz, im, b, planes, spheres, capsules, boxes, xn, yn, zn, vxn, vyn, vzn):
    """Contacts of particle ``i`` (of cloth ``b``, inverse mass ``im``) at its new state, then
    the state into the other buffer. Kinematic particles ignore colliders."""
    if planes is not None or spheres is not None or capsules is not None or boxes is not None:
        cx, cy, cz, wx, wy, wz = collide_point(px, py, pz, ux, uy, uz, planes, spheres, capsules, boxes, b)
        free = im > lit(im, 0.0)
        px = cx if free else px
        py = cy if free else py
        pz = cz if free else pz
        ux = wx if free else ux
        uy = wy if free else uy
        uz = wz if free else uz
    xn[i] = px
    yn[i] = py
    zn[i] = pz
    vxn[i] = ux
    vyn[i] = uy
    vzn[i] = uz


@njit_noalias
def _update(lo, hi, cols, x, y, z, vx, vy, vz, g, mass, inv_mass, gravity, h, drag, wind, b,
            planes, spheres, capsules, boxes, xn, yn, zn, vxn, vyn, vzn):
    """Pass 2 over particles ``lo..hi`` of cloth ``b``: ``v += h F/m``, ``x += h v``, contacts of
    free particles, into the other buffer. ``wind[b]`` is the cloth's force per unit mass.
    Colliders come as tuples of rows: a fixed count per kind unrolls, so the contact code
    becomes selects and the loop stays vectorised. Per-cloth colliders are tuples of
    ``(batch, width)`` arrays read at row ``b`` (loop-invariant loads, same code otherwise)."""
    gx = gravity[0]
    gy = gravity[1]
    gz = gravity[2]
    for i in range(np.uint64(lo), np.uint64(hi)):
        m = mass[i]
        fx = _gather(i, x, g, cols) + m * gx
        fy = _gather(i, y, g, cols) + m * gy
        fz = _gather(i, z, g, cols) + m * gz
        if drag is not None:
            fx -= drag * m * vx[i]
            fy -= drag * m * vy[i]
            fz -= drag * m * vz[i]
        if wind is not None:
            fx += m * wind[b, 0]
            fy += m * wind[b, 1]
            fz += m * wind[b, 2]
        im = inv_mass[i]
        ux = vx[i] + h * im * fx
        uy = vy[i] + h * im * fy
        uz = vz[i] + h * im * fz
        px = x[i] + h * ux
        py = y[i] + h * uy
        pz = z[i] + h * uz
        _store(i, px, py, pz, ux, uy, uz, im, b, planes, spheres, capsules, boxes, xn, yn, zn, vxn, vyn, vzn)


@njit_fma
def _stretch_slot(i, q, x, y, z, rest, alive, inv_mass, c, e, stretch):
    """Slot ``i → q`` of the strain limiter. A live spring longer than ``stretch · L0`` moves
    each end toward the other by its inverse-mass share of the excess: end ``i`` by
    ``w_i e d/|d|`` with ``e = excess / (w_i + w_q)``. Stores ``e`` (0 for the other springs)
    and ``c = e · e/|d|``, the move along ``d`` weighted by ``e`` (see :func:`_limit_update`)."""
    dx = x[q] - x[i]
    dy = y[q] - y[i]
    dz = z[q] - z[i]
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    zero = lit(length, 0.0)
    excess = length - stretch * rest[i]
    w = inv_mass[i] + inv_mass[q]
    over = (excess > zero) & (alive[i] > zero) & (w > zero)  # `&`: no branch (excess > 0: |d| > 0)
    share = excess / w if over else zero
    e[i] = share
    c[i] = share * share / length if over else zero


@njit_noalias
def _limit_springs(lo, hi, cols, x, y, z, rest, alive, inv_mass, c, e, stretch):
    """Pass 3 (strain limiting only) over particles ``lo..hi``: ``c`` and ``e`` of the six slots."""
    n = np.uint64(cols)
    one = np.uint64(1)
    two = np.uint64(2)
    for i in range(np.uint64(lo), np.uint64(hi)):
        _stretch_slot(i, i + one, x, y, z, rest[0], alive[0], inv_mass, c[0], e[0], stretch)
        _stretch_slot(i, i + n, x, y, z, rest[1], alive[1], inv_mass, c[1], e[1], stretch)
        _stretch_slot(i, i + n + one, x, y, z, rest[2], alive[2], inv_mass, c[2], e[2], stretch)
        _stretch_slot(i, i + n - one, x, y, z, rest[3], alive[3], inv_mass, c[3], e[3], stretch)
        _stretch_slot(i, i + two, x, y, z, rest[4], alive[4], inv_mass, c[4], e[4], stretch)
        _stretch_slot(i, i + two * n, x, y, z, rest[5], alive[5], inv_mass, c[5], e[5], stretch)


@njit_fma
def _slot_sum(i, e, cols):
    """Sum of ``e`` over the 12 slots of particle ``i`` (its own six and the six ending at it)."""
    n = np.uint64(cols)
    one = np.uint64(1)
    two = np.uint64(2)
    return (e[0][i] + e[0][i - one] + e[1][i] + e[1][i - n] + e[2][i] + e[2][i - n - one]
            + e[3][i] + e[3][i - n + one] + e[4][i] + e[4][i - two] + e[5][i] + e[5][i - two * n])


@njit_noalias
def _limit_update(lo, hi, cols, x, y, z, vx, vy, vz, c, e, inv_mass, h, b, planes, spheres, capsules,
                  boxes, xn, yn, zn, vxn, vyn, vzn):
    """Pass 4 (strain limiting only): one Jacobi sweep of the projection. A particle moves by the
    mean of its over-stretched springs' moves, weighted by their size ``e``: summed Jacobi moves
    overshoot and diverge where a dozen springs pull at once, and a plain mean (Macklin et al.
    2014) jumps whenever a spring crosses the limit; the weighted mean is continuous and never
    exceeds the largest single move. The velocity takes the same correction over ``h``, so the
    stretching motion is removed rather than fought again next substep. Contacts come last
    (when given: the last sweep), so no particle is left inside a collider."""
    inv_h = lit(h, 1.0) / h
    for i in range(np.uint64(lo), np.uint64(hi)):
        im = inv_mass[i]
        total = _slot_sum(i, e, cols)
        zero = lit(total, 0.0)
        w = im / total if total > zero else zero
        dx = w * _gather(i, x, c, cols)
        dy = w * _gather(i, y, c, cols)
        dz = w * _gather(i, z, c, cols)
        px = x[i] + dx
        py = y[i] + dy
        pz = z[i] + dz
        ux = vx[i] + inv_h * dx
        uy = vy[i] + inv_h * dy
        uz = vz[i] + inv_h * dz
        _store(i, px, py, pz, ux, uy, uz, im, b, planes, spheres, capsules, boxes, xn, yn, zn, vxn, vyn, vzn)


@njit
def _copy_in(order, g0, g1, counts, block, first, n_real, n_springs, x, v, alive, xs, vs, alive_slots,
             slot_dir, slot_idx):
    for j in range(g0, g1):
        b = order[j]
        if counts[b] == 0:  # a cloth that does not step is not touched
            continue
        for p in range(n_real):
            i = b * block + first + p
            q = b * n_real + p
            for c in range(3):
                xs[c][i] = x[q, c]
                vs[c][i] = v[q, c]
        for s in range(n_springs):
            alive_slots[slot_dir[s]][b * block + slot_idx[s]] = alive[b * n_springs + s]


@njit
def _copy_out(order, g0, g1, counts, block, first, n_real, n_springs, x, v, alive, xa, va, xb, vb,
              alive_slots, slot_dir, slot_idx, torn, finite, writes):
    """Back to the AoS state, counting each cloth's torn springs (``torn[b]``) and whether its
    state is finite (``finite[b]``) on the way. After ``counts[b]`` substeps cloth ``b``'s state
    is in buffer a if it was written an even number of times, else in b: each pass that writes
    the state writes the other buffer, ``writes`` of them per substep (1, or 1 + the strain
    limiter's sweeps)."""
    for j in range(g0, g1):
        b = order[j]
        ok = True
        if counts[b] == 0:  # untouched; its finiteness is still reported
            for q in range(b * n_real, (b + 1) * n_real):
                for c in range(3):
                    ok &= math.isfinite(x[q, c]) & math.isfinite(v[q, c])
            torn[b] = 0
            finite[b] = ok
            continue
        odd = (counts[b] * writes) % 2 == 1
        xs = xb if odd else xa
        vs = vb if odd else va
        for p in range(n_real):
            i = b * block + first + p
            q = b * n_real + p
            for c in range(3):
                x[q, c] = xs[c][i]
                v[q, c] = vs[c][i]
                ok &= math.isfinite(x[q, c]) & math.isfinite(v[q, c])
        lost = 0
        for s in range(n_springs):
            new = alive_slots[slot_dir[s]][b * block + slot_idx[s]]
            lost += alive[b * n_springs + s] != new
            alive[b * n_springs + s] = new
        torn[b] = lost
        finite[b] = ok


@njit
def run_semi_implicit_grid(order, g0, g1, counts, h, x, v, alive, block, first, cols, slot_dir,
                           slot_idx, xa, va, xb, vb, rest, k, nu, alive_slots, g, e, mass, inv_mass, gravity,
                           drag, wind, planes, spheres, capsules, boxes, max_force, max_strain, stretch,
                           sweeps, torn, finite):
    """Substeps of cloths ``order[g0:g1]`` of a batch of grid cloths: cloth ``b`` runs
    ``counts[b]`` substeps (e.g. several control steps of a reset's start motion, or 0: untouched).

    ``stretch`` (1 + the strain limit, or None: off) adds passes 3 and 4 after the integration
    (Provot 1995): springs longer than ``stretch · L0`` are projected back by ``sweeps`` (>= 1)
    Jacobi sweeps per substep, and the contacts move from pass 2 to the last pass 4.

    ``x, v`` (AoS, all cloths) and ``alive`` (model spring order) are copied into the stencil
    layout and back; only these cloths' parts of the arrays and buffers are touched, so groups of
    cloths can run concurrently. ``torn[b]``, ``finite[b]``: springs torn in this call, and
    whether the state stayed finite. Cloths are independent, so a cloth's result does not depend on
    which others share its group or call.
    """
    n_springs = slot_idx.shape[0]
    n_real = x.shape[0] // (alive.shape[0] // n_springs)  # particles per cloth
    _copy_in(order, g0, g1, counts, block, first, n_real, n_springs, x, v, alive, xa, va, alive_slots,
             slot_dir, slot_idx)
    longest = 0
    for j in range(g0, g1):
        longest = max(longest, counts[order[j]])
    # Swapping the buffers here (not choosing them inside the passes) keeps the passes vectorised.
    xs, vs, xn, vn = xa, va, xb, vb
    for s in range(longest):
        for j in range(g0, g1):
            b = order[j]
            if s < counts[b]:
                lo = b * block + first
                _springs(lo, lo + n_real, cols, xs[0], xs[1], xs[2], vs[0], vs[1], vs[2], rest, k, nu,
                         alive_slots, g, max_force, max_strain)
        if stretch is None:
            for j in range(g0, g1):
                b = order[j]
                if s < counts[b]:
                    lo = b * block + first
                    _update(lo, lo + n_real, cols, xs[0], xs[1], xs[2], vs[0], vs[1], vs[2], g, mass,
                            inv_mass, gravity, h, drag, wind, b, planes, spheres, capsules, boxes, xn[0],
                            xn[1], xn[2], vn[0], vn[1], vn[2])
            xs, xn = xn, xs
            vs, vn = vn, vs
        else:  # integrate without contacts, then the sweeps (g is free again), contacts in the last
            for j in range(g0, g1):
                b = order[j]
                if s < counts[b]:
                    lo = b * block + first
                    _update(lo, lo + n_real, cols, xs[0], xs[1], xs[2], vs[0], vs[1], vs[2], g, mass,
                            inv_mass, gravity, h, drag, wind, b, None, None, None, None, xn[0],
                            xn[1], xn[2], vn[0], vn[1], vn[2])
            xs, xn = xn, xs
            vs, vn = vn, vs
            for sweep in range(sweeps):
                for j in range(g0, g1):
                    b = order[j]
                    if s < counts[b]:
                        lo = b * block + first
                        _limit_springs(lo, lo + n_real, cols, xs[0], xs[1], xs[2], rest, alive_slots,
                                       inv_mass, g, e, stretch)
                for j in range(g0, g1):
                    b = order[j]
                    if s < counts[b]:
                        lo = b * block + first
                        if sweep + 1 < sweeps:
                            _limit_update(lo, lo + n_real, cols, xs[0], xs[1], xs[2], vs[0], vs[1], vs[2],
                                          g, e, inv_mass, h, b, None, None, None, None, xn[0], xn[1], xn[2],
                                          vn[0], vn[1], vn[2])
                        else:
                            _limit_update(lo, lo + n_real, cols, xs[0], xs[1], xs[2], vs[0], vs[1], vs[2],
                                          g, e, inv_mass, h, b, planes, spheres, capsules, boxes, xn[0], xn[1],
                                          xn[2], vn[0], vn[1], vn[2])
                xs, xn = xn, xs
                vs, vn = vn, vs
    _copy_out(order, g0, g1, counts, block, first, n_real, n_springs, x, v, alive, xa, va, xb, vb,
              alive_slots, slot_dir, slot_idx, torn, finite, 1 if stretch is None else 1 + sweeps)


@njit_parallel
def run_semi_implicit_grid_batch(order, groups, counts, h, x, v, alive, block, first, cols, slot_dir,
                                 slot_idx, xa, va, xb, vb, rest, k, nu, alive_slots, g, e, mass, inv_mass,
                                 gravity, drag, wind, planes, spheres, capsules, boxes, max_force,
                                 max_strain, stretch, sweeps, torn, finite):
    """One thread per group of cloths (group ``i``: ``order[groups[i]:groups[i + 1]]``); cloths
    are independent, so the groups never synchronise within a call."""
    for gi in prange(groups.shape[0] - 1):
        run_semi_implicit_grid(order, groups[gi], groups[gi + 1], counts, h, x, v, alive, block, first,
                               cols, slot_dir, slot_idx, xa, va, xb, vb, rest, k, nu, alive_slots, g, e,
                               mass, inv_mass, gravity, drag, wind, planes, spheres, capsules, boxes,
                               max_force, max_strain, stretch, sweeps, torn, finite)


@njit
def balance(counts, n_groups, order, groups):
    """Split cloths into ``n_groups`` contiguous runs of near-equal work (``counts``: substeps
    per cloth): boundary ``q`` goes where the running sum of ``counts`` comes closest to ``q``
    times the mean load, so each group's load is within one cloth's count of the mean. Writes
    ``order`` (the cloths in index order) and ``groups`` (each group's start, then the batch size).

    Contiguous runs keep each thread on neighbouring blocks of the buffers: dealing cloths in turn
    (longest first to the least-loaded group) balanced as well but interleaved the threads' cloths,
    which cost 21 % of a 256-cloth step with equal counts (and 4 % at 16)."""
    n = counts.shape[0]
    total = 0
    for b in range(n):
        order[b] = b
        total += counts[b]
    groups[0] = 0
    done = 0  # cloths in groups before q
    acc = 0  # their substeps
    for q in range(1, n_groups):
        goal = total * q / n_groups
        while done < n and abs(acc + counts[done] - goal) <= abs(acc - goal):
            acc += counts[done]
            done += 1
        groups[q] = done
    groups[n_groups] = n


class GridLayout:
    """Stencil buffers of ``batch`` copies of a grid cloth, or ``None`` from :meth:`build` when
    the model's springs are not all grid springs (then the general kernels are used).

    Material buffers (``k``, ``nu``, ``mass``, ``inv_mass``) hold one block per cloth;
    :meth:`set_material` rewrites the blocks of some cloths in place (no recompile).

    ``dtype`` (``np.float64`` or ``np.float32``) is the precision of every buffer, and so of the
    compiled passes: the caller passes the scalars and small arrays of :meth:`run` (``h``,
    gravity, drag, wind, colliders, tearing thresholds) in the same type. The state ``x, v,
    alive`` stays float64 and is converted by ``_copy_in``/``_copy_out``."""

    def __init__(self, model, batch: int, slot_dir: np.ndarray, slot_idx: np.ndarray,
                 dtype=np.float64) -> None:
        rows, cols = model.rows, model.cols
        self.dtype = dtype = np.dtype(dtype).type
        self.batch, self.cols = batch, cols
        self.block = (rows + PAD_ROWS) * cols
        self.first = PAD_ROWS * cols
        size = (batch * (rows + PAD_ROWS) + PAD_ROWS) * cols  # trailing padding for the last cloth
        self.slot_dir, self.slot_idx = slot_dir, slot_idx
        where = (np.arange(batch)[:, None] * self.block + slot_idx[None]).ravel()
        dirs = np.tile(slot_dir, batch)
        particles = (np.arange(batch)[:, None] * self.block + self.first
                     + np.arange(model.n_particles)[None]).ravel()
        rest, k, nu = (np.zeros((len(DIRECTIONS), size), dtype) for _ in range(3))
        rest[dirs, where] = np.tile(model.rest_length, batch)
        k[dirs, where] = np.tile(model.stiffness, batch)
        nu[dirs, where] = np.tile(model.damping, batch)
        self._k, self._nu = k, nu
        self.n_particles = model.n_particles
        self.mass, self.inv_mass = np.zeros(size, dtype), np.zeros(size, dtype)
        self.mass[particles] = np.tile(model.mass, batch)
        self.inv_mass[particles] = np.tile(model.inv_mass, batch)
        # Rows of 2-D buffers, passed as tuples of distinct 1-D arrays (noalias-safe).
        self._bufs = [np.zeros((3, size), dtype) for _ in range(4)]
        self._alive = np.zeros((len(DIRECTIONS), size), dtype)
        self._g = np.zeros((len(DIRECTIONS), size), dtype)
        self._e = None
        self.xa, self.va, self.xb, self.vb = (tuple(b) for b in self._bufs)
        self.rest, self.k, self.nu = tuple(rest), tuple(k), tuple(nu)
        self.alive, self.g = tuple(self._alive), tuple(self._g)
        self._groups: dict[int, np.ndarray] = {}
        self._uniform: dict[int, np.ndarray] = {}
        self._order = np.arange(batch, dtype=np.int64)

    @classmethod
    def build(cls, model, batch: int | None, dtype=np.float64) -> GridLayout | None:
        rows, cols = model.rows, model.cols
        if rows * cols != model.n_particles or model.n_springs == 0:
            return None
        a, b = model.springs[:, 0], model.springs[:, 1]
        dr = b // cols - a // cols
        dc = b % cols - a % cols
        slot_dir = np.full(a.shape, -1, dtype=np.int64)
        for d, (sr, sc) in enumerate(DIRECTIONS):
            slot_dir[(dr == sr) & (dc == sc)] = d
        if np.any(slot_dir < 0):
            return None
        slot_idx = PAD_ROWS * cols + a
        if np.unique(slot_dir * (rows + PAD_ROWS) * cols + slot_idx).size != a.size:
            return None  # two springs in one slot
        return cls(model, batch or 1, slot_dir, slot_idx, dtype)

    @property
    def nbytes(self) -> int:
        """Bytes of the buffers: material, masses, alive and slot weights, the state copies and the
        rest lengths."""
        arrays = (self.mass, self.inv_mass, self._alive, self._g, self._k, self._nu, *self._bufs)
        return sum(a.nbytes for a in arrays) + len(self.rest) * self.rest[0].nbytes

    def set_material(self, rows: np.ndarray, k: np.ndarray, nu: np.ndarray, mass: np.ndarray,
                     inv_mass: np.ndarray) -> None:
        """Material of cloths ``rows``: per spring ``k, nu`` of shape ``(len(rows), n_springs)`` in
        model order, per particle ``mass, inv_mass`` of shape ``(len(rows), n_particles)``."""
        rows = np.asarray(rows, dtype=np.int64)
        base = rows[:, None] * self.block
        where = (base + self.slot_idx[None]).ravel()
        dirs = np.tile(self.slot_dir, rows.shape[0])
        self._k[dirs, where] = np.asarray(k).ravel()
        self._nu[dirs, where] = np.asarray(nu).ravel()
        particles = (base + self.first + np.arange(self.n_particles)[None]).ravel()
        self.mass[particles] = np.asarray(mass).ravel()
        self.inv_mass[particles] = np.asarray(inv_mass).ravel()

    def groups(self, n_threads: int) -> np.ndarray:
        """First cloth of each thread's group, then the batch size (contiguous, equal groups)."""
        n = max(1, min(self.batch, n_threads))
        if n not in self._groups:
            self._groups[n] = (np.arange(n + 1, dtype=np.int64) * self.batch) // n
        return self._groups[n]

    def run(self, n_sub, h, x, v, alive, gravity, drag, wind, planes, spheres, capsules, boxes,
            max_force, max_strain, steps=None, stretch=None, sweeps=0) -> tuple[np.ndarray, np.ndarray]:
        """Advance ``x, v`` (``(batch·n, 3)``) and ``alive`` (``(batch·n_springs,)``) in place by
        ``n_sub`` substeps, or by ``steps[b] * n_sub`` for cloth ``b`` (``steps``: int64 (batch,),
        e.g. 0 for cloths that must not move); uneven work is split between the threads by
        :func:`balance`. ``stretch`` (1 + strain limit, buffer precision, or None) and ``sweeps``:
        the strain limiter.
        Returns (springs torn per cloth, whether each cloth stayed finite)."""
        planes, spheres, capsules, boxes = (None if c is None else tuple(c)
                                            for c in (planes, spheres, capsules, boxes))
        n_threads = max(1, min(self.batch, numba.get_num_threads()))
        if steps is None:
            counts = self._uniform.get(n_sub)
            if counts is None:
                counts = self._uniform[n_sub] = np.full(self.batch, n_sub, dtype=np.int64)
            order, groups = self._order, self.groups(n_threads)
        else:
            counts = steps * n_sub
            order = np.empty(self.batch, dtype=np.int64)
            groups = np.empty(n_threads + 1, dtype=np.int64)
            balance(counts, n_threads, order, groups)
        torn = np.empty(self.batch, dtype=np.int64)
        finite = np.empty(self.batch, dtype=np.bool_)
        if stretch is not None and self._e is None:  # the limiter's slot weights, made on first use
            self._e = np.zeros((len(DIRECTIONS), self._g.shape[1]), self.dtype)
        e = self.g if stretch is None else tuple(self._e)  # (unread without the limiter)
        args = (counts, h, x, v, alive, self.block, self.first, self.cols, self.slot_dir, self.slot_idx,
                self.xa, self.va, self.xb, self.vb, self.rest, self.k, self.nu, self.alive, self.g, e,
                self.mass, self.inv_mass, gravity, drag, wind, planes, spheres, capsules, boxes,
                max_force, max_strain, stretch, sweeps, torn, finite)
        if n_threads == 1:  # one group: no parallel region (and no parallel compile)
            run_semi_implicit_grid(order, 0, self.batch, *args)
        else:
            run_semi_implicit_grid_batch(order, groups, *args)
        return torn, finite
