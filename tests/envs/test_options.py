"""Issue #40 §1: the env's keywords split into a TaskConfig and an EnvOptions, both checked before
any work; the single and the native vector env build from the same pair."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import cloth_env  # noqa: F401 (registers the ids)
from cloth_env._versions import V1_KWARGS, V2_KWARGS
from cloth_env.envs import task
from cloth_env.envs import variations as V
from cloth_env.envs.cloth_drag import ClothDragEnv
from cloth_env.envs.options import OPTION_NAMES, TASK_NAMES, EnvOptions, split_kwargs
from cloth_env.envs.task import TaskConfig
from cloth_env.envs.vector import ClothDragVectorEnv

SMALL = dict(rows=6, cols=6, max_force=4.5)


class Work(Exception):
    """Raised by the patched loader and solver: the env started real work."""


@pytest.fixture
def no_work(monkeypatch):
    """Every path to a variation set or a simulation raises :class:`Work`."""
    def work(*args, **kwargs):
        raise Work

    monkeypatch.setattr(V, "load_variations", work)
    monkeypatch.setattr(V, "generate", work)
    monkeypatch.setattr(task, "make_solver", work)
    monkeypatch.setattr(task, "Solver", work)
    monkeypatch.setattr(task, "build_scene", work)
    monkeypatch.setattr(cloth_env.sim, "Solver", work)
    monkeypatch.setattr(cloth_env.sim.solver, "Solver", work)


# Bad options (most with variations="train", so a late check would come after the loader), each
# with a word its message must contain.
BAD = [
    (dict(obs_mode="pixels", variations="train"), "obs_mode"),
    (dict(obs_mode="Depth"), "obs_mode"),
    (dict(image_state="extras", variations="train"), "image_state"),
    (dict(image_state="extras", obs_mode="depth"), "image_state"),  # nothing besides the particles
    (dict(image_size=(4, 64), obs_mode="depth", variations="train"), "image_size"),
    (dict(camera={"fov": 40}, variations="train"), "camera"),
    (dict(observe_time=True, variations="train"), "horizon"),
    (dict(horizon=0, variations="train"), "horizon"),
    (dict(observe_material=True), "observe_material"),
    (dict(num_variations=0, variations="train"), "num_variations"),
    (dict(num_variations=5), "num_variations"),
    (dict(variation_space={"sphere_radius": (0.1, 0.2)}, variations="train"), "variation_space"),
    (dict(variations="trian"), "variations"),
    (dict(residual_after_plan=True, variations="train"), "residual_after_plan"),
    (dict(residual_deadzone=0.1), "residual_deadzone"),
    (dict(residual_scale=0.6, action_base="scripted", variations="train"), "residual_scale"),
    (dict(action_base="plan"), "action_base"),
    (dict(obs_frame="cloth", variations="train"), "obs_frame"),
    (dict(render_size=(8, 8), variations="train"), "render_size"),
    (dict(target=np.zeros((5, 3))), "target"),  # the wrong cloth: found before the target is simulated
    (dict(target=np.zeros((36, 3)), variations="train"), "target"),
    (dict(observe_target=True, objective="cover", variations="train"), "observe_target"),
    (dict(target=np.zeros((36, 3)), objective="cover", reward_mode="progress"), "target"),
    (dict(reward_mode="log", objective="cover", variations="train"), "reward_mode"),  # a TaskConfig check
    (dict(bogus=1, variations="train"), "bogus"),
]


@pytest.mark.parametrize("kw,word", BAD, ids=[f"{i}-{w}" for i, (_, w) in enumerate(BAD)])
def test_bad_option_raises_before_any_work(no_work, kw, word):
    for make in (lambda: ClothDragEnv(**SMALL, **kw), lambda: ClothDragVectorEnv(2, **SMALL, **kw),
                 lambda: split_kwargs({**SMALL, **kw})):
        with pytest.raises(ValueError) as e:  # (wrong types: ArgumentTypeError, also a ValueError)
            make()
        assert word in str(e.value)


def test_bad_option_through_gym_make_raises_before_any_work(no_work):
    for env_id, kw in (("ClothDrag-v2", dict(obs_mode="pixels", variations="train")),
                       ("ClothDrag-v1", dict(observe_target=True, image_state="extras", variations="train")),
                       ("ClothDrag-v2", dict(observe_target=True, variations="train"))):
        with pytest.raises(ValueError):
            gym.make(env_id, **kw)
        with pytest.raises(ValueError):
            gym.make_vec(env_id, 2, vectorization_mode="vector_entry_point", **kw)


def test_the_patches_stop_real_work(no_work):
    """The control: with good options the same patches are reached (else the test above proves nothing)."""
    for kw in (dict(variations="train"), {}, dict(obs_mode="depth")):
        for make in (lambda: ClothDragEnv(**SMALL, **kw), lambda: ClothDragVectorEnv(2, **SMALL, **kw)):
            with pytest.raises(Work):
                make()


def test_split_kwargs():
    cfg, options = split_kwargs({**V1_KWARGS, "obs_mode": "depth", "rows": 8})
    assert cfg == TaskConfig(**{k: v for k, v in V1_KWARGS.items() if k in TASK_NAMES}, rows=8)
    assert options == EnvOptions(horizon=150, observe_time=True, obs_mode="depth")
    assert set(TASK_NAMES).isdisjoint(OPTION_NAMES)
    with pytest.raises(ValueError, match="unknown ClothDrag argument.*'bogus'.*allowed") as e:
        split_kwargs({"bogus": 1, "rows": 8})
    assert "horizon" in str(e.value) and "max_handle_speed" in str(e.value)  # both sets are listed
    hash(options)  # frozen and hashable, like TaskConfig
    # a given target is stored exactly (a tuple of rows) and given back as an array
    t = np.random.default_rng(0).normal(size=(36, 3)).astype(np.float32)
    o = EnvOptions(target=t)
    assert o == EnvOptions(target=t.astype(np.float64)) and hash(o) == hash(EnvOptions(target=t.tolist()))
    np.testing.assert_array_equal(o.target_array(), t.astype(np.float64))
    assert EnvOptions(**o.to_dict()) == o and dataclasses.replace(o, horizon=5).target == o.target
    # options normalised to Python types, a camera dict to a Camera of image_size
    o = EnvOptions(horizon=np.int64(5), observe_sphere=np.bool_(True), image_size=np.array([32, 24]),
                   camera={"fov_y": 50.0})
    assert type(o.horizon) is int and o.observe_sphere is True and o.image_size == (32, 24)
    assert (o.camera.width, o.camera.height, o.camera.fov_y) == (32, 24, 50.0)
    assert EnvOptions().sees_sphere is False and EnvOptions(variations="train").sees_sphere is True
    assert EnvOptions(variations="train", observe_sphere=False).sees_sphere is False


def test_versions_are_named_fields():
    """v0 is TaskConfig() (no ground margin for its plan); v1 and v2 set it in _versions.py."""
    assert TaskConfig().plan_ground_margin is False
    assert V1_KWARGS["plan_ground_margin"] is True and V2_KWARGS["plan_ground_margin"] is True
    low = dict(sphere_center=(0.25, 0.22, 0.01), sphere_radius=0.01)  # the plan's last waypoint below 3 cm
    for margin in (False, True):
        w = task.scripted_waypoints(TaskConfig(**low, plan_ground_margin=margin))
        assert (w[:, 2].min() >= 0.03) == margin


def test_from_config_is_the_keyword_env():
    kw = dict(**SMALL, observe_velocities=True, horizon=20, observe_time=True, action_base="scripted")
    cfg, options = split_kwargs(kw)
    runs = []
    for env in (ClothDragEnv(**kw), ClothDragEnv.from_config(cfg, options)):
        obs = [env.reset(seed=1)[0]] + [env.step(np.full(3, 0.2))[0] for _ in range(3)]
        runs.append(np.stack(obs))
        assert env.options == options and env.cfg == cfg
    np.testing.assert_array_equal(*runs)
    venvs = (ClothDragVectorEnv(2, **kw), ClothDragVectorEnv.from_config(2, cfg, options))
    obs = [np.stack([v.reset(seed=1)[0]] + [v.step(np.full((2, 3), 0.2))[0] for _ in range(3)]) for v in venvs]
    np.testing.assert_array_equal(*obs)
    # sub-env 0 (seed 1) is the single env (to round-off: the batched kernels, tests/envs/test_vector.py)
    np.testing.assert_allclose(obs[0][:, 0], runs[0], rtol=0, atol=1e-5)
    assert ClothDragEnv.from_config().cfg == TaskConfig()  # the defaults: v0
    with pytest.raises(TypeError, match="options"):
        ClothDragEnv.from_config(cfg, dict(horizon=5))


def test_vector_env_has_no_twin():
    venv = ClothDragVectorEnv(2, **SMALL, render_mode="rgb_array")
    assert not hasattr(venv, "_twin") and isinstance(venv.options, EnvOptions)
    assert not any(isinstance(v, gym.Env) for v in vars(venv).values())
    venv.reset(seed=0)
    assert venv.render().shape == (360, 480, 3)
    venv.close()
