"""Bad input to the envs and their task: every argument of TaskConfig, ClothDragEnv (EnvOptions),
ClothDragVectorEnv, reset and step, given a wrong type or an out-of-range value, raises an error that
names it (the rules: :mod:`tests.bad_input`; the simulator's arguments: tests/sim/test_bad_input.py)."""

from __future__ import annotations

import dataclasses
import inspect
import math

import numpy as np
import pytest

from cloth_env.envs.cloth_drag import ClothDragEnv
from cloth_env.envs.options import EnvOptions, split_kwargs
from cloth_env.envs.task import TaskConfig
from cloth_env.envs.vector import ClothDragVectorEnv
from tests.bad_input import (INF, NAN, Bad, T, V, _choice, _count, _expand, _flag, _ids, _init_fields,
                             _non_negative, _params, _positive, _vec3, assert_raises_naming, check_table)

SMALL = dict(rows=6, cols=6, max_force=4.5)  # 36 particles: the target drape is cheap


# -- TaskConfig: every field ------------------------------------------------------------------------
BAD_TASK = {
    "rows": _count(3, 256),
    "cols": _count(3, 256),
    "size": _positive(),
    "mass": _positive(),
    "pin_height": _non_negative(),
    "stiffness": _vec3() + [((-1.0, 1.0, 1.0), V), ((0.0, 1.0, 1.0), V, None, "stiffness[0]")],
    "damping": _vec3() + [((0.0, -0.1, 0.0), V)],
    "sphere_center": _vec3(),
    "sphere_radius": _positive(),
    "sphere": _flag(),
    "friction": _non_negative(inf_ok=True),
    "ground_friction": _non_negative(none_ok=True, inf_ok=True),
    "max_force": _positive(none_ok=True, inf_ok=True),
    "max_strain": _positive(none_ok=True, inf_ok=True),
    "drag": _non_negative(none_ok=True),
    "wind": _vec3(none_ok=True),
    "gust_std": _non_negative(),
    "gust_tau": _positive(),
    "dt": _positive(),
    "substeps": _count(1, 1_000_000, none_ok=True),
    "integrator": _choice("leapfrog"),
    "substep_bound": _choice("eigen"),
    "substep_safety": [("0.5", T), (True, T), (None, T), (0.0, V), (1.5, V), (NAN, V)],
    "dtype": _choice("float16") + [(np.float32, T), ("float32", V, {"integrator": "verlet"})],
    "strain_limit": [("0.1", T), (True, T), ([0.1], T), (0.0, V), (-0.1, V), (11.0, V), (NAN, V), (INF, V),
                     (0.1, V, {"integrator": "verlet"})],
    # a count in [1, 100], and None without strain_limit (4: given alone)
    "strain_limit_sweeps": [("3", T), (3.0, T), (True, T), (0, V, {"strain_limit": 0.1}),
                            (101, V, {"strain_limit": 0.1}), (4, V)],
    "max_handle_speed": _positive(),
    "workspace_low": _vec3() + [((-1.0, -1.0, -0.1), V), ((1.0, 1.0, 1.0), V)],  # below ground; not < high
    "workspace_high": _vec3() + [((0.3, 0.75, 0.9), V), ((-1.0, -1.0, 0.5), V)],  # excludes the handle; < low
    "start_offset": _non_negative() + [(0.5, V)],  # the start leaves the workspace
    "start_velocity_noise": _non_negative(),
    "drape_scale": _positive(),
    "reward_scale": _positive(none_ok=True),
    "reward_mode": _choice("dense"),
    "progress_epsilon": _positive(),
    "success_distance": _positive(),
    "tear_penalty": _non_negative(),
    "destroy_fraction": [("0.1", T), (True, T), (None, T), (-0.1, V), (1.5, V), (NAN, V)],
    "reference_steps": _count(1, 100_000),
    "scripted_speed": _positive(),
    "scripted_plan": _choice("zigzag"),
    "handle_reach": _positive(none_ok=True),
    "plan_ground_margin": _flag(),
    "objective": _choice("distance") + [("cover", V, {"reward_mode": "log"})],  # the log modes need a distance
    "cover_height": _non_negative(),
    "cover_scale": _positive(),
    "rest_speed": _positive(),
    "success_score": [("0.5", T), (True, T), (None, T), (-0.1, V), (1.5, V), (NAN, V)],
    "cover_cap_deg": [("60", T), (True, T), (None, T), (0.5, V), (91.0, V), (NAN, V)],
}
FIELDS_WITHOUT_RANGE = {"sphere", "plan_ground_margin"}  # True/False: nothing is out of range

