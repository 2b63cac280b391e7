"""``Solver(dtype="float32")``: the stencil path in single precision (issue 14, lever 2).

float32 has a relative round-off of 6e-8 (3e-8 m at 0.5 m), so it cannot match float64 bit for
bit; it must track it. Over one control step (125 substeps) the two agree to micrometres. Over a whole
ClothDrag episode contacts and friction amplify any difference: a float64 run whose start is
perturbed by 1e-9 m ends 2.5 mm (mean) away from the unperturbed one, so the episode tolerance
(mean 5 mm, drape score 0.01) is set at that chaos floor, not at round-off.

The kernels must really run in float32 (no silent float64 promotion): the buffers are float32,
the compiled driver's signature is float32, and the LLVM IR of both passes has no ``double``.
"""

from __future__ import annotations

import gymnasium as gym
import numba
import numpy as np
import pytest

import cloth_env  # noqa: F401 (registers the envs)
from cloth_env.envs import task
from cloth_env.envs.task import TaskConfig
from cloth_env.sim import (Box, Capsule, ClothParams, Control, Plane, Scene, Solver, Sphere, Tearing, Wind,
                           build_grid_cloth)
from cloth_env.sim import _jit
from cloth_env.sim._kernels import grid

F32_EPS = float(np.finfo(np.float32).eps)


def full_scene(cfg: TaskConfig | None = None) -> Scene:
    """ClothDrag's scene with every optional stage: wind, drag, tearing, all collider kinds."""
    base = task.build_scene(cfg or TaskConfig())
    return Scene(base.model, drag=0.1, wind=Wind(force_density=(0.05, 0.3, 0.0)),
                 tearing=Tearing(max_force=2.2, max_strain=1.0),
                 colliders=(*base.colliders, Capsule(a=(0.1, 0.3, 0.05), b=(0.4, 0.3, 0.05), radius=0.04,
                                                     mu=float("inf")),
                            Box(center=(0.45, 0.2, 0.05), half_extents=(0.05, 0.05, 0.05), mu=0.3)))


def f32_exact(a: np.ndarray) -> bool:
    """Every value is a float32 (it came out of float32 buffers)."""
    return bool(np.array_equal(a.astype(np.float32).astype(np.float64), a))


def test_control_step_tracks_float64():
    cfg = TaskConfig()
    scene = full_scene(cfg)
    s64 = Solver(scene, dt=cfg.dt)
    s32 = Solver(scene, dt=cfg.dt, dtype="float32")
    assert s32.substeps == s64.substeps and s32.dtype == "float32" and s64.dtype == "float64"
    start = task.settled_state(cfg)
    a, b = start.copy(), start.copy()
    b.x[...] = b.x.astype(np.float32)  # the same (float32) start for both
    b.v[...] = b.v.astype(np.float32)
    a.assign(b)
    ctrl = Control(handle_velocity=(0.3, 0.5, 0.4), wind=(0.0, 0.6, 0.1))
    i64 = s64.step(a, control=ctrl)
    i32 = s32.step(b, control=ctrl)
    assert b.x.dtype == np.float64 and b.v.dtype == np.float64  # the state stays float64
    assert f32_exact(b.x) and f32_exact(b.v)  # ... holding float32 values
    assert not f32_exact(a.x)  # (and float64 did not: the two paths are different)
    moved = np.abs(a.x - start.x).max()
    assert moved > 1e-3
    dx = np.abs(a.x - b.x).max()
    mean = np.linalg.norm(a.x - b.x, axis=-1).mean()
    dv = np.abs(a.v - b.v).max()
    # 125 substeps, each rounding x ≈ 0.5 m to float32 (half an ulp: 3e-8 m), accumulate to
    # ≈ 1 µm (measured: mean 0.85 µm, max 2.6 µm, dv 1.7e-4 m/s), against 1e-1 m of motion.
    assert s32.substeps == 125
    assert 0.0 < dx < 1e-5, dx
    assert mean < 3e-6, mean
    assert dv < 1e-3, dv
    np.testing.assert_array_equal(i32.torn, i64.torn)
    np.testing.assert_array_equal(a.alive, b.alive)


def _episode(dtype: str, seed: int = 3, steps: int = 150):
    """A scripted ClothDrag-v0 episode (the reference controller, closed loop on the state)."""
    env = gym.make("ClothDrag-v0", dtype=dtype)
    obs, info = env.reset(seed=seed)
    u = env.unwrapped
    assert u.solver.dtype == dtype
    wps = task.scripted_waypoints(u.cfg)
    index = np.zeros((), dtype=np.int64)
    for _ in range(steps):
        a, index = task.scripted_action(u.state.x[u.model.handle], index, wps, u.cfg.scripted_speed, u.cfg)
        obs, reward, terminated, truncated, info = env.step(a.astype(np.float32))
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        if terminated or truncated:
            break
    x = u.state.x.copy()
    env.close()
    return x, info


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # v0 is "out of date" for gymnasium
def test_scripted_episode_tracks_float64():
    x64, info64 = _episode("float64")
    x32, info32 = _episode("float32")
    assert f32_exact(x32)
    d = np.linalg.norm(x64 - x32, axis=-1)
    assert d.mean() < 5e-3, d.mean()  # m
    assert abs(float(info64["drape_score"]) - float(info32["drape_score"])) < 0.01
    assert info64["torn_total"] == info32["torn_total"] == 0
    # The target drapes themselves (each precision makes its own): within the same floor.
    r = np.linalg.norm(task.reference_drape(TaskConfig()) - task.reference_drape(TaskConfig(dtype="float32")),
                       axis=-1)
    assert r.mean() < 5e-3, r.mean()


