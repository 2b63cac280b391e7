"""Bad input to the simulator (cloth_env.sim): every argument of build_grid_cloth, the parameter
objects, Scene and its colliders, Solver and its step, ClothState, the diagnostics and ClothModel, given
a wrong type or an out-of-range value, raises an error that names it (the rules: :mod:`tests.bad_input`)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cloth_env.sim import (Box, Capsule, ClothModel, ClothState, Control, Plane, Scene, Solver, Sphere,
                           SpringFamily, Tearing, Wind, build_grid_cloth, diagnostics, stable_substeps)
from cloth_env.sim.model import _ell
from tests.bad_input import (INF, NAN, Bad, T, V, _choice, _count, _expand, _flag, _ids, _init_fields, _model,
                             _non_negative, _params, _positive, _vec3, assert_raises_naming, check_table)


BAD_GRID = {
    "rows": _count(2, 4096),
    "cols": _count(2, 4096),
    "width": _positive(),
    "height": _positive(),
    "density": [Bad("1", T, {"mass": None}), Bad(True, T, {"mass": None}), Bad(0.0, V, {"mass": None}),
                Bad(NAN, V, {"mass": None}), Bad(1.0, V)],  # 1.0 together with mass: give one
    "mass": [("0.1", T), (True, T), (0.0, V), (-0.1, V), (NAN, V), (None, V)],  # None without density
    "origin": _vec3(),
    "u_axis": _vec3() + [((0.0, 0.0, 0.0), V)],
    "v_axis": _vec3() + [((0.0, 0.0, 0.0), V), ((2.0, 0.0, 0.0), V)],  # parallel to u_axis
    "structural": [((1.0, 0.0), T), ("stiff", T), (None, T)],
    "shear": [((1.0, 0.0), T), (5.0, T)],
    "bending": [((1.0, 0.0), T), ("soft", T)],
    "pinned": [("top_left", T), (None, T), (5, T), ((1.5,), T), ((True,), T), ((99,), V), (("centre",), V)],
    "handle": [(2.5, T), (True, T), ([3], T), (36, V), (-2, V), ("middle", V), ("top_left", V)],
}
BAD_SPRING_FAMILY = {"stiffness": _non_negative(), "damping": _non_negative()}
BAD_WIND = {"force_density": _vec3(), "gust_std": _non_negative(), "gust_tau": _positive()}
BAD_TEARING = {"max_force": _positive(none_ok=True, inf_ok=True),
               "max_strain": _positive(none_ok=True, inf_ok=True) + [Bad(None, V, {"max_force": None})]}
BAD_SCENE = {
    "model": [("cloth", T), (None, T), (SpringFamily(1.0), T)],
    "gravity": _vec3(),
    "drag": _non_negative(none_ok=True),
    "wind": [((0.0, 1.0, 0.0), T), ("wind", T), (Tearing(), T)],
    "tearing": [(2.0, T), ("tear", T), (Wind(), T)],
    "colliders": [(None, T), (Plane(), T), ("sphere", T), (("sphere",), T), ([Plane(), {"radius": 1}], T)],
}
BAD_COLLIDERS = {
    Plane: {"normal": _vec3() + [((0.0, 0.0, 0.0), V)],
            "offset": [("0", T), (True, T), (None, T), (NAN, V), (INF, V)],
            "mu": _non_negative(inf_ok=True)},
    Sphere: {"center": _vec3(), "radius": _positive(), "mu": _non_negative(inf_ok=True)},
    Capsule: {"a": _vec3(), "b": _vec3(), "radius": _positive(), "mu": _non_negative(inf_ok=True)},
    Box: {"center": _vec3(), "half_extents": _vec3() + [((0.0, 1.0, 1.0), V), ((0.1, -0.1, 0.1), V)],
          "mu": _non_negative(inf_ok=True)},
}
BAD_SOLVER = {
    "scene": [("scene", T), (None, T), (_model(), T)],
    "dt": _positive() + [(1e12, V)],  # 1e12: more than 10^7 substeps within the stability bound
    "substeps": _count(1, 10_000_000, none_ok=True) + [(1, V)],  # 1: beyond the stability bound
    "integrator": _choice("leapfrog"),
    "batch": _count(1, none_ok=True),
    "safety": [("0.5", T), (True, T), (None, T), (0.0, V), (1.5, V), (NAN, V)],
    "bound": _choice("eigen"),
    "allow_unstable": _flag(),
    "on_nonfinite": _choice("ignore"),
    "params": [("params", T), ({"mass_scale": 1.0}, T)],
    # projective's iteration count; 5: given to the (default) semi-implicit integrator, which has none
    "iterations": _count(1, 10_000, none_ok=True) + [(5, V)],
    "chebyshev_rho": [("0.5", T), (True, T), (-0.1, V), (1.0, V), (NAN, V), (0.5, V)],  # 0.5: not projective
    "dtype": _choice("float16") + [(np.float32, T), ("float32", V, {"integrator": "verlet"}),
                                   Bad("float32", V, {"scene": "non-grid"})],  # needs the grid path
    "strain_limit": [("0.1", T), (True, T), (0.0, V), (-0.1, V), (11.0, V), (NAN, V),
                     (0.1, V, {"integrator": "verlet"}), Bad(0.1, V, {"scene": "non-grid"})],
    "strain_limit_sweeps": [("3", T), (3.0, T), (True, T), (0, V, {"strain_limit": 0.1}),
                            (101, V, {"strain_limit": 0.1}), (4, V)],  # 4: without strain_limit
}
SOLVER_WITHOUT_RANGE = {"scene", "allow_unstable", "params"}  # params: ClothParams checks its own fields
BAD_CLOTH_STATE = {  # ClothState(x, v, alive, t) of the 6 × 6 cloth (36 particles)
    "x": [("abc", T), ([[0.0, 0.0, 0.0]] * 36, T), (np.zeros((36, 3), object), T), (np.zeros((36, 2)), V),
          (np.zeros(108), V)],
    "v": [(None, T), (np.zeros((36, 3), bool), T), (np.zeros((35, 3)), V)],
    "alive": [(1.0, T), (np.zeros((2, 3)), V)],
    "t": [(0.0, T), (np.zeros(2), V)],
}
BAD_CONTROL = {
    "handle_velocity": [Bad("abc", T), Bad(None, T), Bad([0.0, "a", 0.0], T), Bad((True, 0.0, 0.0), T),
                        Bad((0.0, 1.0), V), Bad(np.zeros((2, 3)), V), Bad((0.0, NAN, 0.0), V), Bad((INF, 0, 0), V)],
    "wind": [Bad("abc", T, {"windy": True}), Bad((0.0, 1.0), V, {"windy": True}),
             Bad((0.0, NAN, 0.0), V, {"windy": True}), Bad((0.0, 1.0, 0.0), V)],  # the scene has no wind
}
BAD_STEP = {
    "state_in": [Bad("state", T), Bad(None, T), Bad("other", V, None, "state")],
    "state_out": [Bad("state", T), Bad("other", V, None, "state")],
    "control": [Bad("control", T), Bad({"handle_velocity": (0.0, 0.0, 0.0)}, T), Bad((0.0, 0.0, 0.0), T)],
    # a single-cloth solver takes no per-cloth steps (batched ones: tests/sim/test_kernels_grid.py)
    "steps": [Bad(np.ones(1, dtype=np.int64), V), Bad("abc", T), Bad([1.0], T), Bad(2, V)],
}
BAD_DIAGNOSTICS = {
    "model": [("model", T), (None, T), ("other", V, None, "state")],
    "state": [("state", T), (None, T), ({"x": 0}, T), ("other", V)],
    "gravity": _vec3(),
}
DIAGNOSTICS = [diagnostics.kinetic_energy, diagnostics.gravitational_energy, diagnostics.spring_energy,
               diagnostics.strain, diagnostics.max_strain, diagnostics.alive_springs, diagnostics.total_energy]
BAD_MODEL_FIELDS = {  # ClothModel built directly (normally by build_grid_cloth)
    "rows": _count(1), "cols": _count(1), "width": _positive(), "height": _positive(),
    "handle": _count(-1, 35), "families": [("structural", T), (("a", 1), T)],
    # the arrays: a list is not a NumPy array
    **{n: [([0.0], T)] for n in ("x0", "mass", "inv_mass", "springs", "rest_length", "stiffness", "damping",
                                 "family", "pinned", "incidence", "incidence_sign")},
}


TABLES = [  # (what, the arguments the API has, the table, arguments that have no range)
    ("build_grid_cloth", _params(build_grid_cloth), BAD_GRID, {"structural", "shear", "bending"}),
    ("SpringFamily", _init_fields(SpringFamily), BAD_SPRING_FAMILY, set()),
    ("Wind", _init_fields(Wind), BAD_WIND, set()),
    ("Tearing", _init_fields(Tearing), BAD_TEARING, set()),
    ("Scene", _init_fields(Scene), BAD_SCENE, {"model", "wind", "tearing", "colliders"}),
    *[(c.__name__, _init_fields(c), t, set()) for c, t in BAD_COLLIDERS.items()],
    ("Solver.__init__", _params(Solver.__init__), BAD_SOLVER, SOLVER_WITHOUT_RANGE),
    ("Solver.step", _params(Solver.step), BAD_STEP, {"control"}),
    ("Control", _init_fields(Control), BAD_CONTROL, set()),
    ("ClothState", _init_fields(ClothState), BAD_CLOTH_STATE, set()),
    ("diagnostics", set().union(*map(_params, DIAGNOSTICS)), BAD_DIAGNOSTICS, set()),
    ("ClothModel", _init_fields(ClothModel), BAD_MODEL_FIELDS,
     {"x0", "mass", "inv_mass", "springs", "rest_length", "stiffness", "damping", "family", "pinned",
      "incidence", "incidence_sign", "families"}),
]


@pytest.mark.parametrize("what,names,table,no_range", TABLES, ids=[t[0] for t in TABLES])
def test_every_argument_has_bad_values(what, names, table, no_range):
    check_table(what, names, table, no_range, "tests/sim/test_bad_input.py")


GRID_CASES = _expand(BAD_GRID)


@pytest.mark.parametrize("name,bad", GRID_CASES, ids=_ids(GRID_CASES))
def test_build_grid_cloth(name, bad):
    kw = {"rows": 6, "cols": 6, name: bad.value, **(bad.extra or {})}
    assert_raises_naming(bad.exc, bad.name or name, build_grid_cloth, **kw)


PARAM_CASES = ([(SpringFamily, n, b) for n, b in _expand(BAD_SPRING_FAMILY)]
               + [(Wind, n, b) for n, b in _expand(BAD_WIND)] + [(Tearing, n, b) for n, b in _expand(BAD_TEARING)])


@pytest.mark.parametrize("cls,name,bad", PARAM_CASES, ids=[f"{c.__name__}.{n}={b.value!r:.20}" for c, n, b in PARAM_CASES])
def test_parameter_objects(cls, name, bad):
    kw = {"stiffness": 1.0} if cls is SpringFamily else {}
    assert_raises_naming(bad.exc, bad.name or name, cls, **{**kw, name: bad.value, **(bad.extra or {})})


SCENE_CASES = _expand(BAD_SCENE) + [(f"{c.__name__}.{n}", b) for c, t in BAD_COLLIDERS.items() for n, b in _expand(t)]
_COLLIDER = {c.__name__: c for c in BAD_COLLIDERS}


@pytest.mark.parametrize("name,bad", SCENE_CASES, ids=_ids(SCENE_CASES))
def test_scene_and_colliders(name, bad):
    if "." in name:  # a collider field: colliders are checked when the scene packs them
        kind, field = name.split(".")
        collider = _COLLIDER[kind](**{field: bad.value})
        assert_raises_naming(bad.exc, name, Scene, _model(), colliders=[Plane(), collider])
    else:
        assert_raises_naming(bad.exc, bad.name or name, Scene, **{"model": _model(), name: bad.value})


SOLVER_CASES = _expand(BAD_SOLVER)


@pytest.mark.parametrize("name,bad", SOLVER_CASES, ids=_ids(SOLVER_CASES))
def test_solver(name, bad):
    extra = dict(bad.extra or {})
    if extra.get("scene") == "non-grid":  # same springs, other first end: not the grid stencil
        m = _model()
        flipped = m.springs[:, ::-1].copy()
        inc, sign = _ell(m.n_particles, flipped)
        extra["scene"] = Scene(dataclasses.replace(m, springs=flipped, incidence=inc, incidence_sign=sign))
    kw = {"scene": Scene(_model()), "dt": 0.05, name: bad.value, **extra}
    assert_raises_naming(bad.exc, bad.name or name, Solver, **kw)


def test_solver_step_control_and_state():
    sol = Solver(Scene(_model()), dt=0.02)
    windy = Solver(Scene(_model(), wind=Wind()), dt=0.02)
    other = ClothState.from_model(build_grid_cloth(rows=5, cols=5))
    for name, bad in _expand(BAD_STEP):
        value = other if isinstance(bad.value, str) and bad.value == "other" else bad.value
        kw = {"state_in": sol.make_state(), name: value}
        assert_raises_naming(bad.exc, bad.name or name, sol.step, **kw)
    for name, bad in _expand(BAD_CONTROL):
        s = windy if bad.extra else sol
        assert_raises_naming(bad.exc, f"control.{name}", s.step, s.make_state(), control=Control(**{name: bad.value}))
    st = sol.make_state()
    st.alive = np.ones(3)
    assert_raises_naming(V, "state.alive", sol.step, st)
    # NumPy scalars and float32 arrays are valid controls
    windy.step(windy.make_state(), control=Control(handle_velocity=np.float32([0.1, 0, 0]),
                                                   wind=[np.float32(0.1), 0.5, np.float64(0)]))


def test_cloth_state_and_from_dict():
    good = ClothState.from_model(_model())
    for name, bad in _expand(BAD_CLOTH_STATE):
        kw = {k: getattr(good, k) for k in ("x", "v", "alive", "t")}
        kw[name] = bad.value
        assert_raises_naming(bad.exc, name, ClothState, **kw)
    assert_raises_naming(T, "state", ClothState.from_dict, "abc")
    assert_raises_naming(V, "state", ClothState.from_dict, {"x": good.x})
    assert_raises_naming(T, "x", ClothState.from_dict, {**good.to_dict(), "x": "abc"})
    no_v = {k: a for k, a in good.to_dict().items() if k != "v"}
    assert_raises_naming(V, "missing 'v'", ClothState.from_dict, no_v)
    assert_raises_naming(V, "state dict: v", ClothState.from_dict, {**no_v, "v": 0.0})  # shape ()
    ClothState.from_dict({**good.to_dict(), "x": good.x.astype(np.float32)})


@pytest.mark.parametrize("fn", DIAGNOSTICS, ids=[f.__name__ for f in DIAGNOSTICS])
def test_diagnostics(fn):
    model = _model()
    state = ClothState.from_model(model)
    other = build_grid_cloth(rows=5, cols=5)
    other_state = ClothState.from_model(other)
    good = {"model": model, "state": state}
    for name, bad in _expand(BAD_DIAGNOSTICS):
        if name not in _params(fn) or (isinstance(bad.value, str) and bad.value == "other" and "model" not in _params(fn)):
            continue  # alive_springs(state) has no model to compare with
        value = bad.value
        if isinstance(value, str) and value == "other":
            value = other if name == "model" else other_state
        args = {k: v for k, v in good.items() if k in _params(fn)}
        args[name] = value
        assert_raises_naming(bad.exc, bad.name or name, fn, **args)
    fn(**{k: v for k, v in good.items() if k in _params(fn)})


def test_cloth_model_fields():
    good = _model()
    for name, bad in _expand(BAD_MODEL_FIELDS):
        assert_raises_naming(bad.exc, name, dataclasses.replace, good, **{name: bad.value})
    assert_raises_naming(T, "family", good.family_mask, 1)
    assert_raises_naming(V, "family", good.family_mask, "diagonal")


def test_sim_accepts_numpy_scalars():
    model = build_grid_cloth(rows=np.int64(6), cols=np.int32(6), width=np.float32(0.5), height=np.float64(0.5),
                             mass=np.float32(0.1), origin=np.array([0, 0, 1], np.float32),
                             structural=SpringFamily(np.float32(100.0), np.float64(0.01)),
                             pinned=(np.int64(0),), handle=np.int64(5))
    scene = Scene(model, gravity=np.array([0, 0, -9.81], np.float32), drag=np.float32(0.1),
                  wind=Wind(np.array([0, 0.5, 0], np.float32), np.float32(0.1), np.float64(0.5)),
                  tearing=Tearing(max_force=np.float32(3.0), max_strain=np.float64(1.0)),
                  colliders=[Plane(np.array([0, 0, 1]), np.float32(0.0), np.float32(0.5)),
                             Sphere(np.array([0.25, 0.2, 0.1]), np.float32(0.1), np.inf),
                             Capsule(radius=np.float64(0.05)), Box(half_extents=np.float32([0.1, 0.1, 0.1]))])
    sol = Solver(scene, dt=np.float32(0.05), batch=np.int64(2), safety=np.float64(0.5),
                 integrator="semi_implicit", allow_unstable=np.bool_(False))
    state = sol.make_state()
    sol.step(state, control=Control(handle_velocity=np.zeros((2, 3), np.float32)))
    for fn in DIAGNOSTICS:
        fn(state) if fn is diagnostics.alive_springs else fn(model, state)
    diagnostics.total_energy(model, state, gravity=np.float32([0, 0, -9.81]))


def test_dt_that_needs_more_substeps_than_allowed():
    """A control step too long for 10^7 stable substeps is a bad ``dt`` (not a bad ``substeps``,
    which the caller did not give): the message names dt and its largest allowed value."""
    for fn, kw in ((Solver, {"scene": Scene(_model()), "dt": 1e12}),
                   (stable_substeps, {"scene": Scene(_model()), "dt": 1e12})):
        assert_raises_naming(V, "dt must be a real number in (0, ", fn, **kw)
    # just below the limit: allowed, at most 10^7 substeps
    sol = Solver(Scene(_model()), dt=0.05)
    dt_max = 10_000_000 * sol.safety * sol.h_max
    assert 9_990_000 <= stable_substeps(Scene(_model()), 0.999 * dt_max) <= 10_000_000


def test_non_negative_changes_only_negative_zero():
    """``check.non_negative`` (every ">= 0" argument) turns -0.0 into +0.0 and keeps every other
    value's bits."""
    from cloth_env.sim import _validate as check

    for value in (-0.0, np.float64(-0.0), np.float32(-0.0)):
        got = check.non_negative("a", value)
        assert got == 0.0 and math.copysign(1.0, got) == 1.0
    for value in (0.0, 5e-324, 1e-300, 0.02, 3, np.float32(0.1), np.int64(7), 1.7976931348623157e308):
        got = check.non_negative("a", value)
        assert type(got) is float and np.float64(got).tobytes() == np.float64(value).tobytes()
    assert check.non_negative("a", INF, allow_inf=True) == INF and check.non_negative("a", None, none=True) is None