# Valid NumPy values (and the Python type stored) of the fields whose default is None; the others
# get the NumPy version of their default.
GOOD_TASK_OPTIONAL = {"wind": (np.array([0.0, 0.5, 0.0], np.float32), tuple), "substeps": (np.int32(40), int),
                      "reward_scale": (np.float32(0.04), float), "ground_friction": (np.float32(0.5), float),
                      "max_strain": (np.float64(1.5), float), "handle_reach": (np.float32(0.45), float),
                      "strain_limit": (np.float32(0.05), float),
                      "strain_limit_sweeps": (np.int16(2), int, {"strain_limit": 0.05})}  # (, other fields)


def _numpy_version(value):
    if isinstance(value, bool):
        return np.bool_(value)
    if isinstance(value, int):
        return np.int64(value)
    if isinstance(value, float):
        return np.float32(value)
    if isinstance(value, tuple):
        return np.array(value, np.float32)
    return value  # strings stay strings


TASK_CASES = _expand(BAD_TASK)


@pytest.mark.parametrize("name,bad", TASK_CASES, ids=_ids(TASK_CASES))
def test_task_config_field(name, bad):
    assert_raises_naming(bad.exc, bad.name or name, TaskConfig, **{name: bad.value, **(bad.extra or {})})


@pytest.mark.parametrize("field", [f.name for f in dataclasses.fields(TaskConfig)])
def test_task_config_accepts_numpy_scalars(field):
    default = getattr(TaskConfig(), field)
    if default is None:
        assert field in GOOD_TASK_OPTIONAL, f"add a valid NumPy value of {field} to GOOD_TASK_OPTIONAL"
        value, expected_type, *others = GOOD_TASK_OPTIONAL[field]
    else:
        value, expected_type, others = _numpy_version(default), type(default), []
    cfg = TaskConfig(**{field: value}, **(others[0] if others else {}))
    got = getattr(cfg, field)
    assert type(got) is expected_type  # stored as Python types: hashable, exact repr
    if isinstance(got, tuple):
        assert got == tuple(float(v) for v in value)
    elif not isinstance(got, str):
        assert got == value
    hash(cfg)  # the target-drape cache keys on it


def test_task_config_unknown_keyword():
    assert_raises_naming(V, "bogus", TaskConfig.from_kwargs, bogus=1)


def test_dt_that_needs_more_substeps_than_allowed():
    """A control step too long for 10^7 stable substeps is a bad ``dt`` (not a bad ``substeps``,
    which the caller did not give): the message names dt and its largest allowed value (the
    simulator's own case: tests/sim/test_bad_input.py)."""
    assert_raises_naming(V, "dt must be a real number in (0, ", ClothDragEnv, **{**SMALL, "dt": 1e12})


@pytest.mark.parametrize("name", ["start_offset", "start_velocity_noise"])
def test_negative_zero_is_zero(name):
    """-0.0 is a valid 0 (it used to fail inside NumPy's samplers: ``high - low < 0``, ``scale < 0``);
    it is stored as +0.0 and the episode is the one of 0.0, bit for bit."""
    cfg = TaskConfig(**{name: -0.0})
    assert math.copysign(1.0, getattr(cfg, name)) == 1.0 and cfg == TaskConfig(**{name: 0.0})
    obs = [ClothDragEnv(**SMALL, observe_velocities=True, **{name: z}).reset(seed=0)[0] for z in (-0.0, 0.0)]
    np.testing.assert_array_equal(obs[0], obs[1])