def _llvm_of(fn, *args) -> str:
    """LLVM IR of ``fn`` (an ``njit_noalias`` kernel of grid.py) for ``args``, compiled afresh with
    its pipeline and flags but no cache (a kernel loaded from the cache has no IR to inspect);
    without the Python wrapper, which converts Python floats."""
    flags = dict(_jit._FAST, **_jit._INTERNAL, cache=False)  # njit_noalias's flags, uncached
    fresh = numba.njit(pipeline_class=_jit._NoAliasCompiler, **flags)(fn.py_func)
    sig = tuple(numba.typeof(a) for a in args)
    fresh.compile(sig)
    return fresh.inspect_llvm(sig)


def test_no_float64_in_the_float32_kernels():
    cfg = TaskConfig()
    s32 = Solver(full_scene(cfg), dt=cfg.dt, dtype="float32")
    st = s32.make_state()
    s32.step(st, control=Control(handle_velocity=(0.1, 0.2, 0.3), wind=(0.0, 0.5, 0.0)))
    g = s32._grid
    for name in ("mass", "inv_mass", "_k", "_nu", "_alive", "_g", "_bufs"):
        arrays = getattr(g, name)
        for a in (arrays if isinstance(arrays, list) else [arrays]):
            assert a.dtype == np.float32, name
    assert all(c is None or c.dtype == np.float32 for c in s32._k_colliders)
    assert s32._k_gravity.dtype == np.float32
    for v in (s32._k_h, s32._k_drag, s32._k_max_force, s32._k_max_strain):
        assert type(v) is np.float32
    # The driver was compiled for float32 buffers and a float32 step.
    sigs = [s for s in grid.run_semi_implicit_grid.signatures
            if s[4] == numba.float32 and s[13].dtype.dtype == numba.float32]
    assert sigs, grid.run_semi_implicit_grid.signatures
    # Other tests in this worker may have compiled float32 variants without gravity or wind
    # (None), so look for this step's variant and check that no float32 variant mixes in doubles.
    def dtype_of(t):  # gravity, wind: an array or None; drag: a scalar
        return getattr(t, "dtype", t)
    mixes = [(dtype_of(s[25]), s[26], dtype_of(s[27])) for s in sigs]
    assert (numba.float32,) * 3 in mixes, mixes  # gravity, drag, wind of this step
    assert all(t in (numba.float32, numba.none) for m in mixes for t in m), mixes
    # Both passes, with tearing, drag, wind and every collider kind: no double anywhere, and
    # vectorised (float vectors).
    lo, hi = g.first, g.first + g.n_particles
    x, y, z = g.xa
    vx, vy, vz = g.va
    ir = _llvm_of(grid._springs, lo, hi, g.cols, x, y, z, vx, vy, vz, g.rest, g.k, g.nu, g.alive, g.g,
                  s32._k_max_force, s32._k_max_strain)
    assert "double" not in ir and "fpext" not in ir
    assert "x float>" in ir  # SIMD
    wind = s32._wind_per_mass.astype(np.float32)
    ir = _llvm_of(grid._update, lo, hi, g.cols, x, y, z, vx, vy, vz, g.g, g.mass, g.inv_mass, s32._k_gravity,
                  s32._k_h, s32._k_drag, wind, 0, *(None if c is None else tuple(c) for c in s32._k_colliders),
                  *g.xb, *g.vb)
    assert "double" not in ir and "fpext" not in ir
    assert "x float>" in ir
    # ... whereas the float64 solver's passes are double (the check can fail).
    s64 = Solver(full_scene(cfg), dt=cfg.dt)
    g = s64._grid
    x, y, z = g.xa
    vx, vy, vz = g.va
    ir = _llvm_of(grid._springs, lo, hi, g.cols, x, y, z, vx, vy, vz, g.rest, g.k, g.nu, g.alive, g.g,
                  s64._k_max_force, s64._k_max_strain)
    assert "double" in ir


