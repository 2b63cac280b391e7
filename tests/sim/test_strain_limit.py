"""The strain limiter (``Solver(strain_limit=...)``, passes 3 and 4 of ``_kernels/grid.py``).

Against the NumPy reference ``naive.limit_strain`` to 1e-12; bit for bit the plain solver where no
spring reaches the limit; the limit holds on a hanging soft cloth; a pull far beyond the cloth's
reach stays finite; per-cloth step counts and batches give what one cloth alone gives.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from tests import naive
from cloth_env.envs import task
from cloth_env.sim import (Control, Plane, Scene, Solver, Sphere, SpringFamily, Tearing, Wind,
                           build_grid_cloth)
from cloth_env.sim import _jit
from cloth_env.sim._kernels import grid
from cloth_env.sim.solver import STRAIN_LIMIT_SWEEPS

TOL = dict(rtol=1e-12, atol=1e-12)


def soft_cloth(n=7):
    return build_grid_cloth(n, n, 0.3, 0.3, mass=0.05, structural=SpringFamily(20.0, 0.02),
                            shear=SpringFamily(8.0, 0.01), bending=SpringFamily(1.0, 0.004),
                            pinned=("top_left",), handle="top_right")


def scene(model, everything=True):
    if not everything:
        return Scene(model, drag=None)
    return Scene(model, drag=0.3, wind=Wind(force_density=(0.1, 0.8, 0.0)),
                 tearing=Tearing(max_force=None, max_strain=0.3),
                 colliders=[Plane(offset=0.82, mu=0.4), Sphere(center=(0.15, 0.05, 0.9), radius=0.06, mu=0.6)])


def strain(model, x, alive):
    d = x[..., model.springs[:, 1], :] - x[..., model.springs[:, 0], :]
    return np.where(alive > 0, np.linalg.norm(d, axis=-1) / model.rest_length - 1.0, 0.0)


@pytest.mark.parametrize("sweeps", [1, 2, 3])  # odd and even: the state ends in either buffer
@pytest.mark.parametrize("everything", [False, True])
def test_matches_the_numpy_reference(sweeps, everything):
    m = soft_cloth()
    sc = scene(m, everything)
    sol = Solver(sc, dt=0.01, substeps=10, strain_limit=0.03, strain_limit_sweeps=sweeps)
    st = sol.make_state()
    rng = np.random.default_rng(3)
    st.x[...] += rng.uniform(-0.15, 0.15, st.x.shape) * m.spacing
    st.v[...] = rng.normal(0.0, 0.3, st.v.shape)
    x, v, alive = st.x.copy(), st.v.copy(), st.alive.copy()
    unlimited = (x, v, alive)
    for t in range(4):
        hv = np.array([0.8, -0.3, 0.4]) * (1 if t < 2 else -1)  # away from the pin: springs over the limit
        info = sol.step(st, control=Control(handle_velocity=hv))
        x, v, alive, torn = naive.control_step(sc, x, v, alive, sol.dt, sol.substeps, hv,
                                               strain_limit=0.03, sweeps=sweeps)
        assert info.torn[0] == torn
        unlimited = naive.control_step(sc, *unlimited, sol.dt, sol.substeps, hv)[:3]
    np.testing.assert_allclose(st.x, x, **TOL)
    # v takes the moves over h: their round-off (1e-15 m) comes back 1/h = 1000 times larger.
    np.testing.assert_allclose(st.v, v, rtol=1e-12, atol=1e-12 / sol.h)
    np.testing.assert_array_equal(st.alive, alive)
    assert np.abs(unlimited[0] - x).max() > 1e-3  # the limiter did work in this comparison


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_a_limit_never_reached_changes_no_bit(dtype):
    """Below the limit the sweeps add exact zeros and the contacts see the same values."""
    plain = task.make_solver(task.TaskConfig(dtype=dtype), batch=2)
    limited = task.make_solver(task.TaskConfig(dtype=dtype, strain_limit=9.0), batch=2)  # tears at 1.0
    a, b = plain.make_state(), limited.make_state()
    for t in range(10):
        hv = np.array([[0.2, 0.1, -0.3], [-0.1, 0.3, 0.0]])
        plain.step(a, control=Control(handle_velocity=hv))
        limited.step(b, control=Control(handle_velocity=hv))
    for name in ("x", "v", "alive"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_the_limit_holds_on_a_hanging_soft_cloth(dtype):
    m = soft_cloth(9)
    sc = Scene(m, drag=0.5)
    plain = Solver(sc, dt=0.05, dtype=dtype, on_nonfinite="flag")
    limited = Solver(sc, dt=0.05, dtype=dtype, strain_limit=0.02)
    a, b = plain.make_state(), limited.make_state()
    for _ in range(40):  # 2 s: the cloth sags under its weight from two corners
        plain.step(a)
        limited.step(b)
    assert strain(m, a.x, a.alive).max() > 0.1  # the soft cloth stretches ...
    assert strain(m, b.x, b.alive).max() < 0.03  # ... and the limiter holds it near 2 %
    assert np.isfinite(b.x).all()


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("speed", [0.3, 3.0])
def test_a_pull_beyond_reach_stays_finite(dtype, speed):
    """The handle dragged 0.3-3 m/s away from the pin, no tearing: no length satisfies the limit.
    Summed Jacobi moves diverged here; the weighted mean leaves the stretch at the handle."""
    m = soft_cloth(9)
    sc = Scene(m, drag=0.5, colliders=[Plane(offset=0.0, mu=0.8)])
    sol = Solver(sc, dt=0.05, dtype=dtype, strain_limit=0.05, bound="spectral", safety=0.9)
    st = sol.make_state()
    for t in range(40):
        sol.step(st, control=Control(handle_velocity=(speed, 0.0, speed) if t < 20 else (0.0, 0.0, 0.0)))
    assert np.isfinite(st.x).all() and np.isfinite(st.v).all()
    free = m.inv_mass > 0
    assert np.abs(st.v[free]).max() < 1.0  # at rest after the pull, no energy pumped in


def test_batch_and_per_cloth_steps_equal_one_cloth_alone():
    """Cloths of one batch with different step counts in one call (a vector env's autoreset): the
    state of each must be found in the right buffer whatever the parity of counts × (1 + sweeps)."""
    m = soft_cloth()
    sc = scene(m)
    for sweeps in (1, 2):
        batch = Solver(sc, dt=0.01, substeps=7, batch=3, strain_limit=0.03, strain_limit_sweeps=sweeps)
        one = Solver(sc, dt=0.01, substeps=7, strain_limit=0.03, strain_limit_sweeps=sweeps)
        st = batch.make_state()
        hv = np.array([[0.8, 0.0, 0.2], [0.5, -0.4, 0.0], [0.0, 0.0, 0.0]])
        steps = np.array([2, 1, 0], dtype=np.int64)
        batch.step(st, control=Control(handle_velocity=hv), steps=steps)
        for c in range(3):
            s1 = one.make_state()
            for _ in range(steps[c]):
                one.step(s1, control=Control(handle_velocity=hv[c]))
            np.testing.assert_array_equal(st.x[c], s1.x, err_msg=f"cloth {c}, sweeps {sweeps}")
            np.testing.assert_array_equal(st.v[c], s1.v, err_msg=f"cloth {c}, sweeps {sweeps}")


def test_the_default_sweeps():
    sol = Solver(Scene(soft_cloth()), dt=0.05, strain_limit=0.1)
    assert sol.strain_limit_sweeps == STRAIN_LIMIT_SWEEPS
    assert task.make_solver(task.TaskConfig(strain_limit=0.1)).strain_limit_sweeps == STRAIN_LIMIT_SWEEPS


def _llvm_of(fn, *args) -> str:
    """LLVM IR of ``fn`` (an ``njit_noalias`` pass) compiled afresh with its flags, uncached."""
    flags = dict(_jit._FAST, **_jit._INTERNAL, cache=False)
    fresh = numba.njit(pipeline_class=_jit._NoAliasCompiler, **flags)(fn.py_func)
    sig = tuple(numba.typeof(a) for a in args)
    fresh.compile(sig)
    return fresh.inspect_llvm(sig)


def test_the_float32_sweeps_are_vectorised_float32():
    cfg = task.TaskConfig(dtype="float32", strain_limit=0.05)
    sol = task.make_solver(cfg)
    st = sol.make_state()
    sol.step(st, control=Control(handle_velocity=(0.1, 0.2, 0.3)))
    g = sol._grid
    lo, hi = g.first, g.first + g.n_particles
    e = tuple(g._e)
    ir = _llvm_of(grid._limit_springs, lo, hi, g.cols, *g.xa, g.rest, g.alive, g.inv_mass, g.g, e,
                  sol._k_stretch)
    assert "double" not in ir and "fpext" not in ir
    assert "x float>" in ir
    colliders = tuple(None if c is None else tuple(c) for c in sol._k_colliders)
    ir = _llvm_of(grid._limit_update, lo, hi, g.cols, *g.xa, *g.va, g.g, e, g.inv_mass, sol._k_h, 0, *colliders,
                  *g.xb, *g.vb)
    assert "double" not in ir and "fpext" not in ir
    assert "x float>" in ir
