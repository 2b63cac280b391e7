"""Projective dynamics for mass-spring cloth (Liu, Bargteil, O'Brien, Kavan 2013).

Backward Euler as alternating local/global iterations. Per substep, with ``y = x_n + h v_n``:

* **local step**, per alive spring ``s = (a, b)`` with ``d = x_b − x_a`` at the current iterate and
  ``u = d/|d|``: the spring's target vector ``p_s = L0·u`` (the projection of ``d`` onto the sphere
  of radius ``L0``), blended with the dashpot's target (below);
* **global step**, one solve of the constant SPD system

  ``(M (1 + h·drag) + h² L_w) x = M y + h·drag·M x_n + h² J_w p + h² f_ext``

  with ``L_w = Σ w_s A_s A_sᵀ`` (the weighted spring Laplacian), ``J_w p = Σ w_s A_s p_s``,
  ``f_ext = m (g + wind)`` and ``w_s = alive_s (k_s + ν_s / h)``.

Damping, implicitly and exactly, with a constant matrix:

* *medium drag* ``−drag·m·v``: ``v_{n+1} = (x − x_n)/h`` is linear in ``x``, so the drag is the
  ``M·h·drag`` term on the diagonal and ``h·drag·M x_n`` on the right (as implicit Euler/CG does).
* *spring dashpots* ``ν ((v_b − v_a)·u) u``: with ``v = (x − x_n)/h`` a dashpot is a spring of
  stiffness ``ν/h`` acting along ``u`` only. It enters the matrix isotropically (weight ``ν/h`` in
  ``w_s``), and the local step puts the transverse part back on the right: the target becomes
  ``p_s = [k L0 u + (ν/h)(d − ((d − e_n)·u) u)] / (k + ν/h)`` with ``e_n = x_b,n − x_a,n``. Then
  ``w_s (d − p_s) = k(|d| − L0) u + (ν/h)((d − e_n)·u) u``: the spring plus dashpot force at the
  iterate. The transverse part is a convergent splitting (matrix = system + PSD part), so the
  iteration converges to backward Euler with the *nonlinear* spring and the dashpot along the
  end-of-step direction; the matrix stays constant (``h`` is fixed per solver) and the dashpot
  damps only stretching, as in the other integrators (an isotropic Rayleigh term would also damp
  bending and swinging). The implicit-Euler (CG) integrator linearises both at ``x_n``; the two
  agree to O(h²) per step.

Kinematic particles (inverse mass 0: pins, the handle) are eliminated: their rows and columns of
the matrix are the identity, their value the commanded position ``x_n + h v``, and their coupling
``h² w_s x_q`` moves to the right-hand side of their free neighbours. After the iterations
``v = (x − x_n)/h`` on free particles, then contacts (:func:`.collide.collide_particle`) as the other
integrators do.

The matrix is factored (banded Cholesky, bandwidth ``max |a − b|`` over springs: ``2·cols`` for a
grid cloth with bending springs) per cloth, inside the compiled call, whenever the cloth is marked
``dirty`` (new material from ``Solver.set_params``, a new ``h``, the first step) or its ``alive``
mask differs from the one it was factored with: a tear (tested once per substep, at the start,
with the force of :func:`.springs.spring_forces`, like the other integrators) re-factors that cloth
before the substep's solves — and so does a state whose ``alive`` was replaced (e.g. an env reset).

The initial iterate is ``y`` (Liu et al.). Each iteration is one local step and one global solve
(two triangular band solves, x, y and z together). Optional Chebyshev acceleration (Wang 2015):
with ``rho`` in (0, 1) the iterates are over-relaxed,
``x_{k+1} = ω_{k+1} (γ (x̂_{k+1} − x_k) + x_k − x_{k−1}) + x_{k−1}`` with ``ω_1 = 1``,
``ω_2 = 2/(2 − ρ²)``, ``ω_{k+1} = 4/(4 − ρ² ω_k)``, ``γ = 0.9`` (Wang's under-relaxation), starting
after the first iteration; ``rho = 0`` disables it. ``rho`` is an estimate of the spectral radius
of the plain iteration; too large a value diverges.

Cloths of a batch are independent: the driver is one ``prange`` over cloths, each running all
substeps of the control step serially, so a batch equals its cloths stepped one by one bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit, njit_parallel, prange
from .collide import collide_particle

CHEBYSHEV_GAMMA = 0.9


@njit
def factor_cloth(c, n_per, s_per, bw, si, sj, alive, k, nu, mass, inv_mass, h, hd, Lb, Ut, inv_diag):
    """Assemble and factor cloth ``c``'s matrix ``M(1 + h·hd) + h² L_w`` (kinematic rows: identity).

    Band storage: ``Lb[c, i, j] = L[i, i − j]`` (row ``i`` of the Cholesky factor, ``j`` ≤ bw
    below the diagonal) and its transpose ``Ut[c, i, j] = L[i + j, i]`` for the backward solve;
    ``inv_diag[c, i] = 1 / L[i, i]``. The matrix is SPD for positive masses (a diagonal plus a
    weighted Laplacian); a non-positive pivot (non-finite material) gives NaN, which the solver
    reports as a non-finite state."""
    o = c * n_per
    L = Lb[c]
    for i in range(n_per):
        for j in range(bw + 1):
            L[i, j] = 0.0
        p = o + i
        L[i, 0] = mass[p] * (1.0 + h * hd) if inv_mass[p] > 0.0 else 1.0
    h2 = h * h
    for s in range(c * s_per, (c + 1) * s_per):
        w = h2 * alive[s] * (k[s] + nu[s] / h)
        a = si[s]
        b = sj[s]
        fa = inv_mass[a] > 0.0
        fb = inv_mass[b] > 0.0
        a -= o
        b -= o
        if fa:
            L[a, 0] += w
        if fb:
            L[b, 0] += w
        if fa and fb:
            if a > b:
                L[a, a - b] -= w
            else:
                L[b, b - a] -= w
    for i in range(n_per):
        j0 = max(0, i - bw)
        for j in range(j0, i + 1):
            acc = L[i, i - j]
            for q in range(max(j0, j - bw), j):
                acc -= L[i, i - q] * L[j, j - q]
            if j == i:
                d = math.sqrt(acc) if acc > 0.0 else math.nan
                L[i, 0] = d
                inv_diag[c, i] = 1.0 / d
            else:
                L[i, i - j] = acc * inv_diag[c, j]
    U = Ut[c]
    for i in range(n_per):
        for j in range(bw + 1):
            U[i, j] = L[i + j, j] if i + j < n_per else 0.0


@njit
def solve_cloth(L, U, inv_diag, r, n, bw):
    """``r ← A⁻¹ r`` for the three columns of ``r`` (n, 3), with ``A = L Lᵀ`` in band storage."""
    for i in range(n):
        s0 = r[i, 0]
        s1 = r[i, 1]
        s2 = r[i, 2]
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        q0 = max(0, i - bw)
        q = q0
        # Two partial sums per column: shorter dependency chains (no fastmath to do it for us).
        while q + 1 < i:
            lv = L[i, i - q]
            lw = L[i, i - q - 1]
            s0 -= lv * r[q, 0]
            s1 -= lv * r[q, 1]
            s2 -= lv * r[q, 2]
            t0 += lw * r[q + 1, 0]
            t1 += lw * r[q + 1, 1]
            t2 += lw * r[q + 1, 2]
            q += 2
        if q < i:
            lv = L[i, i - q]
            s0 -= lv * r[q, 0]
            s1 -= lv * r[q, 1]
            s2 -= lv * r[q, 2]
        dinv = inv_diag[i]
        r[i, 0] = (s0 - t0) * dinv
        r[i, 1] = (s1 - t1) * dinv
        r[i, 2] = (s2 - t2) * dinv
    for i in range(n - 1, -1, -1):
        s0 = r[i, 0]
        s1 = r[i, 1]
        s2 = r[i, 2]
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        q1 = min(n, i + bw + 1)
        q = i + 1
        while q + 1 < q1:
            uv = U[i, q - i]
            uw = U[i, q + 1 - i]
            s0 -= uv * r[q, 0]
            s1 -= uv * r[q, 1]
            s2 -= uv * r[q, 2]
            t0 += uw * r[q + 1, 0]
            t1 += uw * r[q + 1, 1]
            t2 += uw * r[q + 1, 2]
            q += 2
        if q < q1:
            uv = U[i, q - i]
            s0 -= uv * r[q, 0]
            s1 -= uv * r[q, 1]
            s2 -= uv * r[q, 2]
        s0 -= t0
        s1 -= t1
        s2 -= t2
        dinv = inv_diag[i]
        r[i, 0] = s0 * dinv
        r[i, 1] = s1 * dinv
        r[i, 2] = s2 * dinv


@njit
def _tear(c, s_per, x, v, alive, si, sj, rest, k, nu, max_force, max_strain):
    """The tearing test of :func:`.springs.spring_forces` for the springs of cloth ``c``."""
    for s in range(c * s_per, (c + 1) * s_per):
        a = si[s]
        b = sj[s]
        dx = x[b, 0] - x[a, 0]
        dy = x[b, 1] - x[a, 1]
        dz = x[b, 2] - x[a, 2]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        inv = 1.0 / length if length > 1e-12 else 0.0
        dvu = ((v[b, 0] - v[a, 0]) * dx + (v[b, 1] - v[a, 1]) * dy + (v[b, 2] - v[a, 2]) * dz) * inv
        if max_force is not None:
            f = (k[s] * (length - rest[s]) + nu[s] * dvu) * alive[s]
            if abs(f) > max_force:
                alive[s] = 0.0
        if max_strain is not None:
            if alive[s] > 0.0 and length - rest[s] > max_strain * rest[s]:
                alive[s] = 0.0


@njit
def _local_global_rhs(c, n_per, s_per, h, x, xn, alive, si, sj, rest, k, nu, inv_mass, base, r):
    """``r = base + h² Σ_s w_s A_s p_s`` on free rows (local step at the iterate ``x``)."""
    o = c * n_per
    for i in range(n_per):
        r[i, 0] = base[i, 0]
        r[i, 1] = base[i, 1]
        r[i, 2] = base[i, 2]
    h2 = h * h
    nuh = 1.0 / h
    for s in range(c * s_per, (c + 1) * s_per):
        al = alive[s]
        if al == 0.0:
            continue
        a = si[s]
        b = sj[s]
        dx = x[b, 0] - x[a, 0]
        dy = x[b, 1] - x[a, 1]
        dz = x[b, 2] - x[a, 2]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        kk = k[s]
        dn = nu[s] * nuh
        if length > 1e-12:
            inv = 1.0 / length
            ux = dx * inv
            uy = dy * inv
            uz = dz * inv
            # h² w_s p_s = h² alive [k L0 u + (ν/h)(d − ((d − e_n)·u) u)]
            la = a - o
            lb = b - o
            rel = ((dx - xn[lb, 0] + xn[la, 0]) * ux + (dy - xn[lb, 1] + xn[la, 1]) * uy
                   + (dz - xn[lb, 2] + xn[la, 2]) * uz)
            t = kk * rest[s] - dn * rel
            g = h2 * al
            qx = g * (t * ux + dn * dx)
            qy = g * (t * uy + dn * dy)
            qz = g * (t * uz + dn * dz)
        else:  # no direction: zero force, target = d
            g = h2 * al * (kk + dn)
            qx = g * dx
            qy = g * dy
            qz = g * dz
        if inv_mass[b] > 0.0:
            r[b - o, 0] += qx
            r[b - o, 1] += qy
            r[b - o, 2] += qz
        if inv_mass[a] > 0.0:
            r[a - o, 0] -= qx
            r[a - o, 1] -= qy
            r[a - o, 2] -= qz


@njit
def _substep(c, h, x, v, alive, si, sj, rest, k, nu, mass, inv_mass, gravity, drag, wind, n_per, s_per,
             iterations, rho, bw, Lb, Ut, inv_diag, xn, base, r, xprev):
    o = c * n_per
    hd = 0.0 if drag is None else drag
    h2 = h * h
    gx = gravity[0]
    gy = gravity[1]
    gz = gravity[2]
    if wind is not None:
        gx += wind[c, 0]
        gy += wind[c, 1]
        gz += wind[c, 2]
    for i in range(n_per):
        p = o + i
        for d in range(3):
            xn[i, d] = x[p, d]
        if inv_mass[p] > 0.0:
            m = mass[p]
            base[i, 0] = m * (x[p, 0] + h * v[p, 0]) + h * hd * m * x[p, 0] + h2 * m * gx
            base[i, 1] = m * (x[p, 1] + h * v[p, 1]) + h * hd * m * x[p, 1] + h2 * m * gy
            base[i, 2] = m * (x[p, 2] + h * v[p, 2]) + h * hd * m * x[p, 2] + h2 * m * gz
        else:
            base[i, 0] = x[p, 0] + h * v[p, 0]
            base[i, 1] = x[p, 1] + h * v[p, 1]
            base[i, 2] = x[p, 2] + h * v[p, 2]
    # Kinematic neighbours: their (known) coupling goes to the right-hand side.
    for s in range(c * s_per, (c + 1) * s_per):
        a = si[s]
        b = sj[s]
        fa = inv_mass[a] > 0.0
        fb = inv_mass[b] > 0.0
        if fa != fb:
            w = h2 * alive[s] * (k[s] + nu[s] / h)
            f, q = (a - o, b - o) if fa else (b - o, a - o)
            base[f, 0] += w * base[q, 0]
            base[f, 1] += w * base[q, 1]
            base[f, 2] += w * base[q, 2]
    # Initial iterate y = x_n + h v_n (kinematic: their commanded position).
    for i in range(n_per):
        p = o + i
        for d in range(3):
            x[p, d] = xn[i, d] + h * v[p, d]
            xprev[i, d] = x[p, d]
    omega = 1.0
    for it in range(iterations):
        _local_global_rhs(c, n_per, s_per, h, x, xn, alive, si, sj, rest, k, nu, inv_mass, base, r)
        solve_cloth(Lb[c], Ut[c], inv_diag[c], r, n_per, bw)
        if rho > 0.0 and it > 0:
            omega = 2.0 / (2.0 - rho * rho) if it == 1 else 4.0 / (4.0 - rho * rho * omega)
        for i in range(n_per):
            p = o + i
            if inv_mass[p] > 0.0:
                for d in range(3):
                    if rho > 0.0 and it > 0:
                        xk = x[p, d]
                        xnew = omega * (CHEBYSHEV_GAMMA * (r[i, d] - xk) + xk - xprev[i, d]) + xprev[i, d]
                        xprev[i, d] = xk
                        x[p, d] = xnew
                    else:
                        xprev[i, d] = x[p, d]
                        x[p, d] = r[i, d]
    inv_h = 1.0 / h
    for i in range(n_per):
        p = o + i
        if inv_mass[p] > 0.0:
            for d in range(3):
                v[p, d] = (x[p, d] - xn[i, d]) * inv_h


@njit
def _needs_factor(c, s_per, alive, fact_alive, dirty):
    if dirty[c]:
        return True
    for s in range(c * s_per, (c + 1) * s_per):
        if alive[s] != fact_alive[s]:
            return True
    return False


@njit_parallel
def run_projective(n_sub, dt, x, v, alive, si, sj, rest, k, nu, mass, inv_mass, gravity, drag, wind,
                   n_per, planes, spheres, capsules, boxes, max_force, max_strain, iterations, rho, bw,
                   Lb, Ut, inv_diag, fact_alive, dirty, xn, base, r, xprev, factorisations):
    """All ``n_sub`` substeps of step ``dt`` for every cloth of the batch (``prange`` over cloths).

    ``Lb``, ``Ut``, ``inv_diag`` hold each cloth's factor, ``fact_alive`` the alive mask it was
    built with, ``dirty[c]`` forces a re-factor; ``xn``, ``base``, ``r``, ``xprev`` are per-cloth
    scratch ``(batch, n_per, 3)``. ``factorisations[c]`` counts the factorisations of cloth ``c``.
    """
    n_cloth = x.shape[0] // n_per
    s_per = si.shape[0] // n_cloth
    hd = 0.0 if drag is None else drag
    for c in prange(n_cloth):
        for _ in range(n_sub):
            if max_force is not None or max_strain is not None:
                _tear(c, s_per, x, v, alive, si, sj, rest, k, nu, max_force, max_strain)
            if _needs_factor(c, s_per, alive, fact_alive, dirty):
                factor_cloth(c, n_per, s_per, bw, si, sj, alive, k, nu, mass, inv_mass, dt, hd,
                                  Lb, Ut, inv_diag)
                for s in range(c * s_per, (c + 1) * s_per):
                    fact_alive[s] = alive[s]
                dirty[c] = False
                factorisations[c] += 1
            _substep(c, dt, x, v, alive, si, sj, rest, k, nu, mass, inv_mass, gravity, drag, wind, n_per,
                     s_per, iterations, rho, bw, Lb, Ut, inv_diag, xn[c], base[c], r[c], xprev[c])
            if planes is not None or spheres is not None or capsules is not None or boxes is not None:
                for p in range(c * n_per, (c + 1) * n_per):
                    if inv_mass[p] > 0.0:
                        collide_particle(p, x, v, planes, spheres, capsules, boxes, c)


def bandwidth(springs: np.ndarray) -> int:
    """Half-bandwidth of the spring Laplacian in the model's particle order."""
    return int(np.max(np.abs(springs[:, 1] - springs[:, 0]))) if springs.shape[0] else 0


