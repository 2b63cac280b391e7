"""The SB3 trainer's command line (agents/train_ppo.py): train → save → resume / fine-tune, the ppo*.yml
files' entries and recipes (each resolves; shared blocks written once), a recipe run's records. How
an experiment resolves and builds its settings is tests/agents/test_experiment.py's."""

from __future__ import annotations

import glob
import json
from pathlib import Path

import numpy as np
import pytest

from stable_baselines3 import PPO

from agents import common, train_ppo
from tests.agents.runs import TINY
from tests.agents.test_experiment import RESDZ


def test_train_writes_a_complete_run(cloth_run):
    names = {p.name for p in cloth_run.iterdir()}
    assert {"model.zip", "vecnormalize.pkl", "best_model.zip", "evaluations.npz", "args.json", "config.yml",
            "train_stats.json", "checkpoints", "tb", "monitor"} <= names
    args = common.read_run_args(cloth_run)
    assert args["env"] == "ClothDrag-v0" and args["env_kwargs"] == TINY and args["n_envs"] == 2
    stats = json.loads((cloth_run / "train_stats.json").read_text())
    assert stats["timesteps"] == 256 and stats["env_steps_per_s"] > 0
    with np.load(cloth_run / "evaluations.npz") as d:
        assert d["timesteps"].tolist() == [128, 256]
        assert d["drape_score"].shape == (2, 2) and np.isfinite(d["drape_score"]).all()
    assert len(list((cloth_run / "checkpoints").glob("rl_model_vecnormalize_*_steps.pkl"))) == 2


def test_resume_continues_the_run_and_its_curve(cloth_run, tmp_path):
    import shutil

    run = tmp_path / "tiny"
    shutil.copytree(cloth_run, run)
    (run / "model.zip").unlink()  # interrupted run: resume must pick the latest checkpoint
    assert common.model_and_stats(run)[0].name == "rl_model_256_steps.zip"
    with pytest.raises(ValueError, match="--eval-episodes must stay 2"):
        train_ppo.train(["--resume", str(run), "--eval-episodes", "1"])
    train_ppo.train(["--resume", str(run), "--total-timesteps", "384", "--eval-freq", "128",
                     "--save-freq", "0", "--no-progress-bar"])
    stats = json.loads((run / "train_stats.json").read_text())
    assert stats["timesteps"] == 384 and len(stats["sessions"]) == 2
    with np.load(run / "evaluations.npz") as d:
        assert d["timesteps"].tolist() == [128, 256, 384]
    assert common.read_run_args(run)["resumed_from"].endswith("rl_model_256_steps.zip")
    assert common.read_run_args(run)["vec"] == "subproc"  # --vec auto keeps the run's backend


def test_init_from_fine_tunes_with_another_reward(cloth_run, tmp_path):
    """A new run that starts from the tiny run's weights and observation statistics."""
    import pickle

    from stable_baselines3 import PPO

    new_env = {**TINY, "reward_mode": "log_progress"}
    argv = ["--init-from", str(cloth_run), "--env", "ClothDrag-v0", "--env-kwargs", json.dumps(new_env), "--n-envs", "1",
            "--vec", "dummy", "--total-timesteps", "64", "--params", "n_steps=64", "batch_size=64",
            "n_epochs=1", "learning_rate=0.0", "gamma=0.999", "--eval-freq", "0", "--save-freq", "0",
            "--log-dir", str(tmp_path), "--no-progress-bar"]
    run = train_ppo.train([*argv, "--run-name", "fine"])
    old, new = PPO.load(cloth_run / "model.zip"), PPO.load(run / "model.zip")
    for a, b in zip(old.policy.state_dict().values(), new.policy.state_dict().values()):
        assert np.array_equal(a.numpy(), b.numpy())  # learning rate 0: the weights it started from
    with open(cloth_run / "vecnormalize.pkl", "rb") as f:
        old_norm = pickle.load(f)
    with open(run / "vecnormalize.pkl", "rb") as f:
        new_norm = pickle.load(f)
    assert new_norm.obs_rms.count == pytest.approx(old_norm.obs_rms.count + 65, abs=1e-3)  # carried over, + reset and 64 steps
    assert new_norm.ret_rms.count == pytest.approx(64, abs=1e-3)  # a new reward: fresh return statistics
    args = common.read_run_args(run)
    assert args["env_kwargs"] == new_env and args["initialised_from"].endswith("model.zip")
    with pytest.raises(ValueError, match="observation/action spaces"):
        train_ppo.train([*argv, "--run-name", "bad", "--env-kwargs", json.dumps({**TINY, "horizon": 10, "observe_time": True})])
    with pytest.raises(ValueError, match="exclude each other"):
        train_ppo.train(["--resume", str(cloth_run), "--init-from", str(cloth_run)])


def test_entries_share_blocks_and_every_recipe_resolves(tmp_path):
    """The ppo*.yml files: entries keyed by an env id hold hyperparameters only (the zoo reads them),
    v1's entry is v0's block (a YAML merge, not a copy), and every named recipe names a registered env
    and resolves to an experiment (flags, env id, entry) without building anything."""
    import gymnasium as gym
    import yaml

    recipes = []
    for path in common.hyperparams_files():
        text = path.read_text()
        assert "<<: *" in text, path  # the entries share their blocks
        for name, entry in yaml.safe_load(text).items():
            run, _ = common.split_recipe(entry, name)
            if name in gym.registry:
                assert not run, f"{path}:{name}: run keys {sorted(run)} in a zoo entry"
                continue
            assert run.get("env") in gym.registry, f"{path}:{name}: a recipe names its registered env id"
            argv = ["--recipe", name, "--log-dir", str(tmp_path)]
            if run.get("teacher") and not glob.glob(run["teacher"]):
                # the planner's episodes are made, not shipped: a missing teacher names the command
                with pytest.raises(ValueError, match="agents.planner --variations train"):
                    train_ppo.make_experiment(argv)
                argv += ["--teacher", str(_planner_file(tmp_path / "teacher"))]
            exp = train_ppo.make_experiment(argv)
            assert exp.conf == path and exp.env_id == run["env"] and exp.recipe["name"] == name
            assert exp.env_kwargs == run.get("env_kwargs", {})
            recipes.append(name)
    assert RESDZ in recipes and "ClothDrag-v1-depth" in recipes
    assert common.load_hyperparams("ClothDrag-v1") == common.load_hyperparams("ClothDrag-v0")
    assert "ClothDrag-v1:\n  <<: *" in common.DEFAULT_HYPERPARAMS.read_text()
    assert [p.name for p in tmp_path.iterdir()] in ([], ["teacher"])