# -- ClothDragEnv: render_mode and every field of EnvOptions (the other keywords are TaskConfig's) ---
BAD_ENV = {
    "render_mode": [(3, T), (True, T), (["human"], T), ("ascii", V), ("rgb_array_list", V)],
    "observe_velocities": _flag(),
    "observe_target": _flag(),
    "observe_sphere": _flag(none_ok=True),  # None: True with variations, else False
    "terminate_on_success": _flag(),
    "horizon": _count(1, 1_000_000, none_ok=True),
    "observe_time": _flag() + [(True, V, {"horizon": None}, "horizon")],
    "render_size": [("big", T), (None, T), ((480.0, 360.0), T), ((True, 360), T), ({"w": 480}, T),
                    ((480,), V), ((480, 360, 3), V), ((8, 360), V), ((480, 5000), V)],
    "target": [("abc", T), ([["a", "b", "c"]] * 36, T), (np.zeros((36, 3), object), T),
               (np.zeros((5, 3)), V), (np.zeros(108), V), (np.full((36, 3), NAN), V)],
    # variations: checked before any variation is generated
    "variations": [(3, T), (True, T), (["train"], T), ("valid", V), ("Train", V)],
    "num_variations": [Bad("3", T, {"variations": "train"}), Bad(2.0, T, {"variations": "train"}),
                       Bad(True, T, {"variations": "train"}), Bad(0, V, {"variations": "train"}),
                       Bad(5, V)],  # without variations
    "variation_space": [Bad("space", T, {"variations": "train"}), Bad({"sphere_radius": (0.1, 0.2)}, T,
                                                                      {"variations": "train"})],
    "observe_material": _flag() + [(True, V)],  # without variations
    # image observations
    "obs_mode": [(3, T), (True, T), (["depth"], T), ("pixels", V), ("Depth", V)],
    "image_size": [("64", T), (None, T), ((64.0, 64.0), T), ((64,), V), ((4, 64), V), ((64, 2000), V)],
    "camera": [("front", T), (3, T), Bad({"fov": 40}, V), Bad({"fov_y": 0.0}, V, None, "fov_y")],
    "image_state": [(3, T), (True, T), ("all", V), Bad("extras", V, None, "image_state")],  # positions mode
    "obs_frame": [(3, T), (None, T), (["sphere"], T), ("cloth", V), ("Sphere", V)],
    # residual actions on the scripted plan
    "action_base": [(3, T), (True, T), (["scripted"], T), ("plan", V), ("Scripted", V)],
    "residual_scale": [("0.05", T), (None, T), (True, T), (NAN, V), (0.0, V), (-0.05, V), (0.6, V)],
    "residual_after_plan": _flag() + [(True, V)],  # without action_base
    "residual_deadzone": [("0.1", T), (None, T), (True, T), Bad(NAN, V, {"action_base": "scripted"}),
                          Bad(-0.1, V, {"action_base": "scripted"}), Bad(0.95, V, {"action_base": "scripted"}),
                          (0.1, V)],  # without action_base
}
# No range: True or False; a VariationSpace (which checks its own fields).
ENV_FLAGS = {"observe_velocities", "observe_target", "observe_sphere", "terminate_on_success", "variation_space"}
ENV_CASES = _expand(BAD_ENV)


@pytest.mark.parametrize("name,bad", ENV_CASES, ids=_ids(ENV_CASES))
def test_env_keyword(name, bad):
    assert_raises_naming(bad.exc, bad.name or name, ClothDragEnv, **{**SMALL, name: bad.value, **(bad.extra or {})})


@pytest.mark.parametrize("name,bad", [(n, b) for n, b in ENV_CASES if n != "render_mode"],
                         ids=_ids([(n, b) for n, b in ENV_CASES if n != "render_mode"]))
def test_split_kwargs_rejects_env_keyword(name, bad):
    # Every bad env keyword is caught by split_kwargs, which builds nothing (tests/envs/test_options.py
    # checks that no variation loader or solver runs).
    assert_raises_naming(bad.exc, bad.name or name, split_kwargs, {**SMALL, name: bad.value, **(bad.extra or {})})


