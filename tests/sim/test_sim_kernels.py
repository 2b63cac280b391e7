"""Each compiled kernel, and Solver.step, equals the NumPy reference in tests/naive.py to 1e-12.

Kernels are called exactly as ``Solver`` calls them, with the arrays ``Solver._pack`` builds (flat
over all cloths of a batch), on random perturbed states with a few springs already torn.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests import naive
from cloth_env.sim import (Box, Capsule, ClothModel, Control, Plane, Scene, Solver, Sphere, SpringFamily,
                           Tearing, Wind, build_grid_cloth)
from cloth_env.sim._kernels.collide import collide
from cloth_env.sim._kernels.integrate import accelerations, semi_implicit_update
from cloth_env.sim._kernels.springs import spring_forces
from cloth_env.sim.model import _ell

TOL = dict(rtol=1e-12, atol=1e-12)
BATCHES = [None, 3]

# Colliders that each cut through the hanging 7×6 cloth (x ∈ [0, 0.3], z ∈ [0.7, 1]).
COLLIDERS = (
    Plane(normal=(0.0, 0.0, 1.0), offset=0.78, mu=0.4),
    Plane(normal=(1.0, 0.0, 0.2), offset=0.02, mu=float("inf")),
    Sphere(center=(0.15, 0.01, 0.85), radius=0.06, mu=0.6),
    Sphere(center=(0.27, -0.02, 0.95), radius=0.05, mu=float("inf")),
    Capsule(a=(0.05, -0.03, 0.9), b=(0.25, 0.03, 0.92), radius=0.03, mu=0.3),
    Box(center=(0.1, 0.0, 0.75), half_extents=(0.05, 0.04, 0.04), mu=0.2),
)


def model(**kw):
    kw.setdefault("structural", SpringFamily(80.0, 0.05))
    kw.setdefault("shear", SpringFamily(30.0, 0.02))
    kw.setdefault("bending", SpringFamily(5.0, 0.01))
    return build_grid_cloth(7, 6, 0.3, 0.3, mass=0.05, pinned=("top_left", "bottom_left"), **kw)


def random_state(solver, seed):
    """Perturbed positions (±30 % of the spacing), random velocities, ~10 % of springs torn."""
    rng = np.random.default_rng(seed)
    st = solver.make_state()
    m = solver.model
    st.x[...] += rng.uniform(-0.3, 0.3, st.x.shape) * m.spacing
    st.v[...] = rng.normal(0.0, 0.5, st.v.shape)
    st.alive[...] = (rng.random(st.alive.shape) > 0.1).astype(float)
    return st


def per_cloth(solver, a):
    """(B·n, ...) flat kernel array → list of per-cloth arrays."""
    b = solver.batch or 1
    return list(a.reshape(b, -1, *a.shape[1:]))


def tear_thresholds(m, x, v, quantile):
    """Force and strain thresholds between the current values, so that some but not all springs tear."""
    fs, _ = naive.spring_forces(x, v, np.ones(m.n_springs), m.springs, m.rest_length, m.stiffness, m.damping)
    strain = np.linalg.norm(x[m.springs[:, 1]] - x[m.springs[:, 0]], axis=1) / m.rest_length - 1.0
    return float(np.quantile(np.linalg.norm(fs, axis=1), quantile)), float(np.quantile(strain, quantile))


@pytest.mark.parametrize("batch", BATCHES)
@pytest.mark.parametrize("tear", ["none", "force", "strain", "both"])
def test_spring_forces_match_reference(batch, tear):
    m = model()
    sol = Solver(Scene(m), dt=0.01, batch=batch)
    st = random_state(sol, seed=1)
    fmax, smax = tear_thresholds(m, st.x.reshape(-1, 3), st.v.reshape(-1, 3), 0.8)
    max_force = fmax if tear in ("force", "both") else None
    max_strain = smax if tear in ("strain", "both") else None
    x, v = st.x.reshape(-1, 3), st.v.reshape(-1, 3)
    alive = st.alive.reshape(-1).copy()
    fs = np.full_like(sol._fs, np.nan)
    fs[-1] = 0.0
    spring_forces(x, v, alive, sol._si, sol._sj, sol._rest, sol._k, sol._nu, fs, max_force, max_strain)
    assert fs[-1].tolist() == [0.0, 0.0, 0.0], "padding row must stay zero"
    got_fs = per_cloth(sol, fs[:-1])
    got_alive = per_cloth(sol, alive)
    n_torn = 0
    for c, (xc, vc, ac) in enumerate(zip(per_cloth(sol, x), per_cloth(sol, v), per_cloth(sol, st.alive.reshape(-1)))):
        ref_fs, ref_alive = naive.spring_forces(xc, vc, ac, m.springs, m.rest_length, m.stiffness,
                                                m.damping, max_force, max_strain)
        np.testing.assert_allclose(got_fs[c], ref_fs, **TOL)
        np.testing.assert_array_equal(got_alive[c], ref_alive)
        n_torn += int(ac.sum() - ref_alive.sum())
    assert (n_torn > 0) == (tear != "none"), "the thresholds must tear some springs (and only when set)"


@pytest.mark.parametrize("batch", BATCHES)
@pytest.mark.parametrize("drag,wind", [(None, None), (0.3, True)])
def test_accelerations_match_reference(batch, drag, wind):
    m = model()
    sc = Scene(m, drag=drag, wind=Wind(force_density=(0.2, 0.5, -0.1)) if wind else None,
               gravity=(0.1, -0.2, -9.81))
    sol = Solver(sc, dt=0.01, batch=batch)
    st = random_state(sol, seed=2)
    x, v = st.x.reshape(-1, 3), st.v.reshape(-1, 3)
    alive = st.alive.reshape(-1).copy()
    fs = sol._fs.copy()
    spring_forces(x, v, alive, sol._si, sol._sj, sol._rest, sol._k, sol._nu, fs, None, None)
    b = sol.batch or 1
    w = None
    if wind:  # a different wind per cloth, as a vector env would send
        w = np.ascontiguousarray(sol._wind_per_mass * (1.0 + np.arange(b))[:, None])
    a = np.full_like(x, np.nan)
    accelerations(v, fs, sol._inc, sol._inc_sign, sol._mass, sol._inv_mass, sol._gravity, sol._drag, w,
                  m.n_particles, a)
    for c, (xc, vc, ac) in enumerate(zip(per_cloth(sol, x), per_cloth(sol, v), per_cloth(sol, st.alive.reshape(-1)))):
        ref_fs, _ = naive.spring_forces(xc, vc, ac, m.springs, m.rest_length, m.stiffness, m.damping)
        f = naive.particle_forces(xc, vc, ref_fs, m.springs, m.mass, sc.gravity, drag,
                                  None if w is None else w[c])
        np.testing.assert_allclose(per_cloth(sol, a)[c], f * m.inv_mass[:, None], **TOL)


def _colliders(kinds):
    return tuple(c for c in COLLIDERS if type(c).__name__ in kinds)


# Each kind with its None-pruned alternative; every Numba specialisation costs seconds of compile.
COLLIDER_SETS = [(), ("Plane", "Sphere", "Capsule", "Box")]


@pytest.mark.parametrize("batch", BATCHES)
@pytest.mark.parametrize("kinds", COLLIDER_SETS, ids=lambda k: "+".join(k) or "none")
def test_collide_matches_reference(batch, kinds):
    m = model()
    sol = Solver(Scene(m, colliders=_colliders(kinds)), dt=0.01, batch=batch)
    st = random_state(sol, seed=3)
    x, v = st.x.reshape(-1, 3).copy(), st.v.reshape(-1, 3).copy()
    collide(x, v, sol._inv_mass, *sol._colliders)
    hits = 0
    for c, (x0, v0) in enumerate(zip(per_cloth(sol, st.x.reshape(-1, 3)), per_cloth(sol, st.v.reshape(-1, 3)))):
        xr, vr = x0.copy(), v0.copy()
        naive.collide(xr, vr, m.inv_mass, sol.scene.colliders)
        np.testing.assert_allclose(per_cloth(sol, x)[c], xr, **TOL)
        np.testing.assert_allclose(per_cloth(sol, v)[c], vr, **TOL)
        hits += int(np.sum(np.any(xr != x0, axis=1)))
    assert (hits > 0) == bool(kinds), "the colliders must touch some particles"


@pytest.mark.parametrize("batch", BATCHES)
@pytest.mark.parametrize("kinds", [(), ("Plane", "Sphere", "Capsule", "Box")], ids=["free", "all"])
def test_semi_implicit_update_matches_reference(batch, kinds):
    m = model()
    sc = Scene(m, drag=0.2, wind=Wind(), colliders=_colliders(kinds))
    sol = Solver(sc, dt=0.01, batch=batch)
    st = random_state(sol, seed=4)
    x, v = st.x.reshape(-1, 3), st.v.reshape(-1, 3)
    alive = st.alive.reshape(-1).copy()
    fs = sol._fs.copy()
    spring_forces(x, v, alive, sol._si, sol._sj, sol._rest, sol._k, sol._nu, fs, None, None)
    xk, vk = x.copy(), v.copy()
    semi_implicit_update(xk, vk, fs, sol._inc, sol._inc_sign, sol._mass, sol._inv_mass, sol._gravity, sol.h,
                         sol._drag, sol._wind_per_mass, m.n_particles, *sol._colliders)
    w = naive.wind_per_mass(sc, sc.wind.force_density)
    for c, (xc, vc, ac) in enumerate(zip(per_cloth(sol, x), per_cloth(sol, v), per_cloth(sol, alive))):
        xr, vr, _ = naive.substep(xc, vc, ac, m, sol.h, sc.gravity, sc.drag, w, sc.colliders)
        np.testing.assert_allclose(per_cloth(sol, xk)[c], xr, **TOL)
        np.testing.assert_allclose(per_cloth(sol, vk)[c], vr, **TOL)


SCENES = {
    "plain": dict(drag=None),
    "drag+wind": dict(drag=0.5, wind=Wind(force_density=(0.1, 0.8, 0.0))),
    "tearing": dict(tearing=Tearing(max_force=0.5, max_strain=0.15)),
    "colliders": dict(colliders=COLLIDERS),
    "everything": dict(drag=0.5, wind=Wind(), tearing=Tearing(max_force=0.5, max_strain=0.15), colliders=COLLIDERS),
}


# batch=3 for the two extreme scenes only: each (scene, batch) pair is its own JIT specialisation.
STEP_CASES = [(name, None) for name in SCENES] + [("plain", 3), ("everything", 3)]


@pytest.mark.parametrize("name,batch", STEP_CASES)
def test_solver_step_matches_reference(name, batch):
    m = model()
    sc = Scene(m, **SCENES[name])
    sol = Solver(sc, dt=0.01, substeps=10, batch=batch)
    st = random_state(sol, seed=5)
    b = batch or 1
    hv = np.array([[0.3, -0.2, 0.1]]) * (1.0 + np.arange(b))[:, None]  # a different command per cloth
    # A batch with wind gets a different wind per cloth through Control.wind (a vector env's gusts).
    wind = np.array([[0.0, 1.0, 0.0], [0.5, 0.0, 0.0], [0.0, -2.0, 0.3]]) if batch and sc.wind else None
    ref = [(xc.copy(), vc.copy(), ac.copy()) for xc, vc, ac in
           zip(st.x.reshape(b, -1, 3), st.v.reshape(b, -1, 3), st.alive.reshape(b, -1))]
    torn_total = 0
    for _ in range(3):
        info = sol.step(st, control=Control(handle_velocity=hv if batch else hv[0], wind=wind))
        for c in range(b):
            xr, vr, ar, torn = naive.control_step(sc, *ref[c], sol.dt, sol.substeps, hv[c],
                                                  None if wind is None else wind[c])
            ref[c] = (xr, vr, ar)
            assert info.torn[c] == torn
            torn_total += torn
    for c in range(b):
        np.testing.assert_allclose(st.x.reshape(b, -1, 3)[c], ref[c][0], **TOL)
        np.testing.assert_allclose(st.v.reshape(b, -1, 3)[c], ref[c][1], **TOL)
        np.testing.assert_array_equal(st.alive.reshape(b, -1)[c], ref[c][2])
    assert np.allclose(st.t, 3 * sol.dt, rtol=0, atol=1e-15)
    if sc.tearing is not None:
        assert torn_total > 0, "the tearing scenes must actually tear"


def test_solver_step_matches_reference_general_model():
    """A model the grid stencil cannot express (an extra spring across three columns) takes the
    general kernels; same reference, all features on."""
    g = model()
    springs = np.concatenate([g.springs, [[0, 3], [8, 20]]])
    x0 = g.x0
    rest = np.linalg.norm(x0[springs[:, 1]] - x0[springs[:, 0]], axis=1)
    inc, sign = _ell(g.n_particles, springs)
    m = ClothModel(rows=g.rows, cols=g.cols, width=g.width, height=g.height, x0=x0, mass=g.mass.copy(),
                   inv_mass=g.inv_mass.copy(), springs=springs, rest_length=rest,
                   stiffness=np.append(g.stiffness, [20.0, 20.0]), damping=np.append(g.damping, [0.01, 0.01]),
                   family=np.append(g.family, [0, 0]).astype(np.int8), pinned=g.pinned.copy(), handle=g.handle,
                   incidence=inc, incidence_sign=sign)
    sc = Scene(m, **SCENES["everything"])
    sol = Solver(sc, dt=0.01, substeps=10)
    st = random_state(sol, seed=8)
    x, v, alive = st.x.copy(), st.v.copy(), st.alive.copy()
    hv = np.array([0.2, 0.1, -0.3])
    for _ in range(3):
        info = sol.step(st, control=Control(handle_velocity=hv))
        x, v, alive, torn = naive.control_step(sc, x, v, alive, sol.dt, sol.substeps, hv)
        assert info.torn[0] == torn
    np.testing.assert_allclose(st.x, x, **TOL)
    np.testing.assert_allclose(st.v, v, **TOL)
    np.testing.assert_array_equal(st.alive, alive)
