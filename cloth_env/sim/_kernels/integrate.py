"""Per-particle passes: gather spring forces, add gravity/drag/wind, integrate.

``fs`` has one extra zero row (index ``n_springs``) that padded incidence slots point to.
``wind`` is a force per unit mass per cloth, shape ``(batch, 3)``; particle p belongs to cloth
``p // n_per``. Kinematic particles (inverse mass 0) keep their velocity: 0 for pins, the
commanded velocity for the handle.
"""

from __future__ import annotations

from .._jit import njit, njit_parallel, prange
from .collide import collide_particle
from .springs import spring_forces


@njit
def _particle_force(p, v, fs, inc, inc_sign, mass, gravity, drag, wind, n_per):
    fx = 0.0
    fy = 0.0
    fz = 0.0
    for w in range(inc.shape[1]):
        s = inc[p, w]
        sg = inc_sign[p, w]
        fx += sg * fs[s, 0]
        fy += sg * fs[s, 1]
        fz += sg * fs[s, 2]
    m = mass[p]
    fx += m * gravity[0]
    fy += m * gravity[1]
    fz += m * gravity[2]
    if drag is not None:
        fx -= drag * m * v[p, 0]
        fy -= drag * m * v[p, 1]
        fz -= drag * m * v[p, 2]
    if wind is not None:
        b = p // n_per
        fx += m * wind[b, 0]
        fy += m * wind[b, 1]
        fz += m * wind[b, 2]
    return fx, fy, fz


@njit_parallel
def accelerations(v, fs, inc, inc_sign, mass, inv_mass, gravity, drag, wind, n_per, a):
    """``a = F / m`` for free particles, 0 for kinematic ones (used by the generic integrators)."""
    for p in prange(v.shape[0]):
        fx, fy, fz = _particle_force(p, v, fs, inc, inc_sign, mass, gravity, drag, wind, n_per)
        im = inv_mass[p]
        a[p, 0] = fx * im
        a[p, 1] = fy * im
        a[p, 2] = fz * im


@njit_parallel
def semi_implicit_update(x, v, fs, inc, inc_sign, mass, inv_mass, gravity, dt, drag, wind, n_per,
                         planes, spheres, capsules, boxes):
    """The report's loop for one substep: ``v += dt F/m`` then ``x += dt v``, then contacts."""
    for p in prange(x.shape[0]):
        fx, fy, fz = _particle_force(p, v, fs, inc, inc_sign, mass, gravity, drag, wind, n_per)
        im = inv_mass[p]
        vx = v[p, 0] + dt * im * fx
        vy = v[p, 1] + dt * im * fy
        vz = v[p, 2] + dt * im * fz
        x[p, 0] = x[p, 0] + dt * vx
        x[p, 1] = x[p, 1] + dt * vy
        x[p, 2] = x[p, 2] + dt * vz
        v[p, 0] = vx
        v[p, 1] = vy
        v[p, 2] = vz
        if im > 0.0:  # kinematic particles ignore colliders
            collide_particle(p, x, v, planes, spheres, capsules, boxes, p // n_per)


@njit
def run_semi_implicit(n_sub, dt, x, v, alive, si, sj, rest, k, nu, fs, inc, inc_sign, mass, inv_mass,
                      gravity, drag, wind, n_per, planes, spheres, capsules, boxes, max_force,
                      max_strain):
    """All substeps of one control step in one compiled call."""
    for _ in range(n_sub):
        spring_forces(x, v, alive, si, sj, rest, k, nu, fs, max_force, max_strain)
        semi_implicit_update(x, v, fs, inc, inc_sign, mass, inv_mass, gravity, dt, drag, wind, n_per,
                             planes, spheres, capsules, boxes)
