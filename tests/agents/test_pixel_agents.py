"""Pixel PPO (agents/hyperparams/ppo_pixels.yml): frame_stack, image normalisation, train → evaluate → enjoy."""

from __future__ import annotations

import json
import pickle

import gymnasium as gym
import numpy as np
import pytest
import yaml

from agents import common, enjoy, evaluate, train_ppo

PIXELS = common.AGENTS_DIR / "hyperparams" / "ppo_pixels.yml"
# Small cloth and a short horizon: cheap steps and evaluations; the images stay 64 x 64 x 1.
ENV = {"obs_mode": "depth", "image_size": [64, 64], "rows": 6, "cols": 6, "horizon": 20}


@pytest.fixture(autouse=True)
def _cache(variations_cache, monkeypatch):
    monkeypatch.setenv("CLOTH_ENV_CACHE", str(variations_cache))


def _write_entry(path, **entry):
    path.write_text(yaml.safe_dump({"Pendulum-v1": {"policy": "MlpPolicy", **entry}}))
    return path


def test_frame_stack_key_is_read_and_checked(tmp_path):
    entry = common.load_hyperparams("Pendulum-v1", _write_entry(tmp_path / "ok.yml", frame_stack=3))
    script, ppo = common.split_hyperparams(entry)
    assert script["frame_stack"] == 3 and "frame_stack" not in ppo
    assert common.split_hyperparams({})[0]["frame_stack"] is None
    for bad in (0, -2, 2.5, "2", True):
        entry = common.load_hyperparams("Pendulum-v1", _write_entry(tmp_path / "bad.yml", frame_stack=bad))
        with pytest.raises(ValueError, match="frame_stack must be an integer >= 1"):
            common.split_hyperparams(entry)
    with pytest.raises(ValueError, match="frame_stack"):  # the same from the command line
        train_ppo.train(["--env", "Pendulum-v1", "--params", "frame_stack=0", "--log-dir", str(tmp_path)])
    from agents import sweep

    sweep.check_hyperparams({"frame_stack": ["1", "2"]}, {}, n_envs_flag=False)  # a sweepable key
    with pytest.raises(ValueError, match="frame_stack"):
        sweep.check_hyperparams({"frame_stack": ["0"]}, {}, n_envs_flag=False)
    with pytest.raises(ValueError, match="not supported"):  # the other zoo keys are still refused
        common.load_hyperparams("Pendulum-v1", _write_entry(tmp_path / "w.yml", env_wrapper="x.Y"))


def test_images_are_not_obs_normalised(tmp_path):
    from gymnasium import spaces

    with pytest.raises(ValueError, match="normalize: norm_obs=True would normalise the image observation"):
        train_ppo.train(["--env", "ClothDrag-v1", "--conf", str(PIXELS), "--env-kwargs", json.dumps(ENV),
                         "--n-envs", "1", "--params", "normalize=true", "--log-dir", str(tmp_path)])

    image = spaces.Box(0, 255, (64, 64, 1), np.uint8)
    for norm in ({}, {"norm_obs": True, "norm_reward": True}):
        with pytest.raises(ValueError, match="norm_obs=True would normalise the image observation"):
            common.check_normalize(image, norm)
    common.check_normalize(image, {"norm_obs": False, "norm_reward": True})
    common.check_normalize(image, None)
    common.check_normalize(spaces.Box(-1, 1, (7,), np.float32), {})  # positions: normalised as before
    both = spaces.Dict({"image": image, "state": spaces.Box(-1, 1, (1,), np.float32)})
    common.check_normalize(both, {"norm_obs_keys": ["state"]})
    with pytest.raises(ValueError, match=r"keys \['image'\]"):
        common.check_normalize(both, {})


