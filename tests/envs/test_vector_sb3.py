"""SB3 adapter of the native vector env: same as DummyVecEnv over the single env; PPO runs through it."""

from __future__ import annotations

import json
import os
import warnings

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import cloth_env  # noqa: F401
from cloth_env.envs.sb3_vec import ClothDragSB3VecEnv

KW = dict(rows=6, cols=6, wind=(0.0, 0.3, 0.0), gust_std=0.2, destroy_fraction=0.02)
# KW is deliberately tear-prone (so terminations happen); its scripted target tears too.
pytestmark = pytest.mark.filterwarnings("ignore:ClothDrag.*tore in the scripted reference")
TOL = 1e-5  # absolute (measured: bit-identical)


def assert_same(a, b, what):
    if isinstance(b, np.ndarray):
        np.testing.assert_allclose(a, b, rtol=0, atol=TOL, err_msg=what)
    elif isinstance(b, float):
        assert abs(a - b) <= TOL, (what, a, b)
    else:
        assert a == b and type(a) is type(b), (what, a, b)


def assert_same_info_lists(xs, ys, what):
    assert len(xs) == len(ys)
    for i, (x, y) in enumerate(zip(xs, ys)):
        assert set(x) == set(y), (what, i, set(x) ^ set(y))
        for k in y:
            assert_same(x[k], y[k], f"{what}[{i}][{k}]")


def test_same_as_dummy_vec_env_over_the_single_env():
    n, steps = 3, 6
    native = ClothDragSB3VecEnv(n, max_episode_steps=steps, **KW)
    dummy = DummyVecEnv([lambda: gym.make("ClothDrag-v0", max_episode_steps=steps, **KW) for _ in range(n)])
    for env in (native, dummy):
        env.seed(21)
    assert_same(native.reset(), dummy.reset(), "reset obs")
    assert_same_info_lists(native.reset_infos, dummy.reset_infos, "reset_infos")
    rng = np.random.default_rng(2)
    dones_seen = np.zeros(n, int)
    terminal_seen = False
    for t in range(20):
        a = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        a[0] = (1.0, 0.0, 0.3)  # tears: destroyed before the time limit
        o1, r1, d1, i1 = native.step(a)
        o2, r2, d2, i2 = dummy.step(a)
        assert r1.dtype == r2.dtype == np.float32 and d1.dtype == d2.dtype
        assert_same(o1, o2, f"obs {t}")
        assert_same(r1, r2, f"rewards {t}")
        np.testing.assert_array_equal(d1, d2)
        assert_same_info_lists(i1, i2, f"infos {t}")
        assert_same_info_lists(native.reset_infos, dummy.reset_infos, f"reset_infos {t}")
        dones_seen += d1
        terminal_seen |= any(d and not i["TimeLimit.truncated"] for d, i in zip(d1, i1))
    assert dones_seen.min() >= 2 and terminal_seen
    assert native.env_is_wrapped(gym.Wrapper) == [False] * n
    assert native.get_attr("num_envs") == [n] * n
    assert [g is h for g, h in zip(native.get_attr("np_random"), native.venv.np_random)] == [True] * n
    native.set_attr("max_episode_steps", 9)
    assert native.venv.max_episode_steps == 9
    with pytest.raises(ValueError, match="indices"):
        native.set_attr("max_episode_steps", 9, indices=[0])
    native.close()
    dummy.close()


def test_rgb_array_images_and_vec_monitor():
    from stable_baselines3.common.vec_env import VecMonitor

    venv = VecMonitor(ClothDragSB3VecEnv(2, render_mode="rgb_array", render_size=(32, 24), rows=6, cols=6,
                                         max_episode_steps=3))
    venv.reset()
    assert venv.render().shape[2] == 3
    assert [im.shape for im in venv.get_images()] == [(24, 32, 3)] * 2
    for _ in range(3):
        _, _, dones, infos = venv.step(np.zeros((2, 3), dtype=np.float32))
    assert dones.all() and all(i["episode"]["l"] == 3 for i in infos)


def test_ppo_trains_through_train_ppo_vec_native(tmp_path):
    import numba

    from agents import train_ppo

    argv = ["--env", "ClothDrag-v0", "--env-kwargs", json.dumps({"rows": 6, "cols": 6}),
            "--vec", "native", "--n-envs", "4", "--total-timesteps", "128",
            "--params", "n_steps=32", "batch_size=64", "n_epochs=1", "--eval-freq", "64", "--eval-episodes", "1",
            "--save-freq", "0", "--log-dir", str(tmp_path), "--run-name", "native", "--no-progress-bar"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = train_ppo.train(argv)
    # The native env spreads its cloths over Numba's threads: a 1-thread pool on a multi-core
    # machine (agents/__init__'s default) is worth a warning.
    thread_warnings = [w for w in caught if "NUMBA_NUM_THREADS" in str(w.message)]
    assert len(thread_warnings) == (1 if numba.get_num_threads() < (os.cpu_count() or 1) else 0)
    stats = json.loads((run / "train_stats.json").read_text())
    assert stats["timesteps"] == 128 and stats["vec"] == "native"
    assert (run / "model.zip").is_file()
    assert list((run / "monitor").glob("*.monitor.csv"))
    assert len(np.load(run / "evaluations.npz")["timesteps"]) == 2  # VecNormalize synced to the eval env


def test_ppo_through_native_equals_ppo_through_dummy_vec_env():
    """Same seed, same transitions → the same learned parameters (so also the same as SubprocVecEnv,
    which returns what DummyVecEnv returns)."""
    import torch
    from stable_baselines3 import PPO

    kw = dict(rows=6, cols=6, max_episode_steps=20)
    params = []
    for make in (lambda: ClothDragSB3VecEnv(2, **kw),
                 lambda: DummyVecEnv([lambda: gym.make("ClothDrag-v0", **kw) for _ in range(2)])):
        torch.set_num_threads(1)
        model = PPO("MlpPolicy", make(), n_steps=32, batch_size=32, n_epochs=2, seed=3, device="cpu",
                    policy_kwargs=dict(net_arch=[16]))
        model.learn(128)
        params.append(torch.cat([p.detach().flatten() for p in model.policy.parameters()]))
    assert torch.equal(params[0], params[1])
