"""Public API of the simulator: specialisation, exact save/restore, bad input, non-finite states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cloth_env.sim import (Box, Capsule, ClothState, Control, Plane, Scene, SimulationDiverged, Solver,
                           Sphere, SpringFamily, Tearing, Wind, build_grid_cloth)

NAN = float("nan")


def run(scene, steps=4, batch=None, dt=0.02, substeps=20):
    sol = Solver(scene, dt=dt, substeps=substeps, batch=batch)
    st = sol.make_state()
    rng = np.random.default_rng(7)
    for _ in range(steps):
        sol.step(st, control=Control(handle_velocity=rng.uniform(-0.5, 0.5, 3)))
    return st


def cloth(**kw):
    return build_grid_cloth(6, 6, 0.3, 0.3, mass=0.03, **kw)


FAR = 100.0
SPECIALISED = {
    # (scene with the feature left out, scene with the feature present but zeroed)
    "wind": (dict(wind=None), dict(wind=Wind(force_density=(0.0, 0.0, 0.0)))),
    "drag": (dict(drag=None), dict(drag=0.0)),
    "tearing": (dict(tearing=None), dict(tearing=Tearing(max_force=math.inf, max_strain=math.inf))),
    "colliders": (dict(), dict(colliders=(Plane(offset=-FAR), Sphere(center=(FAR, FAR, FAR), radius=1.0),
                                          Capsule(a=(FAR, 0, 0), b=(FAR, 1, 0), radius=1.0),
                                          Box(center=(FAR, 0, 0), half_extents=(1, 1, 1))))),
}


@pytest.mark.parametrize("feature", list(SPECIALISED))
def test_absent_feature_equals_zeroed_feature(feature):
    without, zeroed = SPECIALISED[feature]
    m = cloth()
    a = run(Scene(m, **without))
    b = run(Scene(m, **zeroed))
    # Bit for bit: a zero force adds +0.0, an unreachable collider or infinite threshold never acts.
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.v, b.v)
    np.testing.assert_array_equal(a.alive, b.alive)
    assert not np.array_equal(a.x, m.x0)


@pytest.mark.parametrize("family", ["shear", "bending"])
def test_absent_spring_family_equals_zero_stiffness(family):
    a = run(Scene(cloth(**{family: None})))
    b = run(Scene(cloth(**{family: SpringFamily(0.0, 0.0)})))
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.v, b.v)


@pytest.mark.parametrize("batch", [None, 3])
def test_save_restore_continues_bit_for_bit(batch, tmp_path):
    m = cloth()
    sc = Scene(m, wind=Wind(), tearing=Tearing(max_force=0.05, max_strain=math.inf),
               colliders=(Plane(offset=0.8), Sphere(center=(0.15, 0.05, 0.85), radius=0.05),
                          Capsule(a=(0.0, 0.1, 0.9), b=(0.1, 0.1, 0.9)), Box(center=(0.3, 0.2, 0.8))))
    sol = Solver(sc, dt=0.02, batch=batch)
    st = sol.make_state()
    hv = np.array([0.4, 0.3, -0.6])
    for _ in range(3):
        sol.step(st, control=Control(handle_velocity=hv))
    snapshots = [ClothState.from_dict(st.to_dict()), st.copy()]
    st.save(tmp_path / "state.npz")
    snapshots.append(ClothState.load(tmp_path / "state.npz"))
    torn = 0
    for _ in range(5):
        torn += int(sol.step(st, control=Control(handle_velocity=hv)).torn.sum())
    assert torn > 0  # the continuation exercises tearing too
    for snap in snapshots:
        for _ in range(5):
            sol.step(snap, control=Control(handle_velocity=hv))
        for name in ("x", "v", "alive", "t"):
            np.testing.assert_array_equal(getattr(snap, name), getattr(st, name))


def test_step_into_separate_output_leaves_input():
    sol = Solver(Scene(cloth()), dt=0.02)
    a = sol.make_state()
    before = a.copy()
    b = sol.make_state()
    sol.step(a, b)
    np.testing.assert_array_equal(a.x, before.x)
    c = before.copy()
    sol.step(c)
    np.testing.assert_array_equal(b.x, c.x)


# -- bad input ---------------------------------------------------------------------------------
BAD_MODEL = [
    ("rows", dict(rows=1)), ("cols", dict(cols=1)), ("rows", dict(rows=2.5)),
    ("width", dict(width=0.0)), ("width", dict(width=-1.0)), ("width", dict(width=NAN)),
    ("height", dict(height=0.0)), ("height", dict(height=math.inf)),
    ("mass", dict(mass=0.0)), ("mass", dict(mass=-0.1)), ("mass", dict(mass=NAN)),
    ("density", dict(mass=None, density=0.0)), ("density", dict(mass=None, density=NAN)),
    ("density", dict(mass=0.1, density=1.0)),
    ("origin", dict(origin=(NAN, 0, 0))), ("origin", dict(origin=(0, 0))),
    ("u_axis", dict(u_axis=(0, 0, 0))), ("v_axis", dict(v_axis=(NAN, 0, 1))),
    ("parallel", dict(u_axis=(1, 0, 0), v_axis=(2, 0, 0))),
    ("structural", dict(structural=None)), ("shear", dict(shear=(1.0, 0.0))),
    ("handle", dict(handle=36)), ("handle", dict(handle=-2)), ("handle", dict(handle="middle")),
    ("handle", dict(handle="top_left")),  # also pinned
    ("pinned", dict(pinned=(99,))), ("pinned", dict(pinned=("centre",))),
]


@pytest.mark.parametrize("name,kw", BAD_MODEL, ids=[f"{n}-{i}" for i, (n, _) in enumerate(BAD_MODEL)])
def test_bad_model_arguments(name, kw):
    args = dict(rows=6, cols=6)
    args.update(kw)
    with pytest.raises(ValueError, match=name):
        build_grid_cloth(**args)


@pytest.mark.parametrize("name,make", [
    ("stiffness", lambda: SpringFamily(-1.0)), ("stiffness", lambda: SpringFamily(NAN)),
    ("damping", lambda: SpringFamily(1.0, -0.1)), ("damping", lambda: SpringFamily(1.0, math.inf)),
    ("force_density", lambda: Wind(force_density=(NAN, 0, 0))), ("gust_std", lambda: Wind(gust_std=-1.0)),
    ("gust_tau", lambda: Wind(gust_tau=0.0)),
    ("max_force", lambda: Tearing(max_force=-1.0)), ("max_force", lambda: Tearing(max_force=NAN)),
    ("max_strain", lambda: Tearing(max_force=None, max_strain=0.0)),
    ("max_force or max_strain", lambda: Tearing(max_force=None, max_strain=None)),
])
def test_bad_parameter_objects(name, make):
    with pytest.raises(ValueError, match=name):
        make()


@pytest.mark.parametrize("name,kw", [
    ("model", dict(model="cloth")), ("gravity", dict(gravity=(0, NAN, 0))), ("gravity", dict(gravity=(0, 0))),
    ("drag", dict(drag=-0.1)), ("drag", dict(drag=NAN)), ("wind", dict(wind=(0, 1, 0))),
    ("tearing", dict(tearing=2.0)), ("colliders", dict(colliders=("sphere",))),
    ("colliders", dict(colliders=(Plane(), {"radius": 1}))),
    ("radius", dict(colliders=(Sphere(radius=0.0),))), ("radius", dict(colliders=(Capsule(radius=-1.0),))),
    ("center", dict(colliders=(Sphere(center=(NAN, 0, 0)),))), ("normal", dict(colliders=(Plane(normal=(0, 0, 0)),))),
    ("offset", dict(colliders=(Plane(offset=NAN),))), ("half_extents", dict(colliders=(Box(half_extents=(0, 1, 1)),))),
    ("mu", dict(colliders=(Plane(mu=-0.5),))), ("mu", dict(colliders=(Box(mu=NAN),))),
    ("a", dict(colliders=(Capsule(a=(0, NAN, 0)),))),
])
def test_bad_scene_arguments(name, kw):
    args = dict(model=cloth())
    args.update(kw)
    with pytest.raises(ValueError, match=name):
        Scene(**args)


@pytest.mark.parametrize("name,kw", [
    ("scene", dict(scene="scene")), ("dt", dict(dt=0.0)), ("dt", dict(dt=-0.01)), ("dt", dict(dt=NAN)),
    ("integrator", dict(integrator="leapfrog")), ("substeps", dict(substeps=0)),
    ("substeps", dict(substeps=1)),  # beyond the stability bound at dt = 0.05
    ("batch", dict(batch=0)), ("safety", dict(safety=0.0)), ("safety", dict(safety=1.5)),
    ("on_nonfinite", dict(on_nonfinite="ignore")),
])
def test_bad_solver_arguments(name, kw):
    args = dict(scene=Scene(cloth()), dt=0.05)
    args.update(kw)
    with pytest.raises(ValueError, match=name):
        Solver(**args)


def test_forced_unstable_substeps_error_gives_the_bound():
    sol = Solver(Scene(cloth()), dt=0.05)
    with pytest.raises(ValueError, match=r"substeps >= \d+"):
        Solver(Scene(cloth()), dt=0.05, substeps=max(1, sol.substeps // 4))


@pytest.mark.parametrize("name,control", [
    ("handle_velocity", Control(handle_velocity=(0.0, 1.0))),
    ("handle_velocity", Control(handle_velocity=np.zeros((2, 3)))),
    ("handle_velocity", Control(handle_velocity=(0.0, NAN, 0.0))),
    ("handle_velocity", Control(handle_velocity=(math.inf, 0.0, 0.0))),
    ("control.wind", Control(wind=(0.0, 1.0, 0.0))),  # the scene has no wind
])
def test_bad_control(name, control):
    sol = Solver(Scene(cloth()), dt=0.02)
    with pytest.raises(ValueError, match=name):
        sol.step(sol.make_state(), control=control)


def test_bad_wind_control_and_state_shape():
    sol = Solver(Scene(cloth(), wind=Wind()), dt=0.02)
    st = sol.make_state()
    with pytest.raises(ValueError, match="control.wind"):
        sol.step(st, control=Control(wind=(0.0, NAN, 0.0)))
    other = Solver(Scene(build_grid_cloth(5, 5)), dt=0.02).make_state()
    with pytest.raises(ValueError, match="state.x"):
        sol.step(other)


def test_nonfinite_state_raises():
    sol = Solver(Scene(cloth()), dt=0.02)
    st = sol.make_state()
    st.x[7, 1] = NAN
    with pytest.raises(SimulationDiverged):
        sol.step(st)


def test_nonfinite_state_flagged_per_cloth():
    sol = Solver(Scene(cloth(), drag=None), dt=0.02, batch=3, on_nonfinite="flag")
    st = sol.make_state()
    st.v[1, 4, 2] = math.inf
    info = sol.step(st)
    assert info.finite.tolist() == [True, False, True]
    assert not np.isfinite(st.x[1]).all() and np.isfinite(st.x[[0, 2]]).all()


def test_unstable_run_is_detected():
    scene = Scene(cloth(), drag=None)
    sol = Solver(scene, dt=0.05, substeps=2, allow_unstable=True)
    st = sol.make_state()
    with pytest.raises(SimulationDiverged):
        for _ in range(500):
            sol.step(st, control=Control(handle_velocity=(0.1, 0.0, 0.0)))