def test_recipes_write_shared_values_once():
    """No repeats in the ppo*.yml files: a policy_kwargs string is written once per file (later entries
    refer to its anchor), the fast physics trio once (&fast_physics), and no entry restates a keyword
    its env id already registers with the same value (the physics keys come from the version)."""
    import re

    import gymnasium as gym
    import yaml

    for path in common.hyperparams_files():
        text = path.read_text()
        written = re.findall(r"policy_kwargs: (?:&\w+ )?(\".*\")", text)
        assert len(written) == len(set(written)), f"{path}: a policy_kwargs string written twice"
        for name, entry in yaml.safe_load(text).items():
            run, _ = common.split_recipe(entry, name)
            env_id = run.get("env", name)
            registered = gym.spec(env_id).kwargs if env_id in gym.registry else {}
            restated = {k for k, v in run.get("env_kwargs", {}).items() if k in registered and registered[k] == v}
            assert not restated, f"{path}:{name}: restates {env_id}'s registered {sorted(restated)}"
    text = common.DEFAULT_HYPERPARAMS.read_text()
    assert text.count("substep_bound: spectral") == 1 and text.count("<<: *fast_physics") == 1 and "*residual_policy" in text
    entries = yaml.safe_load(text)
    fast = {"substep_bound": "spectral", "substep_safety": 0.9, "dtype": "float32"}
    for name in ("ClothDrag-v0-log-progress-fast", RESDZ):  # ids without v2's default physics, merged in
        assert entries[name]["env_kwargs"].items() >= fast.items()
    assert fast.items() <= gym.spec("ClothDrag-v2").kwargs.items()  # which v2's id sets itself


def _planner_file(folder: Path) -> Path:
    """A well-formed one-episode ``agents.planner --out`` file (not replayed: the recipe test builds nothing)."""
    folder.mkdir(exist_ok=True)
    path = folder / "train_000.npz"
    np.savez(path, actions=np.zeros((1, 150, 3)), drape_score=np.array([0.5]), torn=np.array([False]),
             seeds=np.array([5000]), variations=np.array([0]), config=np.array([24, 5, 4, 150]))
    return path


def _tiny_recipe(path: Path) -> Path:
    """ppo.yml plus a recipe over its Pendulum entry: own env keywords, evaluation env and flag defaults."""
    text = common.DEFAULT_HYPERPARAMS.read_text()
    assert text.count("Pendulum-v1:\n") == 1
    path.write_text(text.replace("Pendulum-v1:\n", "Pendulum-v1: &pendulum\n") + """
Pendulum-tiny:
  <<: *pendulum
  env: Pendulum-v1
  env_kwargs: {g: 9.0}
  eval_env_kwargs: {g: 11.0}
  eval_train: true
  n_envs: 2
  n_steps: 64
  batch_size: 64
  n_epochs: 1
  n_timesteps: 128
  eval_freq: 64
  eval_episodes: 1
  save_freq: 0
  vec: dummy
""")
    return path


def test_recipe_run_records_its_settings_and_resumes_with_them(tmp_path):
    """A recipe's env keywords, evaluation env and flag defaults reach the run; args.json records them
    (the flags as agents.evaluate reads them), and --resume evaluates on the same envs again."""
    conf = _tiny_recipe(tmp_path / "tiny.yml")
    run = train_ppo.train(["--recipe", "Pendulum-tiny", "--conf", str(conf), "--log-dir", str(tmp_path),
                           "--no-progress-bar"])
    assert run.name.startswith("Pendulum-tiny_s0_")
    args = common.read_run_args(run)
    assert args["env"] == "Pendulum-v1" and args["env_kwargs"] == {"g": 9.0} and args["vec"] == "dummy"
    assert args["eval_env_kwargs"] == {"g": 11.0} and args["flags"]["eval_env_kwargs"] == ['{"g": 11.0}']
    assert args["recipe"]["name"] == "Pendulum-tiny" and args["recipe"]["settings"]["eval_train"] is True
    assert "env" not in args["hyperparams"] and args["hyperparams"]["n_steps"] == 64  # the zoo entry
    assert yaml_entry(run) == args["hyperparams"]
    for log in (run, run / "train_eval"):
        with np.load(log / "evaluations.npz") as d:
            assert d["timesteps"].tolist() == [64, 128]
    train_ppo.train(["--resume", str(run), "--total-timesteps", "256", "--no-progress-bar"])
    args = common.read_run_args(run)
    assert args["eval_env_kwargs"] == {"g": 11.0} and args["flags"]["eval_train"] is True
    for log in (run, run / "train_eval"):
        with np.load(log / "evaluations.npz") as d:
            assert d["timesteps"].tolist() == [64, 128, 192, 256]


def yaml_entry(run: Path) -> dict:
    import yaml

    (entry,) = yaml.safe_load((run / common.CONFIG_FILE).read_text()).values()
    return entry