DEFAULT_ITERATIONS = 10


def run_projective_fresh(n_sub, dt, x, v, alive, si, sj, rest, k, nu, fs, inc, inc_sign, mass, inv_mass,
                         gravity, drag, wind, n_per, planes, spheres, capsules, boxes, max_force,
                         max_strain, iterations=DEFAULT_ITERATIONS, rho=0.0):
    """The plain-driver form (signature of :func:`.integrate.run_semi_implicit`): factors every
    cloth on every call (no cache). :class:`ProjectiveStepper` is what the solver uses."""
    b = x.shape[0] // n_per
    springs = np.stack((np.asarray(si[: si.shape[0] // b]), np.asarray(sj[: sj.shape[0] // b])), axis=1)
    bw = bandwidth(springs)
    z3 = np.zeros((b, n_per, 3))
    run_projective(n_sub, dt, x, v, alive, si, sj, rest, k, nu, mass, inv_mass, gravity, drag, wind, n_per,
                   planes, spheres, capsules, boxes, max_force, max_strain, int(iterations), float(rho), bw,
                   np.zeros((b, n_per, bw + 1)), np.zeros((b, n_per, bw + 1)), np.zeros((b, n_per)),
                   np.zeros(si.shape[0]), np.ones(b, dtype=np.bool_), z3, z3.copy(), z3.copy(), z3.copy(),
                   np.zeros(b, dtype=np.int64))


class ProjectiveStepper:
    """Host side of the ``"projective"`` integrator: the factor cache of a :class:`Solver`.

    Called with the driver signature of :func:`.integrate.run_semi_implicit`; holds the per-cloth
    band factors and scratch, and :meth:`invalidate` marks cloths whose material changed.
    """

    def __init__(self, solver, iterations: int, rho: float = 0.0) -> None:
        m = solver.model
        b = solver.batch or 1
        n = m.n_particles
        self.iterations = int(iterations)
        self.rho = float(rho)
        self.bw = bandwidth(m.springs)
        self.Lb = np.zeros((b, n, self.bw + 1))
        self.Ut = np.zeros((b, n, self.bw + 1))
        self.inv_diag = np.zeros((b, n))
        self.fact_alive = np.zeros(b * m.n_springs)
        self.dirty = np.ones(b, dtype=np.bool_)
        self.xn = np.zeros((b, n, 3))
        self.base = np.zeros((b, n, 3))
        self.r = np.zeros((b, n, 3))
        self.xprev = np.zeros((b, n, 3))
        self.factorisations = np.zeros(b, dtype=np.int64)
        self.h = None

    def invalidate(self, rows=None) -> None:
        """Re-factor cloths ``rows`` (all if None) before their next substep."""
        if rows is None:
            self.dirty[:] = True
        else:
            self.dirty[rows] = True

    def __call__(self, n_sub, dt, x, v, alive, si, sj, rest, k, nu, fs, inc, inc_sign, mass, inv_mass,
                 gravity, drag, wind, n_per, planes, spheres, capsules, boxes, max_force, max_strain):
        if dt != self.h:
            self.dirty[:] = True
            self.h = dt
        run_projective(n_sub, dt, x, v, alive, si, sj, rest, k, nu, mass, inv_mass, gravity, drag, wind,
                       n_per, planes, spheres, capsules, boxes, max_force, max_strain, self.iterations,
                       self.rho, self.bw, self.Lb, self.Ut, self.inv_diag, self.fact_alive, self.dirty,
                       self.xn, self.base, self.r, self.xprev, self.factorisations)
