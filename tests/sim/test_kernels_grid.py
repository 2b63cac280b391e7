"""The stencil fast path of the semi-implicit driver (``_kernels/grid.py``) against the general
kernels (``springs.py`` + ``integrate.py``, themselves checked against ``tests/naive.py``).

Both paths evaluate the same formulas in a different order, so they agree to round-off; the
tolerance (1e-12 of the largest value) is far above round-off and far below any physics change.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numba
import numpy as np
import pytest

from cloth_env.sim import (Box, Capsule, Control, Plane, Scene, Solver, Sphere, Tearing, Wind,
                           build_grid_cloth)
from cloth_env.sim._kernels.grid import GridLayout
from cloth_env.sim.model import _ell


def everything(model):
    """Every optional stage at once (one compiled specialisation for all of them)."""
    return Scene(model, drag=0.3, wind=Wind(force_density=(0.1, 0.8, 0.0)),
                 tearing=Tearing(max_force=0.4, max_strain=0.08),
                 colliders=[Plane(offset=0.8, mu=0.3), Sphere(center=(0.1, 0.05, 0.9), radius=0.08),
                            Capsule(a=(0.0, -0.04, 0.95), b=(0.3, -0.04, 0.95), radius=0.04,
                                    mu=float("inf")),
                            Box(center=(0.25, 0.06, 0.85), half_extents=(0.05, 0.05, 0.05), mu=0.0)])


def plain(model):
    return Scene(model, drag=None)


def run_both(scene, batch, steps=3, dt=0.01, seed=0, threads=1):
    """Step the fast and the general path side by side (``threads`` Numba threads: 1 keeps the
    compile to the serial driver; the thread-group driver is tested on its own)."""
    before = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        return _run_both(scene, batch, steps, dt, seed)
    finally:
        numba.set_num_threads(before)


def _run_both(scene, batch, steps, dt, seed):
    fast = Solver(scene, dt=dt, batch=batch)
    general = Solver(scene, dt=dt, batch=batch)
    assert fast._grid is not None
    general._grid = None  # the original kernels
    a, b = fast.make_state(), general.make_state()
    rng = np.random.default_rng(seed)
    torn = 0
    for _ in range(steps):
        hv = rng.normal(0.0, 1.5, (3,) if batch is None else (batch, 3))
        ia = fast.step(a, control=Control(handle_velocity=hv))
        ib = general.step(b, control=Control(handle_velocity=hv))
        np.testing.assert_array_equal(ia.torn, ib.torn)
        torn += int(ia.torn.sum())
    return a, b, torn


def assert_same(a, b):
    for name in ("x", "v"):
        u, w = getattr(a, name), getattr(b, name)
        np.testing.assert_allclose(u, w, rtol=0, atol=1e-12 * np.abs(w).max(), err_msg=name)
    np.testing.assert_array_equal(a.alive, b.alive)


@pytest.mark.parametrize("make_scene", [plain, everything])
@pytest.mark.parametrize("shape, families", [
    ((6, 6), {}),
    ((7, 4), {"bending": None}),  # rectangular, without one family
    ((4, 7), {"shear": None}),
])
@pytest.mark.parametrize("batch", [None, 3])
def test_grid_path_equals_general_kernels(make_scene, shape, families, batch):
    model = build_grid_cloth(*shape, width=0.3, height=0.3, **families)
    a, b, torn = run_both(make_scene(model), batch)
    assert_same(a, b)
    assert np.isfinite(a.x).all()
    if make_scene is everything and batch is not None:
        assert torn > 0  # the yanked handle tears springs, so the tearing branch is exercised


def test_contacts_exercised_and_respected():
    """With every collider kind hit, the grid path still leaves no free particle inside the plane."""
    model = build_grid_cloth(6, 6, width=0.3, height=0.3)
    scene = everything(model)
    a, b, _ = run_both(scene, None, steps=8)
    assert_same(a, b)
    free = model.inv_mass > 0
    assert (a.x[free, 2] >= 0.8 - 1e-12).all()
    assert np.isclose(a.x[free, 2], 0.8, atol=1e-9).any()  # the cloth reached the floor


def test_non_grid_models_use_the_general_kernels():
    model = build_grid_cloth(5, 5)
    flipped = model.springs[:, ::-1].copy()  # same springs, other first end: not stencil slots
    inc, sign = _ell(model.n_particles, flipped)
    other = dataclasses.replace(model, springs=flipped, incidence=inc, incidence_sign=sign)
    assert GridLayout.build(model, None) is not None
    assert GridLayout.build(other, None) is None
    extra = np.vstack([model.springs, [[0, 24]]])  # a spring across the cloth
    assert GridLayout.build(dataclasses.replace(model, springs=extra), None) is None
    sol = Solver(Scene(other, drag=None), dt=0.01)
    assert sol._grid is None
    ref = Solver(Scene(model, drag=None), dt=0.01)
    s1, s2 = sol.make_state(), ref.make_state()
    sol.step(s1)
    ref.step(s2)
    np.testing.assert_allclose(s1.x, s2.x, rtol=0, atol=1e-12)


def test_thread_groups_give_identical_results():
    """Cloths of a batch are independent: splitting them over threads changes nothing, bit for bit."""
    if numba.config.NUMBA_NUM_THREADS < 2:
        # This process was started with one Numba thread (agents/ pins it for SB3 workers):
        # run the check in a fresh interpreter that has two.
        env = dict(os.environ, NUMBA_NUM_THREADS="2")
        node = f"{__file__}::test_thread_groups_give_identical_results"
        r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", node],
                           env=env, capture_output=True, text=True)
        assert r.returncode == 0 and " passed" in r.stdout, r.stdout + r.stderr
        return
    model = build_grid_cloth(6, 6, width=0.3, height=0.3)
    out = [run_both(plain(model), 5, steps=2, threads=t)[0] for t in (1, 2)]
    np.testing.assert_array_equal(out[0].x, out[1].x)
    np.testing.assert_array_equal(out[0].v, out[1].v)


def _in_two_threads(name: str) -> bool:
    """Re-run test ``name`` in a fresh interpreter with two Numba threads if this one has one
    (agents/ pins one for SB3 workers); True if it did (the caller returns)."""
    if numba.config.NUMBA_NUM_THREADS >= 2:
        return False
    env = dict(os.environ, NUMBA_NUM_THREADS="2")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"{__file__}::{name}"],
                       env=env, capture_output=True, text=True)
    assert r.returncode == 0 and " passed" in r.stdout, r.stdout + r.stderr
    return True


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_per_cloth_steps_equal_repeated_steps_bit_for_bit(dtype):
    """``Solver.step(steps=...)``: cloth i advances steps[i] control steps in one call, exactly as
    steps[i] calls would; a cloth with 0 steps is not touched (not even its handle's velocity).
    Both thread counts (1 group; groups dealt by ``balance``) and both substep parities."""
    if _in_two_threads(f"test_per_cloth_steps_equal_repeated_steps_bit_for_bit[{dtype}]"):
        return
    from cloth_env.sim.state import ClothState

    scene = everything(build_grid_cloth(6, 6, width=0.3, height=0.3))
    steps = np.array([0, 1, 4, 2, 0, 3, 1])
    b = steps.size
    base = Solver(scene, dt=0.01).substeps
    before_threads = numba.get_num_threads()
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            for sub in (base, base + 1):
                sol = Solver(scene, dt=0.01, batch=b, substeps=sub, dtype=dtype)
                st = sol.make_state()
                rng = np.random.default_rng(sub)
                st.v[...] = rng.normal(0.0, 0.3, st.v.shape)
                start = st.copy()
                hv = rng.normal(0.0, 1.5, (b, 3))
                info = sol.step(st, control=Control(handle_velocity=hv), steps=steps)
                for i in range(b):
                    one = Solver(scene, dt=0.01, batch=1, substeps=sub, dtype=dtype)
                    s1 = ClothState(x=start.x[i:i + 1].copy(), v=start.v[i:i + 1].copy(),
                                    alive=start.alive[i:i + 1].copy(), t=start.t[i:i + 1].copy())
                    torn = 0
                    for _ in range(steps[i]):
                        torn += int(one.step(s1, control=Control(handle_velocity=hv[i:i + 1])).torn[0])
                    for name in ("x", "v", "alive", "t"):
                        np.testing.assert_array_equal(getattr(st, name)[i], getattr(s1, name)[0],
                                                      err_msg=f"{name} of cloth {i}, {threads} threads")
                    assert info.torn[i] == torn
                assert info.finite.all() and info.torn.sum() > 0  # tearing is exercised
                for i in np.flatnonzero(steps == 0):
                    np.testing.assert_array_equal(st.v[i], start.v[i])
    finally:
        numba.set_num_threads(before_threads)


def test_balance_splits_cloths_into_contiguous_runs_of_even_load():
    from cloth_env.sim._kernels.grid import balance

    rng = np.random.default_rng(0)
    for _ in range(200):
        n, g = int(rng.integers(1, 40)), int(rng.integers(1, 5))
        counts = rng.choice(np.array([0, 54, 270]), n)
        order, groups = np.empty(n, dtype=np.int64), np.empty(g + 1, dtype=np.int64)
        balance(counts, g, order, groups)
        assert groups[0] == 0 and groups[-1] == n and np.all(np.diff(groups) >= 0)
        assert sorted(order.tolist()) == list(range(n))
        loads = np.array([int(counts[order[groups[q]:groups[q + 1]]].sum()) for q in range(g)])
        assert np.all(np.abs(loads - counts.sum() / g) <= counts.max())  # within one cloth of the mean
        np.testing.assert_array_equal(order, np.arange(n))  # contiguous runs, in index order


def test_kernel_counts_tears_and_flags_non_finite_cloths():
    scene = everything(build_grid_cloth(6, 6, width=0.3, height=0.3))
    sol = Solver(scene, dt=0.01, batch=3, on_nonfinite="flag")
    st = sol.make_state()
    st.x[1, 7, 2] = np.nan
    before = st.alive.copy()
    info = sol.step(st, control=Control(handle_velocity=np.array([[3.0, 0, 0], [0, 0, 0], [0, 0, 0]])))
    np.testing.assert_array_equal(info.torn, (before != st.alive).sum(axis=1))
    assert info.torn[0] > 0
    np.testing.assert_array_equal(info.finite, [True, False, True])
    info = sol.step(st, steps=np.array([1, 0, 0]))  # a cloth that does not step is still checked
    np.testing.assert_array_equal(info.finite, [True, False, True])


def test_bad_steps_raise_with_the_argument_named():
    scene = plain(build_grid_cloth(4, 4, width=0.3, height=0.3))
    sol = Solver(scene, dt=0.01, batch=3)
    st = sol.make_state()
    for bad, err in (([1, 2], ValueError), ([1, -1, 0], ValueError), ([1.0, 2.0, 1.0], TypeError),
                     ("abc", TypeError), ([[1, 1, 1]], ValueError)):
        with pytest.raises(err, match="steps"):
            sol.step(st, steps=bad)
    for other in (Solver(scene, dt=0.01), Solver(scene, dt=0.01, batch=3, integrator="rk4")):
        assert not other.per_cloth_steps
        with pytest.raises(ValueError, match="steps must be None"):
            other.step(other.make_state(), steps=np.ones(3, dtype=np.int64))
    assert sol.per_cloth_steps
