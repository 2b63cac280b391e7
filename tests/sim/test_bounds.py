"""The spectral frequency bound (cloth_env.sim.bounds) against dense eigen-solves of the real
stiffness matrix, in the configurations an episode reaches and in adversarial ones."""

import numpy as np
import pytest

from cloth_env.sim import ClothParams, Plane, Scene, Solver, SpringFamily, build_grid_cloth, stable_substeps
from cloth_env.sim.bounds import model_bounds, spectral_bounds


def hessian_omega(model, x, per_spring=None):
    """sqrt(λ_max(M^-½ K(x) M^-½)) over the free particles, K the full 3-D spring Hessian with its
    geometric term k(1 − L0/|d|)(I − uuᵀ) (plain NumPy, dense)."""
    k = model.stiffness if per_spring is None else per_spring
    n = model.n_particles
    big = np.zeros((3 * n, 3 * n))
    for (i, j), ks, l0 in zip(model.springs, k, model.rest_length):
        d = x[j] - x[i]
        length = np.linalg.norm(d)
        u = d / length
        uu = np.outer(u, u)
        block = ks * (uu + (1.0 - l0 / length) * (np.eye(3) - uu))
        for a, b, sgn in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            big[3 * a:3 * a + 3, 3 * b:3 * b + 3] += sgn * block
    free = np.repeat(model.inv_mass > 0, 3)
    s = np.sqrt(np.repeat(model.inv_mass, 3)[free])
    a = big[np.ix_(free, free)] * s[:, None] * s[None, :]
    return float(np.sqrt(max(np.linalg.eigvalsh(a)[-1], 0.0)))


@pytest.fixture(scope="module")
def cloth():
    return build_grid_cloth(8, 8)  # pinned top-left corner, top-right handle (kinematic)


def test_spectral_bounds_every_configuration_and_is_tighter_than_gershgorin(cloth):
    omega_s, _ = model_bounds(cloth, None, "spectral")
    omega_g, _ = model_bounds(cloth, None, "gershgorin")
    rng = np.random.default_rng(0)
    worst = 0.0
    configs = [cloth.x0, 1.3 * cloth.x0, 0.7 * cloth.x0]  # rest, stretched 30 %, compressed 30 %
    configs += [cloth.x0 + 0.02 * rng.standard_normal(cloth.x0.shape) for _ in range(5)]  # crumpled
    # Every spring along one axis: the Hessian is L ⊗ uuᵀ, the configuration the bound is attained in.
    line = cloth.x0.copy()
    line[:, 1:] = 0.0
    line[:, 0] = np.arange(cloth.n_particles) * 1e-3 + 0.1 * cloth.x0[:, 0] + 0.5 * cloth.x0[:, 2]
    configs.append(line)
    for x in configs:
        w = hessian_omega(cloth, x)
        worst = max(worst, w)
        assert w <= omega_s * (1 + 1e-9), (w, omega_s)
    assert omega_s < omega_g
    assert worst > 0.8 * omega_s  # tight: some configuration comes close


def test_spectral_bound_at_rest_is_exact_for_the_scalar_laplacian(cloth):
    # At rest the geometric term vanishes; along any single direction the Hessian's largest
    # eigenvalue cannot exceed the bound, and the flat cloth's in-plane modes come within 30 %.
    omega_s, _ = model_bounds(cloth, None, "spectral")
    assert hessian_omega(cloth, cloth.x0) > 0.7 * omega_s


def test_tearing_only_lowers_the_bound(cloth):
    omega_s, _ = model_bounds(cloth, None, "spectral")
    rng = np.random.default_rng(1)
    alive = (rng.random(cloth.n_springs) > 0.3).astype(float)
    assert hessian_omega(cloth, 1.1 * cloth.x0, cloth.stiffness * alive) <= omega_s * (1 + 1e-9)


def test_per_cloth_scales_match_scaled_models():
    base = build_grid_cloth(6, 6)
    stiff = build_grid_cloth(6, 6, structural=SpringFamily(300.0, 0.02), shear=SpringFamily(25.0, 0.005),
                             bending=SpringFamily(20.0, 0.002), mass=0.1 * 1.5)
    w, c = spectral_bounds(base, 0.1, np.array([[1.0, 1.0, 1.0], [3.0, 0.5, 2.0]]),
                           np.array([[1.0, 1.0, 1.0], [2.0, 1.0, 1.0]]), np.array([1.0, 1.5]))
    w0, c0 = model_bounds(base, 0.1, "spectral")
    w1, c1 = model_bounds(stiff, 0.1, "spectral")
    np.testing.assert_allclose([w[0], c[0]], [w0, c0], rtol=1e-12)
    np.testing.assert_allclose([w[1], c[1]], [w1, c1], rtol=1e-12)


def test_solver_uses_the_bound_it_is_given():
    scene = Scene(build_grid_cloth(8, 8), colliders=(Plane(),), drag=0.1)
    g = Solver(scene, 0.05)
    s = Solver(scene, 0.05, bound="spectral")
    assert s.substeps < g.substeps
    assert s.substeps == stable_substeps(scene, 0.05, bound="spectral")
    assert s.h <= 0.5 * s.h_max * (1 + 1e-12)
    fast = Solver(scene, 0.05, bound="spectral", safety=0.9)
    assert fast.substeps < s.substeps
    # per-cloth params: the stiffest cloth sets the substeps, as with the Gershgorin bound
    p = ClothParams(stiffness_scale=[[1.0, 1.0, 1.0], [4.0, 4.0, 4.0]])
    both = Solver(scene, 0.05, bound="spectral", batch=2, params=p)
    stiff_only = Solver(scene, 0.05, bound="spectral", params=ClothParams(stiffness_scale=[4.0, 4.0, 4.0]))
    assert both.substeps == stiff_only.substeps > s.substeps
    with pytest.raises(ValueError, match="bound"):
        Solver(scene, 0.05, bound="eigen")


def test_bounds_are_solved_once_per_model_and_cloth(monkeypatch):
    from cloth_env.sim import bounds

    model = build_grid_cloth(6, 6)
    calls = []
    real = bounds._largest
    monkeypatch.setattr(bounds, "_largest", lambda a: calls.append(1) or real(a))
    ones, stiff = np.ones((1, 3)), np.array([[2.0, 1.0, 1.0]])
    first = spectral_bounds(model, 0.1, ones, ones, np.ones(1))
    assert len(calls) == 2  # stiffness and dashpots
    again = spectral_bounds(model, 0.5, np.repeat(ones, 4, 0), np.repeat(ones, 4, 0), np.ones(4))
    assert len(calls) == 2  # same cloth, other drag: cached
    np.testing.assert_allclose(again[1], np.full(4, first[1][0] + 0.4))
    spectral_bounds(model, 0.1, stiff, ones, np.ones(1))
    assert len(calls) == 4  # a new cloth is solved
