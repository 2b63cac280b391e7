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
