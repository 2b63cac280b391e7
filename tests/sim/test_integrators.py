"""Integrators: convergence order, stability limits, substep choice, implicit solve."""

import math

import numpy as np
import pytest

from cloth_env.bench.accuracy import ORDER_SWEEP, fit_order, rms_error, simulate, smooth_scene
from cloth_env.sim import (INTEGRATORS, ClothModel, ClothState, Control, Plane, Scene, Solver,
                           SpringFamily, Sphere, Tearing, build_grid_cloth)
from cloth_env.sim._kernels.integrators import CG_RTOL
from cloth_env.sim.model import _ell

EXPLICIT = [n for n, s in INTEGRATORS.items() if s.explicit]

T_ORDER = 0.5


@pytest.fixture(scope="module")
def order_reference():
    scene = smooth_scene(5, 5)
    return scene, simulate(scene, "rk4", 800, T_ORDER)[0].x


def test_every_integrator_is_in_the_order_sweep():
    assert set(ORDER_SWEEP) == set(INTEGRATORS)


@pytest.mark.parametrize("name", sorted(ORDER_SWEEP))
def test_fitted_order(order_reference, name):
    scene, x_ref = order_reference
    subs = ORDER_SWEEP[name]
    errors = [rms_error(simulate(scene, name, n, T_ORDER)[0].x, x_ref, scene.model.width) for n in subs]
    order = fit_order([0.05 / n for n in subs], errors)
    assert abs(order - INTEGRATORS[name].order) < 0.2, (errors, order)


def single_spring(k: float, nu: float, m: float = 0.01, length: float = 0.1) -> Scene:
    """Two free particles joined by one spring: ω² = 2k/m and c = 2ν/m exactly (the Gershgorin
    bounds of the model are exact here)."""
    x0 = np.array([[0.0, 0.0, 0.0], [length, 0.0, 0.0]])
    springs = np.array([[0, 1]])
    inc, sign = _ell(2, springs)
    model = ClothModel(rows=1, cols=2, width=length, height=length, x0=x0, mass=np.full(2, m),
                       inv_mass=np.full(2, 1.0 / m), springs=springs, rest_length=np.array([length]),
                       stiffness=np.array([k]), damping=np.array([nu]), family=np.zeros(1, np.int8),
                       pinned=np.zeros(0, np.int64), handle=-1, incidence=inc, incidence_sign=sign)
    return Scene(model, gravity=(0.0, 0.0, 0.0), drag=None)


def amplitude_growth(scene: Scene, name: str, h: float, steps: int) -> float:
    """Oscillation amplitude after ``steps`` steps of size h over the initial one (inf: NaN)."""
    model = scene.model
    # One control step of `steps` substeps: the drivers' substep loop is what is analysed
    # (velocity Verlet reuses the end-of-substep force inside it).
    solver = Solver(scene, h * steps, substeps=steps, integrator=name, allow_unstable=True,
                    on_nonfinite="flag")
    st = solver.make_state()
    a0 = 1e-3 * model.rest_length[0]
    st.x[1, 0] += a0
    omega = math.sqrt(2 * model.stiffness[0] / model.mass[0])
    if not solver.step(st).finite.all():
        return math.inf
    stretch = abs(np.linalg.norm(st.x[1] - st.x[0]) - model.rest_length[0])
    return max(stretch, np.linalg.norm(st.v[1] - st.v[0]) / omega) / a0


# Damping ratio 0 and ≈ 0.45; undamped forward Euler has no stable step at all (its own test below).
@pytest.mark.parametrize("name,k,nu", [(n, 10.0, nu) for n in EXPLICIT for nu in (0.0, 0.2)
                                       if not (n == "explicit_euler" and nu == 0.0)])
def test_single_spring_stability_limit_matches_theory(name, k, nu):
    scene = single_spring(k, nu)
    omega, c = math.sqrt(2 * k / 0.01), 2 * nu / 0.01
    h_star = INTEGRATORS[name].stability(omega, c)
    solver = Solver(scene, 0.05, integrator=name)
    assert solver.h_max == pytest.approx(h_star, rel=1e-9)
    if name in ("semi_implicit", "verlet") and nu == 0.0:
        assert h_star == pytest.approx(2.0 / omega, rel=1e-6)
    if name == "rk4" and nu == 0.0:
        assert h_star == pytest.approx(2.0 * math.sqrt(2.0) / omega, rel=1e-6)
    steps = 4000
    # Bounded (the invariant ellipse of a symplectic map near its limit is elongated ≈ 2.3×).
    assert amplitude_growth(scene, name, 0.9 * h_star, steps) < 5.0
    assert amplitude_growth(scene, name, 1.1 * h_star, steps) > 100.0