@pytest.mark.parametrize("name,bad", [(n, b) for n, b in TASK_CASES if n not in SMALL][::3])
def test_env_passes_task_fields_through(name, bad):
    # Every third TaskConfig case through the env (all of them run on TaskConfig directly above).
    assert_raises_naming(bad.exc, bad.name or name, ClothDragEnv, **{**SMALL, name: bad.value, **(bad.extra or {})})


def test_env_unknown_keyword():
    assert_raises_naming(V, "bogus", ClothDragEnv, **SMALL, bogus=1)


@pytest.mark.filterwarnings("ignore:.*not in the possible render_modes")  # gymnasium's, for 'ascii'
def test_gym_make_render_mode_wrong_type():
    """gym.make tests ``render_mode in metadata["render_modes"]`` (then calls ``render_mode.endswith``)
    before it calls the entry point: that test (a ``check.Choices``) names a wrong type."""
    import gymnasium as gym

    import cloth_env  # noqa: F401 (registers the ids)
    for value in (3, 3.0, True, ["human"], b"human"):
        assert_raises_naming(T, "render_mode", gym.make, "ClothDrag-v0", render_mode=value, **SMALL)
    assert_raises_naming(V, "render_mode", gym.make, "ClothDrag-v0", render_mode="ascii", **SMALL)
    assert_raises_naming(T, "render_mode", gym.make_vec, "ClothDrag-v0", 2, vectorization_mode="vector_entry_point",
                         render_mode=3, **SMALL)
    # gym.make's own handling of the valid strings is unchanged: "rgb_array_list" collects frames
    env = gym.make("ClothDrag-v0", render_mode="rgb_array_list", **SMALL)
    assert isinstance(env, gym.wrappers.RenderCollection) and env.unwrapped.render_mode == "rgb_array"
    env.close()


@pytest.fixture(scope="module")
def env():
    e = ClothDragEnv(**SMALL)
    e.reset(seed=0)
    return e


BAD_SEED = [("1", T), (1.5, T), (True, T), ([1], T), (np.float64(2.0), T), (-1, V)]
BAD_OPTIONS = [  # Bad(options, exc, None, the text the message must contain)
    Bad("abc", T, None, "options"), Bad([("handle_offset", (0.0, 0.0, 0.0))], T, None, "options"),
    Bad({"nope": 1}, V, None, "nope"),
    Bad({"handle_offset": "abc"}, T, None, "handle_offset"), Bad({"handle_offset": None}, T, None, "handle_offset"),
    Bad({"handle_offset": (0.0, 0.0)}, V, None, "handle_offset"),
    Bad({"handle_offset": (0.5, 0.0, 0.0)}, V, None, "handle_offset"),
    Bad({"handle_offset": (NAN, 0.0, 0.0)}, V, None, "handle_offset"),
    Bad({"velocity_noise": "x"}, T, None, "velocity_noise"),
    Bad({"velocity_noise": np.zeros((5, 3))}, V, None, "velocity_noise"),
    Bad({"velocity_noise": np.full((36, 3), INF)}, V, None, "velocity_noise"),
]
BAD_ACTIONS = [("abc", T), (None, T), ({"x": 1.0}, T), ([0.1, "a", 0.0], T), ([True, False, True], T),
               (np.array([0.1, 0.2, 0.3], dtype=object), T), ([[0.0, 0.0], [0.0]], T),
               (np.zeros(2), V), (np.zeros((1, 3)), V), (0.5, V), ([NAN, 0.0, 0.0], V), ([0.0, INF, 0.0], V)]


@pytest.mark.parametrize("value,exc", BAD_SEED)
def test_env_reset_seed(env, value, exc):
    assert_raises_naming(exc, "seed", env.reset, seed=value)


@pytest.mark.parametrize("bad", BAD_OPTIONS, ids=[repr(b.value)[:30] for b in BAD_OPTIONS])
def test_env_reset_options(env, bad):
    assert_raises_naming(bad.exc, bad.name, env.reset, options=bad.value)


