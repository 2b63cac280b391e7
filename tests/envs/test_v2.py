"""ClothDrag-v2: the cover objective (against the NumPy reference), its reward, its variations
(no rollouts), its physics defaults and the native vector env (the planner: tests/agents/test_planner.py)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import cloth_env  # noqa: F401
from cloth_env._versions import V2_KWARGS
from cloth_env.envs import objectives, task, variations
from cloth_env.envs.task import TaskConfig
from tests import naive

CFG = TaskConfig(**{k: v for k, v in V2_KWARGS.items() if k in {f.name for f in dataclasses.fields(TaskConfig)}})


def _states(n=6, seed=0):
    """Cloth states from the settled start, scattered around the sphere, with velocities."""
    rng = np.random.default_rng(seed)
    x0 = task.settled_state(CFG).x
    m = task.build_scene(CFG).model
    c = np.asarray(CFG.sphere_center)
    xs = []
    for i in range(n):  # from hanging far away (i = 0) to lying on the sphere's top
        lift = c + rng.normal(0, 0.05, (m.n_particles, 3)) * (i / n)
        xs.append((1 - i / n) * x0 + (i / n) * lift)
    x = np.stack(xs)
    v = rng.normal(0, 0.05, x.shape) * np.linspace(0, 2, n)[:, None, None]
    alive = np.ones((n, m.springs.shape[0]))
    alive[1, :3] = 0.0
    return m, x, v, alive


def test_v2_registered_with_fast_physics_and_cover_objective():
    env = gym.make("ClothDrag-v2")
    cfg = env.unwrapped.cfg
    assert (cfg.objective, cfg.substep_bound, cfg.substep_safety, cfg.dtype) == ("cover", "spectral", 0.9, "float32")
    assert cfg.reward_mode == "progress" and env.unwrapped.horizon == 150
    assert env.unwrapped.target is None
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    for key in ("drape_score", "cap_cover", "mean_speed", "coverage", "reward_drape", "reward_tear"):
        assert key in info
    assert "drape_distance" not in info
    assert 0.0 <= info["drape_score"] < 0.01  # the hanging start covers nothing


def test_cover_metrics_match_numpy_reference():
    m, x, v, alive = _states()
    dirs = task.objective_directions(CFG)
    free = np.flatnonzero(m.inv_mass > 0)
    mask = task.handle_springs(m.springs, m.handle)
    prev = np.array([np.nan, 0.1, 0.2, 0.3, 0.4, 0.5])
    got = task.evaluate(x, alive, np.arange(6), np.arange(6), CFG, None, m.springs, m.rest_length, mask, dirs,
                        prev, v=v, free=free)
    ref = naive.task_evaluate_cover(x, v, alive, np.arange(6), np.arange(6), CFG, m.springs, m.rest_length,
                                    mask, dirs, free, prev)
    for k, r in ref.items():
        np.testing.assert_allclose(got[k], r, rtol=1e-12, atol=1e-12, err_msg=k)
    assert got["cap_cover"][0] < 1e-3 < got["cap_cover"][-1]  # far away vs on the sphere
    # the batched (threaded) path gives the same bits as the serial one
    big = lambda a: np.concatenate([a] * 2)  # noqa: E731  (12 cloths >= PARALLEL_METRICS)
    par = task.evaluate(big(x), big(alive), 0, 0, CFG, None, m.springs, m.rest_length, mask, dirs,
                        v=big(v), free=free)
    ser = task.evaluate(x, alive, 0, 0, CFG, None, m.springs, m.rest_length, mask, dirs, v=v, free=free)
    for k in ("cap_cover", "mean_speed", "drape_score", "coverage"):
        np.testing.assert_array_equal(par[k][:6], ser[k], err_msg=k)


def test_cap_cover_rewards_lying_on_the_sphere_over_a_tent():
    """A sheet of particles on the cap scores 1; the same sheet 3 cm off it like a tent, e^-2.5."""
    c, r = np.asarray(CFG.sphere_center), CFG.sphere_radius
    dirs = objectives.cap_directions(400, CFG.cover_cap_deg)
    margin = 0.75 * CFG.size / (CFG.cols - 1)
    on = c + r * dirs
    tent = c + (r + 0.03) * dirs
    args = (c, r, margin, CFG.cover_height, CFG.cover_scale, task.objective_directions(CFG))
    lo, hi = naive.task_cap_cover(on, *args), naive.task_cap_cover(tent, *args)
    assert lo == pytest.approx(1.0) and hi == pytest.approx(np.exp(-2.5), rel=1e-6)  # 2.5 cm above the 5 mm


def test_progress_reward_telescopes_to_final_minus_start_score():
    env = gym.make("ClothDrag-v2")
    _, info0 = env.reset(seed=3)
    u = env.unwrapped
    wps = task.scripted_waypoints(u.scene_config)
    idx = np.zeros((), np.int64)
    total = 0.0
    for _ in range(150):
        a, idx = task.scripted_action(u.state.x[u.model.handle], idx, wps, u.cfg.scripted_speed, u.cfg)
        _, r, term, trunc, info = env.step(a)
        total += info["reward_drape"]
        assert r == info["reward_drape"] + info["reward_tear"]
        if term or trunc:
            break
    assert term  # horizon 150 is a termination (the TimeLimit truncates at the same step)
    assert total == pytest.approx(info["drape_score"] - info0["drape_score"], abs=1e-9)
    assert info["drape_score"] > 0.3 and info["torn_total"] == 0  # the plan drapes the cloth


def test_v2_variations_need_no_rollout(monkeypatch, tmp_path):
    """The cover objective's scenes are only settled: the scripted plan never runs."""
    monkeypatch.setenv("CLOTH_ENV_CACHE", str(tmp_path))

    def boom(*a, **k):
        raise AssertionError("a rollout of the plan ran while making v2's variations")

    monkeypatch.setattr(task, "scripted_action", boom)
    var = variations.load_variations(CFG, "test", 6, cache=False)
    assert len(var) == 6 and "target" not in var.arrays
    assert np.isfinite(var.settled_x).all() and (var.settled_alive == 1).all()
    assert float(var.acceptance) == 1.0