PARAMS = ClothParams(stiffness_scale=[[1.0, 1.0, 1.0], [2.0, 0.5, 1.5], [0.7, 1.3, 0.4]],
                     damping_scale=[[1.0, 1.0, 1.0], [0.5, 2.0, 1.0], [3.0, 1.0, 0.2]],
                     mass_scale=[1.0, 1.5, 0.6],
                     colliders=[(Plane(offset=0.0, mu=0.8), Sphere((0.25, 0.22, 0.12), 0.12, 0.8)),
                                (Plane(offset=0.02, mu=0.3), Sphere((0.2, 0.2, 0.1), 0.1, 0.5)),
                                (Plane(offset=-0.01, mu=float("inf")), Sphere((0.3, 0.25, 0.14), 0.13, 0.0))])


def test_batch_with_params_equals_one_by_one():
    cfg = TaskConfig(wind=(0.0, 0.4, 0.0))
    scene = task.build_scene(cfg)
    batched = Solver(scene, dt=cfg.dt, batch=3, params=PARAMS, dtype="float32")
    singles = [Solver(scene, dt=cfg.dt, substeps=batched.substeps, params=PARAMS.select([c]), dtype="float32")
               for c in range(3)]
    sb = batched.make_state()
    ss = [s.make_state() for s in singles]
    rng = np.random.default_rng(0)
    for i in range(12):
        hv = rng.normal(0.0, 0.5, (3, 3))
        wind = rng.normal(0.0, 0.5, (3, 3)) if i % 2 else None
        batched.step(sb, control=Control(hv, wind))
        for c, (sol, st) in enumerate(zip(singles, ss)):
            sol.step(st, control=Control(hv[c], None if wind is None else wind[c]))
        if i == 5:  # new parameters for cloth 1 mid-run (set_params), in both
            new = ClothParams(stiffness_scale=[1.2, 1.0, 0.8], mass_scale=0.9,
                              colliders=[(Plane(offset=0.01, mu=0.5), Sphere((0.22, 0.2, 0.1), 0.11, 0.6))])
            batched.set_params([1], new)
            singles[1].set_params([0], new)
    for c in range(3):  # the same float32 arithmetic per cloth: equal bit for bit
        np.testing.assert_array_equal(sb.x[c], ss[c].x)
        np.testing.assert_array_equal(sb.v[c], ss[c].v)
        np.testing.assert_array_equal(sb.alive[c], ss[c].alive)
    assert np.abs(sb.x[1] - sb.x[0]).max() > 1e-3 and np.abs(sb.x[2] - sb.x[0]).max() > 1e-3
    assert f32_exact(sb.x)


@pytest.mark.parametrize("tearing", [Tearing(max_force=3.0), Tearing(max_force=None, max_strain=0.25)],
                         ids=["force", "strain"])
def test_tearing_tears_the_same_springs(tearing):
    """A small cloth pinned at one corner, its handle pulled away until springs near the pin tear."""
    model = build_grid_cloth(6, 6, 0.3, 0.3, pinned=("top_left",), handle="top_right")
    scene = Scene(model, drag=0.1, tearing=tearing)
    out = {}
    for dtype in ("float64", "float32"):
        sol = Solver(scene, dt=0.02, dtype=dtype)
        st = sol.make_state()
        torn = []
        for _ in range(40):
            torn.append(int(sol.step(st, control=Control(handle_velocity=(0.6, 0.0, 0.0))).torn[0]))
        out[dtype] = st.alive.copy(), torn
    (a64, t64), (a32, t32) = out["float64"], out["float32"]
    n_torn = int(model.n_springs - a64.sum())
    assert 0 < n_torn < model.n_springs // 2, n_torn  # some springs tore, the cloth did not vanish
    np.testing.assert_array_equal(a32, a64)  # the same springs
    assert t32 == t64  # at the same control steps


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_vector_env_float32():
    kw = dict(num_envs=2, vectorization_mode="vector_entry_point")
    envs = {d: gym.make_vec("ClothDrag-v0", dtype=d, **kw) for d in ("float64", "float32")}
    obs = {d: e.reset(seed=1)[0] for d, e in envs.items()}
    a = np.tile(np.array([[0.2, 0.5, 0.3]], np.float32), (2, 1))
    for _ in range(5):
        for d, e in envs.items():
            obs[d], *_ = e.step(a)
    assert envs["float32"].unwrapped.solver.dtype == "float32"
    assert obs["float32"].dtype == obs["float64"].dtype == np.float32
    assert obs["float32"].shape == obs["float64"].shape
    # settle (20 steps), start offset (5) and 5 fast steps (1 m/s): a millimetre apart (1.4 mm)
    assert 0.0 < np.abs(obs["float32"] - obs["float64"]).max() < 5e-3
    for e in envs.values():
        e.close()


@pytest.mark.parametrize("kw", [dict(integrator="verlet"), dict(integrator="rk4")])
def test_float32_needs_the_stencil_path(kw):
    with pytest.raises(ValueError, match="dtype"):
        Solver(Scene(build_grid_cloth(5, 5)), dt=0.01, dtype="float32", **kw)
    with pytest.raises(ValueError, match="dtype"):
        TaskConfig(dtype="float32", **kw)
