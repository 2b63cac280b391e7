"""Evaluation of saved runs (agents/evaluate.py): observation statistics, exact repeats, reused baselines
and rl-baselines3-zoo run folders."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stable_baselines3 import PPO

from agents import common, evaluate
from tests.agents.runs import TINY


def test_evaluate_uses_vecnormalize_and_repeats_exactly(cloth_run, tmp_path):
    model, stats = common.model_and_stats(cloth_run)
    assert stats is not None and stats.name == "vecnormalize.pkl"
    norm = common.load_obs_normalizer(stats, "ClothDrag-v0", TINY)
    assert norm.obs_rms.count > 100 and not norm.training  # trained statistics, frozen
    # They are the training env's at the end of training: the checkpoint of the last step saved the same.
    import pickle

    import gymnasium as gym

    with open(cloth_run / "checkpoints" / "rl_model_vecnormalize_256_steps.pkl", "rb") as f:
        last = pickle.load(f)
    for key in ("mean", "var", "count"):
        assert np.array_equal(getattr(norm.obs_rms, key), getattr(last.obs_rms, key)), key
    policy = evaluate.ppo_policy(model, stats, "ClothDrag-v0", TINY)  # what evaluate plays: obs normalised by them
    obs, _ = gym.make("ClothDrag-v0", **TINY).reset(seed=3)
    want = PPO.load(model, device="cpu").predict(last.normalize_obs(obs), deterministic=True)[0]
    assert np.array_equal(policy(obs), want) and not np.array_equal(
        policy(obs), PPO.load(model, device="cpu").predict(obs, deterministic=True)[0])
    argv = [str(cloth_run), "--episodes", "2", "--seed", "5", "--baselines", "random", "scripted"]
    first = evaluate.evaluate([*argv, "--markdown", str(tmp_path / "t.md"), "--json", str(tmp_path / "r.json")])
    second = evaluate.evaluate(argv)
    assert first["policies"] == second["policies"]
    ppo = first["policies"]["PPO tiny"]["summary"]
    assert ppo["episodes"] == 2 and {"return", "drape_score", "is_success", "torn"} <= set(ppo)
    assert set(first["policies"]) == {"PPO tiny", "random", "scripted"}
    assert "| PPO tiny | 2 |" in (tmp_path / "t.md").read_text()
    reused = evaluate.evaluate([*argv, "--reuse", str(tmp_path / "r.json")])  # baselines from the file
    assert json.loads(json.dumps(reused["policies"])) == json.loads((tmp_path / "r.json").read_text())["policies"]
    with pytest.raises(ValueError, match="other seeds"):
        evaluate.evaluate([*argv, "--seed", "6", "--reuse", str(tmp_path / "r.json")])
    # --env-kwargs with a run replaces its arguments, but not what the policy observes
    other = evaluate.evaluate([str(cloth_run), "--episodes", "1", "--baselines", "--env-kwargs", "substep_safety=0.4"])
    assert other["env_kwargs"] == {**TINY, "substep_safety": 0.4}
    with pytest.raises(ValueError, match="--env-kwargs .*observation"):
        evaluate.evaluate([str(cloth_run), "--episodes", "1", "--baselines", "--env-kwargs", "observe_velocities=true"])


def test_evaluate_reads_an_rl_zoo_run_folder(cloth_run, tmp_path):
    """The layout rl_zoo3.train writes (its yml files are dumped OrderedDicts): the same policy
    evaluates to the same results as the train_ppo run it was copied from."""
    import shutil
    from collections import OrderedDict

    import yaml

    zoo = tmp_path / "ppo" / "ClothDrag-v0_1"
    (zoo / "ClothDrag-v0").mkdir(parents=True)
    shutil.copy(cloth_run / "model.zip", zoo / "ClothDrag-v0.zip")
    shutil.copy(cloth_run / "vecnormalize.pkl", zoo / "ClothDrag-v0" / "vecnormalize.pkl")
    with open(zoo / "ClothDrag-v0" / "args.yml", "w") as f:
        yaml.dump(OrderedDict([("algo", "ppo"), ("env", "ClothDrag-v0"), ("env_kwargs", TINY), ("seed", 0)]), f)
    with open(zoo / "ClothDrag-v0" / "config.yml", "w") as f:
        yaml.dump(OrderedDict([("n_envs", 2), ("normalize", "True")]), f)
    assert "python/object/apply:collections.OrderedDict" in (zoo / "ClothDrag-v0" / "args.yml").read_text()

    assert common.resolve_run(zoo) == zoo and common.resolve_run(zoo / "ClothDrag-v0.zip") == zoo
    args = common.read_run_args(zoo)
    assert args["env"] == "ClothDrag-v0" and args["env_kwargs"] == TINY and args["zoo"]
    model, stats = common.model_and_stats(zoo)
    assert model.name == "ClothDrag-v0.zip" and stats == zoo / "ClothDrag-v0" / "vecnormalize.pkl"
    argv = ["--episodes", "2", "--seed", "5", "--baselines"]
    ours = evaluate.evaluate([str(cloth_run), *argv])["policies"]["PPO tiny"]["episodes"]
    theirs = evaluate.evaluate([str(zoo), *argv])["policies"]["PPO ClothDrag-v0_1"]["episodes"]
    assert theirs == ours
    with pytest.raises(ValueError, match="has no best model"):
        common.model_and_stats(zoo, "best")