def test_v2_native_vector_env_equals_sync(tmp_path, monkeypatch):
    monkeypatch.setenv("CLOTH_ENV_CACHE", str(tmp_path))
    kw = dict(variations="train", num_variations=8)
    native = gym.make_vec("ClothDrag-v2", num_envs=3, vectorization_mode="vector_entry_point", **kw)
    sync = gym.vector.SyncVectorEnv([lambda: gym.make("ClothDrag-v2", **kw) for _ in range(3)])
    o1, _ = native.reset(seed=11)
    o2, _ = sync.reset(seed=11)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    for _ in range(12):
        a = rng.uniform(-1, 1, (3, 3)).astype(np.float32)
        r1 = native.step(a)
        r2 = sync.step(a)
        for k in (0, 1, 2, 3):
            np.testing.assert_array_equal(r1[k], r2[k])
        np.testing.assert_array_equal(r1[4]["drape_score"], r2[4]["drape_score"])


def test_v2_observation_layout_is_the_ids_with_or_without_variations(tmp_path, monkeypatch):
    """v2 observes the sphere in every scene (773 numbers: positions, sphere, time), so a
    normaliser (SB3's VecNormalize) saved on the training scenes loads and runs on a custom scene;
    v0 and v1 still observe it only with variations."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    monkeypatch.setenv("CLOTH_ENV_CACHE", str(tmp_path))
    train = VecNormalize(DummyVecEnv([lambda: gym.make("ClothDrag-v2", variations="train", num_variations=4)]))
    train.reset()
    for _ in range(3):
        train.step(np.zeros((1, 3), np.float32))
    train.save(tmp_path / "vecnormalize.pkl")
    center = (0.14, 0.23, 0.11)
    custom = VecNormalize.load(tmp_path / "vecnormalize.pkl",
                               DummyVecEnv([lambda: gym.make("ClothDrag-v2", sphere_center=center)]))
    custom.training = False
    obs = custom.reset()
    assert obs.shape == (1, 773) and custom.observation_space.shape == train.observation_space.shape
    n3 = 3 * 16 * 16
    np.testing.assert_allclose(custom.get_original_obs()[0, n3:n3 + 4], [*center, 0.12], atol=1e-6)
    obs, reward, done, _ = custom.step(np.zeros((1, 3), np.float32))
    assert np.isfinite(obs).all() and np.isfinite(reward).all()
    # an explicit observe_sphere=False still drops it; v0 and v1 keep their layouts
    assert gym.make("ClothDrag-v2", observe_sphere=False).observation_space.shape == (769,)
    assert gym.make("ClothDrag-v1").observation_space.shape == (769,)
    assert gym.make("ClothDrag-v0").observation_space.shape == (768,)


@pytest.mark.parametrize("kwargs, name", [
    (dict(objective="distance"), "objective"),
    (dict(cover_scale=0.0), "cover_scale"),
    (dict(rest_speed=-1.0), "rest_speed"),
    (dict(success_score=1.5), "success_score"),
    (dict(cover_cap_deg=120.0), "cover_cap_deg"),
    (dict(reward_mode="log_progress"), "reward_mode"),
])
def test_v2_bad_task_options_name_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make("ClothDrag-v2", **kwargs)


@pytest.mark.parametrize("kwargs, name", [
    (dict(observe_target=True), "observe_target"),
    (dict(target=np.zeros((256, 3))), "target"),
])
def test_v2_has_no_target_drape(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make("ClothDrag-v2", **kwargs)