def test_explicit_euler_without_damping_is_refused():
    scene = single_spring(10.0, 0.0)
    with pytest.raises(ValueError, match="unstable at every step size"):
        Solver(scene, 0.01, integrator="explicit_euler")
    assert amplitude_growth(scene, "explicit_euler", 1e-3, 4000) > 1.5  # and it does blow up


@pytest.mark.parametrize("name", EXPLICIT)
def test_forced_unstable_step_is_refused_and_auto_substeps_suffice(name):
    scene = Scene(build_grid_cloth(6, 6), colliders=(Plane(),))
    with pytest.raises(ValueError, match="stability"):
        Solver(scene, 0.05, substeps=1, integrator=name)
    solver = Solver(scene, 0.05, integrator=name)
    assert solver.h <= solver.safety * solver.h_max * (1 + 1e-12)
    assert solver.h > 0.5 * solver.safety * solver.h_max  # the fewest that keep the margin
    st = solver.make_state()
    for _ in range(4):
        solver.step(st, control=Control((0.2, 0.2, 0.0)))
    assert st.is_finite()


@pytest.mark.parametrize("name", ["implicit_euler", "xpbd", "projective"])
def test_unconditionally_stable_integrators_default_to_one_substep(name):
    solver = Solver(Scene(build_grid_cloth(4, 4)), 0.05, integrator=name)
    assert solver.substeps == 1 and math.isinf(solver.h_max)


def test_implicit_stable_at_30hz_with_stiffest_cloth_of_the_map():
    k = 1e7  # the map's stiffest cloth (8×8, cloth_env.bench.stability.map_scene)
    model = build_grid_cloth(8, 8, structural=SpringFamily(k, 0.01), shear=SpringFamily(k / 2, 0.005),
                             bending=SpringFamily(k / 10, 0.002))
    scene = Scene(model, colliders=(Plane(), Sphere(center=(0.25, 0.3, 0.2), radius=0.15)))
    solver = Solver(scene, 1 / 30, integrator="implicit_euler")
    st = solver.make_state()
    for i in range(45):
        # Swing the handle towards the pin and forward: the cloth folds without being stretched.
        hv = (-0.2, 0.3, 0.0) if i < 30 else (0.0, 0.0, 0.0)
        solver.step(st, control=Control(hv))
    assert st.is_finite()
    # The stiff cloth moves as a near-inextensible sheet: small stretch, bounded speed.
    lengths = np.linalg.norm(st.x[model.springs[:, 1]] - st.x[model.springs[:, 0]], axis=1)
    assert np.max(lengths / model.rest_length - 1) < 0.02
    assert np.abs(st.v).max() < 10.0
    assert np.all(np.abs(st.x) < 3.0)


def _dense_implicit_step(model, scene, x, v, h):
    """NumPy reference of the Baraff–Witkin step with dense matrices."""
    n = model.n_particles
    f = np.zeros((n, 3))
    K = np.zeros((3 * n, 3 * n))
    D = np.zeros((3 * n, 3 * n))
    for (a, b), L, k, nu in zip(model.springs, model.rest_length, model.stiffness, model.damping):
        d = x[b] - x[a]
        length = np.linalg.norm(d)
        u = d / length
        fa = (k * (length - L) + nu * (v[b] - v[a]) @ u) * u
        f[a] += fa
        f[b] -= fa
        c = min(max(1 - L / length, 0.0), 1.0)
        J = k * c * np.eye(3) + k * (1 - c) * np.outer(u, u)
        Dv = nu * np.outer(u, u)
        for M, blk in ((K, J), (D, Dv)):
            M[3 * a:3 * a + 3, 3 * b:3 * b + 3] += blk
            M[3 * b:3 * b + 3, 3 * a:3 * a + 3] += blk
            M[3 * a:3 * a + 3, 3 * a:3 * a + 3] -= blk
            M[3 * b:3 * b + 3, 3 * b:3 * b + 3] -= blk
    m3 = np.repeat(model.mass, 3)
    f += model.mass[:, None] * np.asarray(scene.gravity) - scene.drag * model.mass[:, None] * v
    D -= np.diag(scene.drag * m3)
    A = np.diag(m3) - h * D - h * h * K
    rhs = h * (f.ravel() + h * K @ v.ravel())
    free = np.repeat(model.inv_mass > 0, 3)
    dv = np.zeros(3 * n)
    dv[free] = np.linalg.solve(A[np.ix_(free, free)], rhs[free])
    v_new = v + dv.reshape(n, 3)
    return x + h * v_new, v_new


