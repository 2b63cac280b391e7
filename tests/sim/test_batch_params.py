"""Per-cloth material and colliders in one batched Solver (``ClothParams``, ``Solver.set_params``).

A batch of cloths with different parameters must step exactly like separate single-cloth solvers
whose models and scenes have those parameters applied directly (scaled spring families, mass and
their own colliders).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from cloth_env.sim import (INTEGRATORS, ClothParams, Control, Plane, Scene, Solver, Sphere,
                           SpringFamily, Tearing, Wind, build_grid_cloth, stable_substeps)
from cloth_env.sim.params import cloth_bounds

SIZE = 0.3
MASS = 0.1
K = (100.0, 50.0, 10.0)
NU = (0.01, 0.005, 0.002)
WIND = (0.1, 0.5, 0.0)
DT = 0.01

STIFF = np.array([[1.0, 1.0, 1.0], [2.0, 0.5, 1.5], [0.7, 1.3, 0.4]])
DAMP = np.array([[1.0, 1.0, 1.0], [0.5, 2.0, 1.0], [3.0, 1.0, 0.2]])
MSCALE = np.array([1.0, 1.5, 0.6])


def model(stiff=(1.0, 1.0, 1.0), damp=(1.0, 1.0, 1.0), mass_scale=1.0, n=5):
    fam = [SpringFamily(k * s, nu * d) for k, nu, s, d in zip(K, NU, stiff, damp)]
    return build_grid_cloth(n, n, SIZE, SIZE, mass=MASS * mass_scale, structural=fam[0], shear=fam[1],
                            bending=fam[2])


def colliders(plane_offset=0.75, center=(0.15, 0.02, 0.8), radius=0.05, mu=0.5):
    return (Plane(offset=plane_offset, mu=mu), Sphere(center=center, radius=radius, mu=mu))


# The bottom edge of the hanging cloth (z = 0.7 at rest) reaches the planes; the spheres cut
# through its plane (y = 0), so contacts happen in every cloth.
COLLIDER_SETS = (colliders(), colliders(0.78, (0.12, 0.03, 0.82), 0.06, 0.2),
                 colliders(0.72, (0.2, 0.0, 0.85), 0.04, float("inf")))


def scene(m, cols=COLLIDER_SETS[0]):
    return Scene(m, drag=0.2, wind=Wind(WIND), colliders=cols, tearing=Tearing(max_force=1.5))


def params():
    return ClothParams(stiffness_scale=STIFF, damping_scale=DAMP, mass_scale=MSCALE,
                       colliders=COLLIDER_SETS)


@pytest.fixture
def one_thread():
    """The general kernels open several parallel regions per substep; on a busy machine each
    one waits for the other thread, so the tests that step them run single-threaded."""
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(before)


def controls(b, steps, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(steps):
        wind = rng.normal(0.0, 0.5, (b, 3)) if i % 2 else None  # Control.wind on every other step
        out.append((rng.normal(0.0, 0.8, (b, 3)), wind))
    return out


# explicit_euler and rk4 run the same force, material and contact kernels as verlet (only the
# driver's stage arithmetic differs); each extra integrator is a cold compile of ~10 s.
EQUIVALENCE = ["semi_implicit", "verlet", "implicit_euler", "xpbd"]


@pytest.mark.parametrize("name", EQUIVALENCE)
def test_batch_with_params_equals_single_cloths(name, request):
    if name != "semi_implicit":  # the grid path keeps its thread groups (2 groups of cloths)
        request.getfixturevalue("one_thread")
    base = scene(model())
    kw = dict(substeps=10) if name == "xpbd" else {}
    batched = Solver(base, DT, integrator=name, batch=3, params=params(), **kw)
    if name == "semi_implicit":
        assert batched._grid is not None  # the stencil path
    singles = [Solver(scene(model(STIFF[c], DAMP[c], MSCALE[c]), COLLIDER_SETS[c]), DT, integrator=name,
                      substeps=batched.substeps) for c in range(3)]
    sb = batched.make_state()
    ss = [s.make_state() for s in singles]
    for hv, wind in controls(3, 4):
        batched.step(sb, control=Control(hv, wind))
        for c, (sol, st) in enumerate(zip(singles, ss)):
            sol.step(st, control=Control(hv[c], None if wind is None else wind[c]))
    # Implicit Euler solves all cloths in one CG (one stopping test): equal to CG tolerance.
    tol = 1e-6 if name == "implicit_euler" else 1e-12
    for c in range(3):
        np.testing.assert_allclose(sb.x[c], ss[c].x, rtol=0, atol=tol)
        np.testing.assert_allclose(sb.v[c], ss[c].v, rtol=0, atol=1e3 * tol)
        np.testing.assert_array_equal(sb.alive[c], ss[c].alive)
    # The cloths really differ (material and colliders act).
    assert np.abs(sb.x[1] - sb.x[0]).max() > 1e-3 and np.abs(sb.x[2] - sb.x[0]).max() > 1e-3


@pytest.mark.parametrize("name", ["semi_implicit", "verlet"])
def test_set_params_changes_only_its_row(name, one_thread):
    base = scene(model())
    p = params()
    sol = Solver(base, DT, integrator=name, batch=3, params=p)
    nominal = Solver(base, DT, integrator=name, batch=3, substeps=sol.substeps)
    st = sol.make_state()
    ctl = controls(3, 6, seed=1)
    for hv, wind in ctl[:3]:
        sol.step(st, control=Control(hv, wind))
    grid_k = None if sol._grid is None else sol._grid._k.copy()
    new_row = ClothParams(stiffness_scale=[[1.2, 0.8, 1.0]], damping_scale=[2.0, 2.0, 2.0],
                          mass_scale=[1.3], colliders=[colliders(0.74, (0.1, 0.01, 0.78), 0.07, 0.9)])
    # Reference: a solver built with the new parameters in row 1, started from the same state.
    ref_params = ClothParams(np.array([STIFF[0], [1.2, 0.8, 1.0], STIFF[2]]),
                             np.array([DAMP[0], [2.0, 2.0, 2.0], DAMP[2]]),
                             np.array([MSCALE[0], 1.3, MSCALE[2]]),
                             [COLLIDER_SETS[0], new_row.colliders[0], COLLIDER_SETS[2]])
    ref = Solver(base, DT, integrator=name, batch=3, params=ref_params, substeps=sol.substeps)
    untouched = Solver(base, DT, integrator=name, batch=3, params=p, substeps=sol.substeps)
    st_ref, st_untouched = st.copy(), st.copy()
    sol.set_params(1, new_row)
    if grid_k is not None:  # other rows' stencil buffers are not re-packed
        blk = sol._grid.block
        for r in (0, 2):
            np.testing.assert_array_equal(sol._grid._k[:, r * blk:(r + 1) * blk], grid_k[:, r * blk:(r + 1) * blk])
        assert not np.array_equal(sol._grid._k[:, blk:2 * blk], grid_k[:, blk:2 * blk])
    got = sol.params
    np.testing.assert_array_equal(got.stiffness_scale, ref_params.stiffness_scale)
    np.testing.assert_array_equal(got.mass_scale, ref_params.mass_scale)
    assert got.colliders[1] == new_row.colliders[0]
    for hv, wind in ctl[3:]:
        for s, x in ((sol, st), (ref, st_ref), (untouched, st_untouched)):
            s.step(x, control=Control(hv, wind))
    np.testing.assert_array_equal(st.x, st_ref.x)  # same packing as building it directly
    for r in (0, 2):
        np.testing.assert_array_equal(st.x[r], st_untouched.x[r])
    assert np.abs(st.x[1] - st_untouched.x[1]).max() > 1e-4

    # A solver built without params switches to per-cloth buffers on its first set_params; the
    # rows it does not touch continue bit for bit like the nominal solver.
    a, b = nominal.make_state(), nominal.make_state()
    switched = Solver(base, DT, integrator=name, batch=3, substeps=sol.substeps)
    assert switched.params is None
    switched.set_params([2], ClothParams(mass_scale=0.8))
    for hv, wind in ctl:
        nominal.step(a, control=Control(hv, wind))
        switched.step(b, control=Control(hv, wind))
    np.testing.assert_array_equal(a.x[:2], b.x[:2])
    assert np.abs(a.x[2] - b.x[2]).max() > 1e-4
    np.testing.assert_array_equal(switched.params.mass_scale, [1.0, 1.0, 0.8])


def test_bounds_of_scaled_cloths_equal_the_scaled_models():
    m = model()
    p = ClothParams(STIFF, DAMP, MSCALE)
    omega, c = cloth_bounds(m, 0.2, p)
    for b in range(3):
        mb = model(STIFF[b], DAMP[b], MSCALE[b])
        assert omega[b] == pytest.approx(mb.omega_max(), rel=1e-12)
        assert c[b] == pytest.approx(mb.damping_rate_max() + 0.2, rel=1e-12)
    one = cloth_bounds(m, None, ClothParams().expand(1))
    assert one[0][0] == pytest.approx(m.omega_max(), rel=1e-12)


@pytest.mark.parametrize("name", ["semi_implicit", "rk4"])
def test_stiffer_cloth_raises_substeps_and_too_few_raise(name):
    base = scene(model())
    nominal = Solver(base, 0.05, integrator=name, batch=2)
    stiff = ClothParams(stiffness_scale=[[1, 1, 1], [4, 4, 4]])
    sol = Solver(base, 0.05, integrator=name, batch=2, params=stiff)
    assert sol.substeps > nominal.substeps
    assert sol.substeps == stable_substeps(base, 0.05, stiff, integrator=name)
    assert nominal.substeps == stable_substeps(base, 0.05, None, integrator=name)
    # ω doubles with 4× stiffness (up to the damping's share of the bound).
    assert 1.7 * nominal.substeps <= sol.substeps <= 2.2 * nominal.substeps
    assert sol.h_max == pytest.approx(sol.cloth_h_max.min())
    assert sol.cloth_h_max[0] > sol.cloth_h_max[1]
    # 4× lighter with 4× weaker dashpots: the same ω and damping rate as 4× stiffer.
    light = ClothParams(damping_scale=[[1, 1, 1], [0.25, 0.25, 0.25]], mass_scale=[1.0, 0.25])
    assert stable_substeps(base, 0.05, light, integrator=name) == sol.substeps
    too_few = sol.substeps // 3  # h = 1.5 × the stiff cloth's bound, 0.75 × the nominal one's
    Solver(base, 0.05, integrator=name, batch=2, substeps=too_few)
    with pytest.raises(ValueError, match="stability bound .* for cloth 1 of params"):
        Solver(base, 0.05, integrator=name, batch=2, params=stiff, substeps=too_few)
    with pytest.raises(ValueError, match="stability bound"):
        Solver(base, 0.05, integrator=name, batch=2, params=light, substeps=too_few)
    Solver(base, 0.05, integrator=name, batch=2, params=stiff, substeps=too_few, allow_unstable=True)
    # set_params refuses a cloth the current h cannot carry, and leaves the solver unchanged.
    before = nominal._k.copy()
    with pytest.raises(ValueError, match="params"):
        nominal.set_params([1], ClothParams(stiffness_scale=[9.0, 9.0, 9.0]))
    np.testing.assert_array_equal(nominal._k, before)
    assert nominal.params is None
    nominal.set_params([1], ClothParams(stiffness_scale=[9.0, 9.0, 9.0]), allow_unstable=True)
    assert nominal.h_max < nominal.h
    # A softer cloth is fine at any h.
    sol.set_params(slice(0, 2), ClothParams(stiffness_scale=[0.5, 0.5, 0.5]))
    # Unconditionally stable integrators take one substep whatever the cloth.
    assert stable_substeps(base, 0.05, stiff, integrator="implicit_euler") == 1


BAD = [
    (dict(stiffness_scale=[[1.0, 1.0]]), ValueError, r"stiffness_scale must have shape \(B, 3\)"),
    (dict(stiffness_scale=np.ones((2, 3, 1))), ValueError, "stiffness_scale must have shape"),
    (dict(stiffness_scale=np.zeros((0, 3))), ValueError, "stiffness_scale must have shape"),
    (dict(stiffness_scale=[[1.0, 0.0, 1.0]]), ValueError, r"stiffness_scale must be > 0"),
    (dict(damping_scale=[[1.0, -1.0, 1.0]]), ValueError, r"damping_scale must be > 0"),
    (dict(damping_scale=[1.0, np.nan, 1.0]), ValueError, "damping_scale must be finite"),
    (dict(mass_scale=[1.0, np.inf]), ValueError, "mass_scale must be finite"),
    (dict(mass_scale=[[1.0]]), ValueError, r"mass_scale must have shape \(B,\)"),
    (dict(mass_scale=0.0), ValueError, "mass_scale must be > 0"),
    (dict(mass_scale="heavy"), TypeError, "mass_scale must be an array of real numbers"),
    (dict(mass_scale=[True, False]), TypeError, "mass_scale must be an array of real numbers"),
    (dict(stiffness_scale=[["a", "b", "c"]]), TypeError, "stiffness_scale must be an array"),
    (dict(stiffness_scale=np.ones((2, 3)), mass_scale=np.ones(3)), ValueError, "same number of cloths"),
    (dict(colliders=[Plane()]), TypeError, r"colliders\[0\] must be a tuple of colliders"),
    (dict(colliders=[(Plane(), "sphere")]), TypeError, r"colliders\[0\]\[1\] must be one of"),
    (dict(colliders=[(Sphere(radius=-1.0),)]), ValueError, r"colliders\[0\]\[0\]: .*radius .*> 0"),
    (dict(colliders=[]), TypeError, "colliders must be None or a non-empty sequence"),
    (dict(colliders="plane"), TypeError, "colliders must be None or a non-empty sequence"),
]


@pytest.mark.parametrize("kwargs,exc,match", BAD)
def test_bad_params_raise(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        ClothParams(**kwargs)


def test_params_that_do_not_fit_the_solver_raise():
    base = scene(model())
    with pytest.raises(ValueError, match=r"params describes 2 cloths .* expected 3"):
        Solver(base, DT, batch=3, params=ClothParams(mass_scale=[1.0, 2.0]))
    with pytest.raises(TypeError, match="params must be a ClothParams"):
        Solver(base, DT, batch=3, params={"mass_scale": 1.0})
    with pytest.raises(ValueError, match=r"params.colliders\[1\] must have the kinds, count and order"):
        Solver(base, DT, batch=2, params=ClothParams(colliders=[COLLIDER_SETS[0], (Plane(),)]))
    with pytest.raises(ValueError, match=r"params.colliders\[0\] must have the kinds, count and order"):
        Solver(base, DT, batch=1, params=ClothParams(colliders=[(Sphere(), Plane())]))
    sol = Solver(base, DT, batch=3)
    for rows, exc in ((3, ValueError), (-1, ValueError), ([0, 0], ValueError), (1.5, TypeError),
                      (True, TypeError), (np.ones(2, bool), ValueError)):
        with pytest.raises(exc, match="rows"):
            sol.set_params(rows, ClothParams())
    with pytest.raises(ValueError, match=r"params describes 3 cloths .* expected 2"):
        sol.set_params([0, 1], params())
    with pytest.raises(TypeError, match="params must be a ClothParams"):
        sol.set_params(0, None)
    assert sol.params is None  # nothing was applied
    # A single (unbatched) cloth takes params of one cloth.
    single = Solver(base, DT, params=ClothParams(stiffness_scale=[[2.0, 2.0, 2.0]]))
    assert single.cloth_h_max.shape == (1,)
    assert math.isclose(single.h_max, Solver(scene(model((2.0, 2.0, 2.0))), DT).h_max, rel_tol=1e-12)


def test_set_params_remembers_each_cloths_bounds(monkeypatch):
    """A scene drawn again does not recompute its stability bound (an eigenvalue solve with the
    spectral bound), and the remembered bound is the one a fresh computation gives."""
    from cloth_env.sim import solver as solver_module

    calls = []
    real = solver_module._cloth_limits

    def counting(model_, drag, p, spec, bound="gershgorin"):
        calls.append(p.batch)
        return real(model_, drag, p, spec, bound)

    sol = Solver(scene(model()), 0.05, batch=3, bound="spectral")
    monkeypatch.setattr(solver_module, "_cloth_limits", counting)
    soft = ClothParams(stiffness_scale=[0.5, 0.5, 0.5])
    stiff = ClothParams(stiffness_scale=[[2.0, 1.0, 1.0], [0.5, 0.5, 0.5]])
    sol.set_params([0, 1], ClothParams(stiffness_scale=[[0.5, 0.5, 0.5], [0.5, 0.5, 0.5]]))
    assert calls == [1]  # two cloths, one set of scales
    sol.set_params([2], soft)
    sol.set_params([0, 2], stiff)
    assert calls == [1, 1]  # only the new scales (2, 1, 1)
    fresh = Solver(scene(model()), 0.05, batch=3, bound="spectral", substeps=sol.substeps)
    fresh.set_params([0, 1, 2], ClothParams(stiffness_scale=[[2.0, 1.0, 1.0], [0.5, 0.5, 0.5], [0.5, 0.5, 0.5]]))
    np.testing.assert_array_equal(sol._cloth_h_max, fresh._cloth_h_max)
    assert sol.h_max == fresh.h_max