@pytest.mark.parametrize("value,exc", BAD_ACTIONS, ids=[repr(a)[:30] for a, _ in BAD_ACTIONS])
def test_env_step_action(env, value, exc):
    env.reset(seed=0)
    assert_raises_naming(exc, "action", env.step, value)


def test_env_set_state(env):
    env.reset(seed=0)
    good = env.get_state()
    other = ClothDragEnv(rows=7, cols=7, max_force=4.5, target=np.zeros((49, 3))).get_state()
    cases = [("abc", T, "state"), ({}, V, "state"), ({**good, "cloth": "x"}, T, "state"),
             ({**good, "cloth": other["cloth"]}, V, "state"),
             ({**good, "cloth": {**good["cloth"], "x": "abc"}}, T, "x"),
             ({**good, "steps": "3"}, T, "steps"), ({**good, "steps": -1}, V, "steps"),
             ({**good, "torn_total": 1.0}, T, "torn_total"), ({**good, "dead": 0}, T, "dead"),
             ({**good, "gust": (0.0, 0.0)}, V, "gust"), ({**good, "last_obs": np.zeros(3)}, V, "last_obs"),
             ({**good, "last_metrics": 1.0}, T, "last_metrics"), ({**good, "rng": "x"}, V, "rng"),
             ({**good, "cloth": {k: a for k, a in good["cloth"].items() if k != "v"}}, V, "'v'"),  # no v
             ({**good, "cloth": {**good["cloth"], "v": 0.0}}, V, "v must have the shape")]
    for value, exc, name in cases:
        assert_raises_naming(exc, name, env.set_state, value)
    env.set_state(good)  # a rejected state changed nothing; the good one still restores


def test_env_accepts_numpy_scalars():
    e = ClothDragEnv(render_mode=None, observe_velocities=np.bool_(True), observe_sphere=np.bool_(False),
                     terminate_on_success=np.bool_(False), horizon=np.int64(5), observe_time=np.bool_(True),
                     render_size=np.array([64, 48], np.int32), target=np.zeros((36, 3), np.float32),
                     rows=np.int64(6), cols=np.int32(6), max_force=np.float32(4.5), dt=np.float64(0.05))
    assert e.horizon == 5 and type(e.horizon) is int and e._size == (64, 48)
    obs, _ = e.reset(seed=np.int64(3), options={"handle_offset": np.array([0.01, 0, 0], np.float32)})
    ref, _ = ClothDragEnv(**SMALL, observe_velocities=True, horizon=5, observe_time=True,
                          target=np.zeros((36, 3))).reset(seed=3, options={"handle_offset": (np.float32(0.01), 0, 0)})
    np.testing.assert_array_equal(obs, ref)
    for action in (np.float32([0.1, 0.2, 0.0]), [np.float64(0.1), 0.2, 0], (1, 0, -1), np.array([0, 1, 0])):
        e.step(action)
    e.set_state(e.get_state())


# -- ClothDragVectorEnv ----------------------------------------------------------------------------
BAD_VEC = {
    "num_envs": _count(1, 65_536),
    "max_episode_steps": _count(1, none_ok=True),
    **BAD_ENV,
}
VEC_CASES = _expand(BAD_VEC)


@pytest.mark.parametrize("name,bad", VEC_CASES, ids=_ids(VEC_CASES))
def test_vector_env_keyword(name, bad):
    kw = {"num_envs": 2, **SMALL, name: bad.value, **(bad.extra or {})}
    assert_raises_naming(bad.exc, bad.name or name, ClothDragVectorEnv, **kw)


@pytest.fixture(scope="module")
def venv():
    v = ClothDragVectorEnv(np.int64(2), max_episode_steps=np.int32(5), **SMALL)
    v.reset(seed=np.int64(0))
    return v