def test_implicit_step_matches_dense_solve():
    model = build_grid_cloth(4, 4)
    scene = Scene(model)
    rng = np.random.default_rng(0)
    st = ClothState.from_model(model)
    st.x += 0.01 * rng.standard_normal(st.x.shape)
    st.v += 0.1 * rng.standard_normal(st.v.shape)
    st.v[model.pinned] = 0.0
    hv = np.array([0.1, -0.2, 0.3])
    st.v[model.handle] = hv
    x_ref, v_ref = _dense_implicit_step(model, scene, st.x.copy(), st.v.copy(), 0.02)
    Solver(scene, 0.02, integrator="implicit_euler").step(st, control=Control(hv))
    scale = np.abs(v_ref - ClothState.from_model(model).v).max()
    assert np.abs(st.v - v_ref).max() < 100 * CG_RTOL * max(scale, 1.0)
    assert np.abs(st.x - x_ref).max() < 100 * CG_RTOL * max(scale, 1.0)


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_contacts_and_tearing_in_every_integrator(name):
    """Same colliders and tearing for all: no free particle ends inside the sphere or below the
    ground, a yank tears springs, and the state stays finite."""
    model = build_grid_cloth(6, 6)
    sphere = Sphere(center=(0.25, 0.2, 0.5), radius=0.15)
    scene = Scene(model, colliders=(Plane(), sphere), tearing=Tearing(max_force=2.0))
    solver = Solver(scene, 0.05, integrator=name, substeps=40 if name == "xpbd" else None)
    st = solver.make_state()
    torn = 0
    for i in range(30):
        hv = (0.0, 1.0, 0.0) if i < 10 else (6.0, 0.0, 3.0)
        torn += int(solver.step(st, control=Control(hv)).torn[0])
    assert st.is_finite()
    free = model.inv_mass > 0
    d = np.linalg.norm(st.x[free] - np.asarray(sphere.center), axis=1)
    assert d.min() >= sphere.radius - 1e-9
    assert st.x[free, 2].min() >= -1e-9
    assert torn > 0 and torn == model.n_springs - int(st.alive.sum())


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_kinematic_particles_follow_their_commands(name):
    model = build_grid_cloth(4, 4)
    solver = Solver(Scene(model), 0.05, integrator=name, substeps=10 if name == "xpbd" else None)
    st = solver.make_state()
    hv = np.array([0.1, 0.2, -0.1])
    for _ in range(3):
        solver.step(st, control=Control(hv))
    np.testing.assert_allclose(st.x[model.handle], model.x0[model.handle] + 0.15 * hv, atol=1e-12)
    np.testing.assert_array_equal(st.x[model.pinned], model.x0[model.pinned])


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_batched_equals_single(name):
    model = build_grid_cloth(4, 4)
    scene = Scene(model, colliders=(Plane(),))
    kw = dict(substeps=10) if name == "xpbd" else {}
    single = Solver(scene, 0.05, integrator=name, **kw)
    batched = Solver(scene, 0.05, integrator=name, batch=2, **kw)
    s1, s2 = single.make_state(), batched.make_state()
    hv = np.array([[0.1, 0.2, 0.0], [0.0, -0.3, 0.1]])
    for _ in range(3):
        single.step(s1, control=Control(hv[1]))
        batched.step(s2, control=Control(hv))
    # Implicit Euler solves both cloths in one CG (one stopping test), so equal to CG tolerance.
    tol = 1e-6 if name == "implicit_euler" else 1e-12
    np.testing.assert_allclose(s2.x[1], s1.x, atol=tol)