def test_frame_stacker_equals_vec_frame_stack():
    """evaluate/enjoy stack frames of one gym env as VecFrameStack does, across an episode end."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack

    kwargs = {**ENV, "horizon": 4}
    venv = VecFrameStack(DummyVecEnv([lambda: gym.make("ClothDrag-v1", **kwargs)]), 2)
    venv.seed(7)
    env = gym.make("ClothDrag-v1", **kwargs)
    stacker = common.FrameStacker(2, env.observation_space)
    rng = np.random.default_rng(0)
    vobs = venv.reset()
    obs, _ = env.reset(seed=7)
    sobs = stacker.reset(obs)
    assert vobs.shape == (1, 64, 64, 2) and sobs.shape == (64, 64, 2)
    assert not sobs[..., 0].any() and sobs[..., 1].any()  # zeros, then the first frame
    for t in range(9):  # two episode ends (horizon 4)
        np.testing.assert_array_equal(vobs[0], sobs, err_msg=f"step {t}")
        a = rng.uniform(-1, 1, 3).astype(np.float32)
        vobs, _, dones, _ = venv.step(a[None])
        obs, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            assert dones[0]
            obs, _ = env.reset()  # DummyVecEnv resets without a seed as well
            stacker.new_episode()
        sobs = stacker(obs)
    venv.close()


@pytest.fixture(scope="module")
def pixel_run(tmp_path_factory):
    """The pixel recipe (CnnPolicy, reward-only VecNormalize, 2 stacked depth frames), tiny budget."""
    log = tmp_path_factory.mktemp("pxruns")
    return train_ppo.train(["--env", "ClothDrag-v1", "--conf", str(PIXELS), "--env-kwargs", json.dumps(ENV),
                            "--n-envs", "2", "--total-timesteps", "256",
                            "--params", "n_steps=64", "batch_size=64", "n_epochs=1",
                            "--eval-freq", "128", "--eval-episodes", "2", "--save-freq", "128",
                            "--log-dir", str(log), "--run-name", "px", "--no-progress-bar"])


def test_pixel_run_saves_model_stats_and_its_frame_stack(pixel_run):
    from stable_baselines3 import PPO

    names = {p.name for p in pixel_run.iterdir()}
    assert {"model.zip", "vecnormalize.pkl", "best_model.zip", "evaluations.npz", "args.json",
            "config.yml", "train_stats.json"} <= names
    args = common.read_run_args(pixel_run)
    assert args["vec"] == "native" and args["frame_stack"] == 2 and args["hyperparams"]["frame_stack"] == 2
    assert yaml.safe_load((pixel_run / "config.yml").read_text())["ClothDrag-v1"]["frame_stack"] == 2
    model = PPO.load(pixel_run / "model.zip", device="cpu")
    assert model.observation_space.shape == (2, 64, 64)  # (64, 64, 1) stacked to (64, 64, 2), transposed
    assert model.observation_space.dtype == np.uint8 and type(model.policy).__name__ == "ActorCriticCnnPolicy"
    with open(pixel_run / "vecnormalize.pkl", "rb") as f:
        norm = pickle.load(f)
    assert not norm.norm_obs and norm.norm_reward and norm.ret_rms.count >= 256
    assert norm.observation_space.shape == (64, 64, 1)  # saved below the frame stack
    assert len(list((pixel_run / "checkpoints").glob("rl_model_vecnormalize_*_steps.pkl"))) == 2
    with np.load(pixel_run / "evaluations.npz") as d:
        assert d["timesteps"].tolist() == [128, 256] and d["drape_score"].shape == (2, 2)


def test_evaluate_rebuilds_the_training_stack(pixel_run):
    """agents.evaluate plays the run with its frame stack; the same episode through SB3's own
    wrapper chain (VecNormalize.load → VecFrameStack → VecTransposeImage) gives the same return."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecNormalize, VecTransposeImage

    results = evaluate.evaluate([str(pixel_run), "--episodes", "2", "--seed", "3", "--baselines", "scripted"])
    ppo = results["policies"]["PPO px"]
    assert ppo["summary"]["episodes"] == 2 and [e["length"] for e in ppo["episodes"]] == [20, 20]
    # The scripted controller reads the positions from the env: the same episodes as on positions.
    on_positions = evaluate.run_episodes(gym.make("ClothDrag-v1", **{**ENV, "obs_mode": "positions"}),
                                         evaluate.baseline_policies(["scripted"])["scripted"], [3, 4])
    assert [e["drape_score"] for e in results["policies"]["scripted"]["episodes"]] == \
        [e["drape_score"] for e in on_positions]

    model = PPO.load(pixel_run / "model.zip", device="cpu")
    venv = VecNormalize.load(str(pixel_run / "vecnormalize.pkl"), DummyVecEnv([lambda: gym.make("ClothDrag-v1", **ENV)]))
    venv.training, venv.norm_reward = False, False
    venv = VecTransposeImage(VecFrameStack(venv, 2))
    for ep in ppo["episodes"]:
        venv.seed(ep["seed"])
        obs, total, done = venv.reset(), 0.0, False
        while not done:
            obs, r, d, _ = venv.step(model.predict(obs, deterministic=True)[0])
            total, done = total + float(r[0]), bool(d[0])
        assert total == pytest.approx(ep["return"], rel=1e-6, abs=1e-9)
    venv.close()

    model_path, stats = common.model_and_stats(pixel_run)
    unstacked = evaluate.ppo_policy(model_path, stats, "ClothDrag-v1", ENV)  # without the run's frame stack
    obs, _ = gym.make("ClothDrag-v1", **ENV).reset(seed=0)
    with pytest.raises(ValueError):
        unstacked(obs)


def test_enjoy_records_the_pixel_policy(pixel_run, tmp_path):
    import imageio.v3 as iio

    gif = tmp_path / "px.gif"
    assert enjoy.main([str(pixel_run), "--out", str(gif), "--every", "5", "--episodes", "2"]) == 0
    frames = iio.imread(gif)
    assert frames.ndim == 4 and frames.shape[0] >= 4 and frames.std() > 0


def test_resume_keeps_the_frame_stack(pixel_run, tmp_path):
    import shutil

    run = tmp_path / "px"
    shutil.copytree(pixel_run, run)
    train_ppo.train(["--resume", str(run), "--total-timesteps", "384", "--eval-freq", "0", "--save-freq", "0",
                     "--no-progress-bar"])
    assert json.loads((run / "train_stats.json").read_text())["timesteps"] == 384
    assert common.read_run_args(run)["frame_stack"] == 2
