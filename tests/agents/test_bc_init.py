"""agents.bc_init: behaviour cloning of a per-scene constant action into a PPO run directory."""
import json

import numpy as np
import pytest

from agents import bc_init, common

ENV_KW = {"variations": "test", "num_variations": 4, "action_base": "scripted", "residual_after_plan": True}
TEACHER = np.array([[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, -0.5]])
PARAMS = ["policy_kwargs=dict(log_std_init=-2.5, net_arch=dict(pi=[64], vf=[64]))"]


def _argv(teacher, tmp_path, *extra):
    return ["--teacher", str(teacher), "--env-kwargs", json.dumps(ENV_KW), "--params", *PARAMS,
            "--n-envs", "2", "--log-dir", str(tmp_path), "--run-name", "bc", *extra]


@pytest.fixture
def teacher(tmp_path):
    path = tmp_path / "teacher.npz"
    np.savez(path, action=TEACHER)
    return path


def test_discounted_returns_match_a_loop_per_episode():
    rng = np.random.default_rng(0)
    eps = np.array([0, 1, 0, 1, 1, 0, 2])  # interleaved, as the batch env records them
    rew = rng.normal(size=len(eps))
    out = bc_init.discounted_returns(rew, eps, 0.9)
    for e in np.unique(eps):
        r = rew[eps == e]
        want = [sum(0.9 ** k * x for k, x in enumerate(r[t:])) for t in range(len(r))]
        np.testing.assert_allclose(out[eps == e], want)


def test_cloned_policy_plays_the_teachers_action_per_scene(variations_cache, monkeypatch, teacher, tmp_path):
    """The saved run loads like a training run, and its deterministic action in each scene is the
    teacher's, which the untrained policy's (≈ 0) is not; train_ppo --init-from accepts it."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents import train_ppo

    monkeypatch.setenv("CLOTH_ENV_CACHE", str(variations_cache))
    run = bc_init.main(_argv(teacher, tmp_path, "--episodes", "24", "--epochs", "300", "--batch-size", "256",
                             "--lr", "3e-3"))
    for f in (common.MODEL_FILE, common.VECNORM_FILE, common.ARGS_FILE, "bc_stats.json"):
        assert (run / f).is_file()
    stats = json.loads((run / "bc_stats.json").read_text())
    assert stats["action_mse"][-1] < 0.1 * stats["action_mse"][0]
    assert sum(stats["episodes_per_variation"]) == 24 and min(stats["episodes_per_variation"]) > 0
    model_path, stats_path = common.model_and_stats(run)
    model = PPO.load(str(model_path), device="cpu")
    norm = VecNormalize.load(str(stats_path), common.make_vec_env("ClothDrag-v1", 1, ENV_KW, vec="native"))
    env = gym.make("ClothDrag-v1", **ENV_KW)
    got = []
    for i in range(len(TEACHER)):
        obs, _ = env.reset(seed=100 + i, options={"variation": i})  # starts not in the recorded episodes
        got.append(model.predict(norm.normalize_obs(obs[None]), deterministic=True)[0][0])
    got = np.array(got)
    # each scene's action points along its teacher's (the untrained policy's is ≈ 0 everywhere). The
    # starts differ from the recorded ones, so the clone is not exact there: 0.18 off at most here, and
    # 0.3 still separates the right action from the ≈ 0.5 error of a wrong or untrained one.
    assert (np.abs(got).argmax(axis=1) == np.abs(TEACHER).argmax(axis=1)).all()
    assert (np.sign(got[np.arange(4), np.abs(TEACHER).argmax(axis=1)]) == np.sign(TEACHER.sum(axis=1))).all()
    assert np.abs(got - TEACHER).max() < 0.3
    norm.close()
    ppo_run = train_ppo.train(["--env", "ClothDrag-v1", "--env-kwargs", json.dumps(ENV_KW), "--n-envs", "2",
                               "--vec", "native", "--total-timesteps", "64", "--params", "n_steps=32",
                               "batch_size=32", "n_epochs=1", *PARAMS, "--init-from", str(run),
                               "--eval-freq", "0", "--log-dir", str(tmp_path), "--run-name", "ppo",
                               "--no-progress-bar"])
    assert json.loads((ppo_run / common.ARGS_FILE).read_text())["initialised_from"] == str(model_path)


@pytest.mark.parametrize("action, match", [
    (TEACHER[:3], r"shape \(4, 3\)"),
    (TEACHER * 3, r"in \[-1, 1\]"),
    (np.where(TEACHER == 0.5, np.nan, TEACHER), "finite"),
])
def test_bad_teacher_names_the_argument(variations_cache, monkeypatch, tmp_path, action, match):
    monkeypatch.setenv("CLOTH_ENV_CACHE", str(variations_cache))
    path = tmp_path / "bad.npz"
    np.savez(path, action=action)
    with pytest.raises(ValueError, match=r"--teacher .*" + match):
        bc_init.main(_argv(path, tmp_path))
    np.savez(path, offsets=TEACHER)
    with pytest.raises(ValueError, match="--teacher .*no array 'action'"):
        bc_init.main(_argv(path, tmp_path))
    with pytest.raises(ValueError, match="--teacher .*no such file"):
        bc_init.main(_argv(tmp_path / "missing.npz", tmp_path))


@pytest.mark.parametrize("flag, value", [("--episodes", "0"), ("--epochs", "-1"), ("--n-envs", "0"),
                                         ("--batch-size", "0"), ("--lr", "0")])
def test_bad_counts_name_the_argument(teacher, tmp_path, flag, value):
    with pytest.raises(ValueError, match=f"{flag} must be"):
        bc_init.main(_argv(teacher, tmp_path, flag, value))


def test_env_without_variations_is_refused(teacher, tmp_path):
    argv = _argv(teacher, tmp_path)
    argv[argv.index("--env-kwargs") + 1] = json.dumps({"rows": 6, "cols": 6})
    with pytest.raises(ValueError, match="variations"):
        bc_init.main(argv)
