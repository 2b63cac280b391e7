"""Projective dynamics ("projective"): kernels against a dense NumPy reference, convergence to
backward Euler, stiff cloths, re-factoring on tears and new parameters, batches, bad input."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from cloth_env.sim import (ClothParams, ClothState, Control, Plane, Scene, Solver, SpringFamily, Sphere,
                           Tearing, Wind, build_grid_cloth)
from cloth_env.sim._kernels.projective import factor_cloth
from cloth_env.sim._validate import ArgumentTypeError

DAMPING = (SpringFamily(100.0, 0.3), SpringFamily(50.0, 0.1), SpringFamily(10.0, 0.05))


@pytest.fixture
def one_thread():
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(before)


def dashpot_model(n=5):
    """Strong dashpots, so the transverse-dashpot splitting of the local step is exercised."""
    return build_grid_cloth(n, n, 0.3, 0.3, structural=DAMPING[0], shear=DAMPING[1], bending=DAMPING[2])


def perturbed_state(model, seed=0, hv=(0.1, -0.2, 0.3)):
    rng = np.random.default_rng(seed)
    st = ClothState.from_model(model)
    st.x += 0.01 * rng.standard_normal(st.x.shape)
    st.v += 0.2 * rng.standard_normal(st.v.shape)
    st.x[model.pinned] = model.x0[model.pinned]
    st.v[model.pinned] = 0.0
    st.v[model.handle] = hv
    return st


# -- NumPy references -------------------------------------------------------------------------
def dense_pd(model, x, v, h, n_sub, iterations, drag=0.0, gravity=(0.0, 0.0, -9.81), wind=(0.0, 0.0, 0.0),
             alive=None, rho=0.0, gamma=0.9):
    """Projective dynamics with a dense matrix: kinematic particles eliminated by moving their
    columns to the right-hand side (the kernel uses identity rows instead)."""
    x, v = x.copy(), v.copy()
    a, b = model.springs.T
    k, nu, L0, m = model.stiffness, model.damping, model.rest_length, model.mass
    alive = np.ones(model.n_springs) if alive is None else alive
    w = alive * (k + nu / h)
    n = model.n_particles
    A = np.diag(m * (1.0 + h * drag))
    for s in range(model.n_springs):
        A[a[s], a[s]] += h * h * w[s]
        A[b[s], b[s]] += h * h * w[s]
        A[a[s], b[s]] -= h * h * w[s]
        A[b[s], a[s]] -= h * h * w[s]
    f = model.inv_mass > 0
    kin = ~f
    A_ff, A_fk = A[np.ix_(f, f)], A[np.ix_(f, kin)]
    f_ext = m[:, None] * (np.asarray(gravity) + np.asarray(wind))
    for _ in range(n_sub):
        xn = x.copy()
        y = xn + h * v
        it_x, prev = y.copy(), y.copy()
        omega = 1.0
        for it in range(iterations):
            d = it_x[b] - it_x[a]
            length = np.linalg.norm(d, axis=1)
            u = d / length[:, None]
            rel = np.sum((d - (xn[b] - xn[a])) * u, axis=1)
            p = ((k * L0)[:, None] * u + (nu / h)[:, None] * (d - rel[:, None] * u)) / (k + nu / h)[:, None]
            jp = np.zeros((n, 3))
            np.add.at(jp, b, w[:, None] * p)
            np.add.at(jp, a, -w[:, None] * p)
            rhs = m[:, None] * y + h * drag * m[:, None] * xn + h * h * (jp + f_ext)
            new = y.copy()
            new[f] = np.linalg.solve(A_ff, rhs[f] - A_fk @ y[kin])
            if rho > 0 and it > 0:
                omega = 2.0 / (2.0 - rho ** 2) if it == 1 else 4.0 / (4.0 - rho ** 2 * omega)
                new[f] = omega * (gamma * (new[f] - it_x[f]) + it_x[f] - prev[f]) + prev[f]
            prev, it_x = it_x, new
        v[f] = (it_x[f] - xn[f]) / h
        x = it_x
    return x, v


def newton_backward_euler(model, x, v, h, drag=0.0, gravity=(0.0, 0.0, -9.81)):
    """Nonlinear backward Euler (spring and dashpot at the end of the step), solved by SciPy."""
    from scipy.optimize import root

    a, b = model.springs.T
    m = model.mass
    f = model.inv_mass > 0
    y = x + h * v

    def residual(xf):
        xe = y.copy()
        xe[f] = xf.reshape(-1, 3)
        ve = (xe - x) / h
        d = xe[b] - xe[a]
        length = np.linalg.norm(d, axis=1)
        u = d / length[:, None]
        fs = (model.stiffness * (length - model.rest_length)
              + model.damping * np.sum((ve[b] - ve[a]) * u, axis=1))[:, None] * u
        force = np.zeros_like(xe)
        np.add.at(force, a, fs)
        np.add.at(force, b, -fs)
        force += m[:, None] * np.asarray(gravity) - drag * m[:, None] * ve
        return (m[:, None] * (xe - y) - h * h * force)[f].ravel()

    sol = root(residual, y[f].ravel(), method="hybr", tol=1e-13)
    assert np.abs(residual(sol.x)).max() < 1e-15, sol.message  # (forces ~1e-4 N·s²)
    xe = y.copy()
    xe[f] = sol.x.reshape(-1, 3)
    return xe, (xe - x) / h


# -- kernels ----------------------------------------------------------------------------------
@pytest.mark.parametrize("iterations,rho", [(1, 0.0), (7, 0.0), (7, 0.6)])
def test_kernel_matches_dense_reference(iterations, rho):
    model = dashpot_model()
    scene = Scene(model, drag=0.3, wind=Wind((0.2, 0.4, -0.1)))
    st = perturbed_state(model)
    hv = st.v[model.handle].copy()
    density = model.total_mass / (model.width * model.height)
    x_ref, v_ref = dense_pd(model, st.x, st.v, 0.01, 3, iterations, drag=0.3,
                            wind=np.array([0.2, 0.4, -0.1]) / density, rho=rho)
    sol = Solver(scene, 0.03, substeps=3, integrator="projective", iterations=iterations,
                 chebyshev_rho=rho or None)
    sol.step(st, control=Control(hv))
    assert np.abs(x_ref - model.x0).max() > 1e-3  # it moved
    np.testing.assert_allclose(st.x, x_ref, rtol=0, atol=1e-11)
    np.testing.assert_allclose(st.v, v_ref, rtol=0, atol=1e-9)


def test_converges_to_nonlinear_backward_euler():
    """The fixed point is backward Euler with the nonlinear spring and dashpot at x_{n+1};
    Chebyshev acceleration reaches it in far fewer iterations."""
    model = dashpot_model()
    st = perturbed_state(model, seed=1)
    x_be, v_be = newton_backward_euler(model, st.x, st.v, 0.02, drag=0.1)

    def error(it, rho=None):
        s = st.copy()
        Solver(Scene(model, drag=0.1), 0.02, integrator="projective", iterations=it, chebyshev_rho=rho).step(
            s, control=Control(s.v[model.handle]))
        return np.abs(s.x - x_be).max(), np.abs(s.v - v_be).max()

    errs = [error(it)[0] for it in (1, 10, 100, 2500)]
    assert all(e1 < e0 for e0, e1 in zip(errs, errs[1:])), errs
    assert errs[0] > 1e-3 and errs[-1] < 1e-11, errs
    assert error(2500)[1] < 1e-9
    plain, cheb = error(200)[0], error(200, 0.99)[0]
    assert cheb < 1e-9 and cheb < 1e-4 * plain, (plain, cheb)


def test_converges_to_implicit_euler_cg_as_iterations_grow():
    """PD converges to nonlinear backward Euler, CG solves it linearised at x_n: as iterations
    grow the distance to CG falls to a floor (that linearisation difference, O(h)) that is small
    against the first-order error both share (vs a fine RK4 run)."""
    model = build_grid_cloth(5, 5, 0.3, 0.3)
    scene = Scene(model, colliders=())

    def run(name, substeps=None, **kw):
        s = Solver(scene, 0.01, integrator=name, substeps=substeps, **kw)
        st = s.make_state()
        for i in range(30):
            s.step(st, control=Control((0.2, 0.1, 0.0) if i < 15 else (0.0, 0.0, 0.0)))
        return st.x

    x_cg = run("implicit_euler")
    err_cg = np.abs(x_cg - run("rk4", substeps=200)).max()
    dist = [np.abs(run("projective", iterations=it) - x_cg).max() for it in (1, 3, 10, 100)]
    assert all(d1 < d0 for d0, d1 in zip(dist, dist[1:])), dist
    assert dist[0] > 0.5 * err_cg and dist[-1] < 0.15 * err_cg, (dist, err_cg)


# -- stiff cloths -----------------------------------------------------------------------------
@pytest.mark.parametrize("substeps", [1, 3])
def test_stiff_cloth_stays_finite_and_bounded(substeps):
    """100× the default stiffness (k = 1e4/5e3/1e3 N/m) at 1 and 3 substeps per 0.05 s, dragged
    around a sphere: finite, bounded speed, no runaway stretch. Semi-implicit Euler at the same
    steps blows up (the test can tell)."""
    model = build_grid_cloth(16, 16, structural=SpringFamily(1e4, 1.0), shear=SpringFamily(5e3, 0.5),
                             bending=SpringFamily(1e3, 0.2))
    scene = Scene(model, colliders=(Plane(), Sphere(center=(0.25, 0.3, 0.2), radius=0.15)))

    def run(name):
        sol = Solver(scene, 0.05, substeps=substeps, integrator=name, allow_unstable=True, on_nonfinite="flag")
        st = sol.make_state()
        peak = 0.0
        for i in range(60):
            hv = (-0.3, 0.5, -0.2) if i < 20 else ((0.3, -0.2, 0.1) if i < 40 else (0.0, 0.0, 0.0))
            if not sol.step(st, control=Control(hv)).finite.all():
                return st, np.inf
            peak = max(peak, float(np.abs(st.v).max()))
        return st, peak

    st, peak = run("projective")
    assert st.is_finite() and peak < 5.0, peak
    stretch = np.linalg.norm(st.x[model.springs[:, 1]] - st.x[model.springs[:, 0]], axis=1) / model.rest_length
    assert stretch.max() < 1.5 and np.all(np.abs(st.x) < 2.0)
    free = model.inv_mass > 0
    assert st.x[free, 2].min() >= -1e-9
    _, peak_si = run("semi_implicit")
    assert not peak_si < 5.0


# -- factor cache -----------------------------------------------------------------------------
def tearing_scene(model):
    return Scene(model, colliders=(Plane(),), tearing=Tearing(max_force=1.0, max_strain=None))


def test_refactor_on_tear_equals_a_fresh_solver():
    model = build_grid_cloth(6, 6)
    scene = tearing_scene(model)
    sol = Solver(scene, 0.05, integrator="projective")  # 1 substep: one tear test per step
    st = sol.make_state()
    hv = Control((3.0, 0.0, 2.0))
    for _ in range(40):  # step until a step tears
        before = st.copy()
        n_fact = int(sol._driver.factorisations[0])
        if sol.step(st, control=hv).torn[0] > 0:
            break
    assert before.alive.sum() > st.alive.sum()
    assert sol._driver.factorisations[0] == n_fact + 1  # re-factored within the step
    # A fresh solver (factored once, with the torn springs) from the same start: identical.
    ref = before.copy()
    ref.alive[:] = st.alive
    fresh = Solver(scene, 0.05, integrator="projective")
    fresh.step(ref, control=hv)
    np.testing.assert_array_equal(ref.alive, st.alive)
    np.testing.assert_array_equal(ref.x, st.x)
    np.testing.assert_array_equal(ref.v, st.v)
    # The check bites: a cache that keeps the factor of the untorn mask gives another result.
    stale = Solver(scene, 0.05, integrator="projective")
    d = stale._driver
    factor_cloth(0, model.n_particles, model.n_springs, d.bw, stale._si, stale._sj, before.alive.copy(),
                 stale._k, stale._nu, stale._mass, stale._inv_mass, stale.h, scene.drag, d.Lb, d.Ut, d.inv_diag)
    d.fact_alive[:] = st.alive  # label the factor of the untorn mask as current
    d.dirty[:] = False
    d.h = stale.h
    s = before.copy()
    s.alive[:] = st.alive
    stale.step(s, control=hv)
    assert np.abs(s.x - st.x).max() > 1e-9


def test_new_state_after_tears_refactors():
    """An env reset hands the solver a state whose springs are all alive again."""
    model = build_grid_cloth(6, 6)
    scene = tearing_scene(model)
    sol = Solver(scene, 0.05, integrator="projective")
    st = sol.make_state()
    for _ in range(20):
        sol.step(st, control=Control((3.0, 0.0, 2.0)))
    assert st.alive.sum() < model.n_springs
    a, b = sol.make_state(), None
    fresh = Solver(scene, 0.05, integrator="projective")
    b = fresh.make_state()
    for _ in range(3):
        sol.step(a, control=Control((0.1, 0.0, 0.0)))
        fresh.step(b, control=Control((0.1, 0.0, 0.0)))
    np.testing.assert_array_equal(a.x, b.x)


# -- batches and per-cloth parameters ---------------------------------------------------------
STIFF = np.array([[1.0, 1.0, 1.0], [2.0, 0.5, 1.5], [0.7, 1.3, 0.4]])
DAMP = np.array([[1.0, 1.0, 1.0], [0.5, 2.0, 1.0], [3.0, 1.0, 0.2]])
MSCALE = np.array([1.0, 1.5, 0.6])
K, NU = (100.0, 50.0, 10.0), (0.01, 0.005, 0.002)


def scaled_model(stiff=(1, 1, 1), damp=(1, 1, 1), mass_scale=1.0):
    fam = [SpringFamily(k * s, nu * d) for k, nu, s, d in zip(K, NU, stiff, damp)]
    return build_grid_cloth(5, 5, 0.3, 0.3, mass=0.1 * mass_scale, structural=fam[0], shear=fam[1], bending=fam[2])


def cols(offset, center):
    return (Plane(offset=offset, mu=0.5), Sphere(center=center, radius=0.05, mu=0.5))


SETS = (cols(0.75, (0.15, 0.02, 0.8)), cols(0.78, (0.12, 0.03, 0.82)), cols(0.72, (0.2, 0.0, 0.85)))


def pscene(m, c=SETS[0]):
    return Scene(m, drag=0.2, wind=Wind((0.1, 0.5, 0.0)), colliders=c, tearing=Tearing(max_force=1.5))


def test_batch_with_params_equals_single_cloths_and_set_params_refactors():
    p = ClothParams(STIFF, DAMP, MSCALE, colliders=SETS)
    batched = Solver(pscene(scaled_model()), 0.02, integrator="projective", batch=3, params=p, iterations=6)
    singles = [Solver(pscene(scaled_model(STIFF[c], DAMP[c], MSCALE[c]), SETS[c]), 0.02,
                      integrator="projective", iterations=6) for c in range(3)]
    sb = batched.make_state()
    ss = [s.make_state() for s in singles]
    rng = np.random.default_rng(0)
    for _ in range(5):
        hv = rng.normal(0.0, 0.8, (3, 3))
        batched.step(sb, control=Control(hv))
        for c in range(3):
            singles[c].step(ss[c], control=Control(hv[c]))
    # Scaled material (k·s, m·μ) and directly built models differ in the last bit: 1e-12.
    for c in range(3):
        np.testing.assert_allclose(sb.x[c], ss[c].x, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(sb.alive[c], ss[c].alive)
    assert np.abs(sb.x[1] - sb.x[0]).max() > 1e-3 and np.abs(sb.x[2] - sb.x[0]).max() > 1e-3

    # set_params on row 1: that cloth re-factors and then steps like a solver built with it.
    new = ClothParams([[3.0, 0.3, 2.0]], [[0.5, 0.5, 0.5]], [0.8])
    n_fact = batched._driver.factorisations.copy()
    batched.set_params(1, new)
    ref = Solver(pscene(scaled_model((3.0, 0.3, 2.0), (0.5, 0.5, 0.5), 0.8), SETS[0]), 0.02,
                 integrator="projective", iterations=6)
    untouched = sb.copy()
    old = Solver(pscene(scaled_model(STIFF[1], DAMP[1], MSCALE[1]), SETS[1]), 0.02, integrator="projective",
                 iterations=6)
    assert batched._driver.dirty.tolist() == [False, True, False]  # only that cloth re-factors
    s_ref, s_old = sb[1].copy(), untouched[1].copy()
    for _ in range(3):
        hv = rng.normal(0.0, 0.8, (3, 3))
        batched.step(sb, control=Control(hv))
        ref.step(s_ref, control=Control(hv[1]))
        old.step(s_old, control=Control(hv[1]))
    assert batched._driver.factorisations[1] > n_fact[1]
    np.testing.assert_allclose(sb.x[1], s_ref.x, rtol=0, atol=1e-12)
    assert np.abs(sb.x[1] - s_old.x).max() > 1e-4


# -- API --------------------------------------------------------------------------------------
def test_defaults():
    sol = Solver(Scene(build_grid_cloth(4, 4)), 0.05, integrator="projective")
    assert sol.substeps == 1 and sol.iterations == 10 and sol.chebyshev_rho == 0.0
    assert Solver(Scene(build_grid_cloth(4, 4)), 0.05, integrator="projective", substeps=4).substeps == 4


@pytest.mark.parametrize("kw,exc,match", [
    (dict(iterations=0), ValueError, r"iterations.*\[1, 10000\]"),
    (dict(iterations=10_001), ValueError, r"iterations.*\[1, 10000\]"),
    (dict(iterations=2.0), ArgumentTypeError, "iterations"),
    (dict(iterations=True), ArgumentTypeError, "iterations"),
    (dict(iterations="5"), ArgumentTypeError, "iterations"),
    (dict(chebyshev_rho=1.0), ValueError, r"chebyshev_rho.*\[0, 1\)"),
    (dict(chebyshev_rho=-0.1), ValueError, "chebyshev_rho"),
    (dict(iterations=5, integrator="semi_implicit"), ValueError, "iterations must be None"),
    (dict(chebyshev_rho=0.5, integrator="implicit_euler"), ValueError, "chebyshev_rho must be None"),
])
def test_bad_iterations_raise(kw, exc, match):
    kw = {"integrator": "projective", **kw}
    with pytest.raises(exc, match=match):
        Solver(Scene(build_grid_cloth(4, 4)), 0.05, **kw)
