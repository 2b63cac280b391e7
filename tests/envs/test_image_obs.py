"""Image observations (``obs_mode``): spaces, checkers, determinism, native vector env == single env.

The camera itself (analytic depth, occlusion, faces, batch == single) is tested in
``tests/envs/test_camera.py``; this file tests its use as an observation.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import cloth_env  # noqa: F401

SMALL = dict(rows=6, cols=6, max_force=4.5)


@pytest.fixture(autouse=True)
def _cache(variations_cache, monkeypatch):
    monkeypatch.setenv("CLOTH_ENV_CACHE", str(variations_cache))


@pytest.mark.parametrize("mode,state,shape", [
    ("depth", None, (64, 64, 1)), ("rgb", None, (64, 64, 3)), ("rgbd", None, (64, 64, 4)),
    ("depth", "extras", None), ("rgb", "positions", None)])
def test_image_spaces_and_checkers_without_warnings(mode, state, shape):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*out of date", category=DeprecationWarning)
        envs = [gym.make("ClothDrag-v1", obs_mode=mode, image_state=state) for _ in range(2)]
    space = envs[0].observation_space
    if shape is not None:
        assert space == gym.spaces.Box(0, 255, shape, np.uint8)
    else:
        assert isinstance(space, gym.spaces.Dict) and set(space) == {"image", "state"}
        n = 1 if state == "extras" else 16 * 16 * 3 + 1  # v1 observes the time t/150
        assert space["state"].shape == (n,)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(envs[0].unwrapped, skip_render_check=True)
        sb3_check(envs[1], warn=True)


def test_images_are_deterministic_and_show_the_cloth_and_sphere():
    def roll(seed):
        env = gym.make("ClothDrag-v1", obs_mode="rgbd")
        obs, _ = env.reset(seed=seed)
        out = [obs]
        rng = np.random.default_rng(0)
        for _ in range(10):
            out.append(env.step(rng.uniform(-1, 1, 3).astype(np.float32))[0])
        return np.stack(out)

    a, b, c = roll(3), roll(3), roll(4)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()
    depth = a[0, ..., 3]
    assert 0 < (depth < 255).mean() < 1  # something in view, background too
    # The cloth's front (blue) is in view in the hanging start.
    rgb = a[0, ..., :3].astype(int)
    assert ((rgb[..., 2] - rgb[..., 0]) > 40).any()


@pytest.mark.parametrize("kw", [dict(obs_mode="depth", variations="test", num_variations=4),
                                dict(obs_mode="rgbd", image_state="extras", observe_sphere=True, **SMALL)],
                         ids=["depth-variations", "rgbd-dict-small"])
def test_native_vector_env_images_equal_sync_vector_env(kw):
    n, steps = 3, 5
    env_id = "ClothDrag-v0" if "rows" in kw else "ClothDrag-v1"
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*out of date", category=DeprecationWarning)
        native = gym.make_vec(env_id, n, vectorization_mode="vector_entry_point", max_episode_steps=steps, **kw)
        sync = gym.make_vec(env_id, n, vectorization_mode="sync", max_episode_steps=steps, **kw)
    o1, _ = native.reset(seed=5)
    o2, _ = sync.reset(seed=5)

    def same(p, q):
        return all(np.array_equal(p[k], q[k]) for k in p) if isinstance(p, dict) else np.array_equal(p, q)

    assert same(o1, o2)
    rng = np.random.default_rng(2)
    for t in range(2 * steps + 2):  # crosses autoresets
        a = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        r1, r2 = native.step(a), sync.step(a)
        assert same(r1[0], r2[0]), f"observation differs at step {t}"
        np.testing.assert_array_equal(r1[1], r2[1])


def test_state_round_trip_and_positions_default_unchanged():
    env = gym.make("ClothDrag-v1", obs_mode="depth").unwrapped
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    s = env.get_state()
    o1 = env.step(np.ones(3, np.float32) * 0.3)[0]
    env.set_state(s)
    o2 = env.step(np.ones(3, np.float32) * 0.3)[0]
    assert np.array_equal(o1, o2)
    with pytest.raises(ValueError, match="obs_mode"):
        gym.make("ClothDrag-v1", obs_mode="pixels")
    with pytest.raises(ValueError, match="image_state"):
        gym.make("ClothDrag-v1", image_state="extras")  # positions mode has no image
    with pytest.raises(ValueError, match="image_size"):
        gym.make("ClothDrag-v1", obs_mode="depth", image_size=(4, 4))
    pos = gym.make("ClothDrag-v1")
    assert pos.observation_space.shape == (16 * 16 * 3 + 1,) and pos.observation_space.dtype == np.float32


def test_sb3_cnn_policy_trains_on_depth_through_vec_transpose_image():
    """A CnnPolicy trains on the depth images as the env renders them: the first observations PPO
    stores are the env's seed-0 reset (the adapter honours ``seed()``), channel-first."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from cloth_env._versions import V1_KWARGS
    from cloth_env.envs.sb3_vec import ClothDragSB3VecEnv

    class FirstObservation(BaseCallback):
        seen = None

        def _on_step(self) -> bool:  # the observation the policy just acted on
            if self.seen is None:
                self.seen = self.locals["obs_tensor"].cpu().numpy()
            return True

    venv = ClothDragSB3VecEnv(2, obs_mode="depth", **V1_KWARGS)
    model = PPO("CnnPolicy", venv, n_steps=8, batch_size=16, n_epochs=1, seed=0, device="cpu")
    first_seen = FirstObservation()
    model.learn(16, callback=first_seen)  # one rollout of 8 steps x 2 envs and one update
    ref = ClothDragSB3VecEnv(2, obs_mode="depth", **V1_KWARGS)
    ref.seed(0)
    first = ref.reset()
    assert first.shape == (2, 64, 64, 1) and first.dtype == np.uint8 and first.any()
    np.testing.assert_array_equal(first_seen.seen, first.transpose(0, 3, 1, 2))