def test_vector_env_reset_and_step(venv):
    seeds = [b for b in BAD_SEED if b[0] != [1]] + [([1], V), ([1, 2, 3], V), ([1, "a"], T), ([1, -1], V),
                                                    ((1.5, None), T)]  # a list of num_envs = 2 seeds
    for value, exc in seeds:
        assert_raises_naming(exc, "seed", venv.reset, seed=value)
    options = BAD_OPTIONS + [Bad({"reset_mask": [1, 0]}, T, None, "reset_mask"),
                             Bad({"reset_mask": "ab"}, T, None, "reset_mask"),
                             Bad({"reset_mask": np.zeros(2, bool)}, V, None, "reset_mask"),  # no True
                             Bad({"reset_mask": np.ones(3, bool)}, V, None, "reset_mask")]
    for bad in options:  # the options apply to every reset sub-env: velocity_noise is (36, 3)
        assert_raises_naming(bad.exc, bad.name, venv.reset, options=bad.value)
    venv.reset(seed=[np.int64(4), None], options={"reset_mask": np.array([True, False])})
    for value, exc in BAD_ACTIONS + [(np.zeros((3, 3)), V), ([[0.0, NAN, 0.0], [0.0, 0.0, 0.0]], V),
                                     (np.zeros((2, 3), object), T)]:
        assert_raises_naming(exc, "actions", venv.step, value)
    venv.step(np.zeros((2, 3), np.float32))
    venv.step([[np.float64(0.1), 0, 0], (0, 0, 1)])
    for value, exc in [("0", T), (True, T), (2, V), (-1, V)]:
        assert_raises_naming(exc, "index", venv.render_env, value)


def test_sb3_adapter():
    sb3_vec = pytest.importorskip("cloth_env.envs.sb3_vec")
    names = set(inspect.signature(sb3_vec.ClothDragSB3VecEnv.__init__).parameters) - {"self", "kwargs"}
    assert names == {"num_envs", "render_mode", "venv"}, f"new keyword(s): add cases for {names}"
    assert_raises_naming(T, "num_envs", sb3_vec.ClothDragSB3VecEnv, "2", **SMALL)
    assert_raises_naming(V, "num_envs", sb3_vec.ClothDragSB3VecEnv, 0, **SMALL)
    assert_raises_naming(T, "render_mode", sb3_vec.ClothDragSB3VecEnv, 2, 3, **SMALL)
    with pytest.raises(ValueError, match="venv"):  # (a TypeError too, once sb3_vec uses ArgumentTypeError)
        sb3_vec.ClothDragSB3VecEnv(venv="native")
    assert_raises_naming(T, "rows", sb3_vec.ClothDragSB3VecEnv, 2, rows="6")
    v = sb3_vec.ClothDragSB3VecEnv(np.int64(2), **SMALL)
    v.seed(np.int64(1))
    v.reset()
    for value, exc in [("abc", T), (np.zeros((2, 3), object), T), (np.zeros((3, 3)), V), (np.full((2, 3), NAN), V)]:
        v.step_async(value)
        assert_raises_naming(exc, "actions", v.step_wait)
    v.seed(-5)
    assert_raises_naming(V, "seed", v.reset)


TABLES = [  # (what, the arguments the API has, the table, arguments that have no range)
    ("TaskConfig", _init_fields(TaskConfig), BAD_TASK, FIELDS_WITHOUT_RANGE),
    ("ClothDragEnv.__init__", _params(ClothDragEnv.__init__) | _init_fields(EnvOptions), BAD_ENV, ENV_FLAGS),
    ("ClothDragVectorEnv.__init__", _params(ClothDragVectorEnv.__init__) | _init_fields(EnvOptions), BAD_VEC,
     ENV_FLAGS),
    ("ClothDragEnv.reset", _params(ClothDragEnv.reset), {"seed": BAD_SEED, "options": BAD_OPTIONS}, set()),
    ("ClothDragEnv.step", _params(ClothDragEnv.step), {"action": BAD_ACTIONS}, set()),
]


@pytest.mark.parametrize("what,names,table,no_range", TABLES, ids=[t[0] for t in TABLES])
def test_every_argument_has_bad_values(what, names, table, no_range):
    check_table(what, names, table, no_range, "tests/envs/test_bad_input.py")
