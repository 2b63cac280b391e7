"""One training run (agents/experiment.py): how an :class:`Experiment` resolves its settings from an
entry, a recipe, a resumed run and the flags (checked before anything is built, the parsed flags left
as they are), and what it builds from them (envs, VecNormalize, model, threads, schedules)."""

from __future__ import annotations

import argparse
import json
from typing import Any

import pytest

from stable_baselines3 import PPO

from agents import common, evaluate, train_ppo
from tests.agents.runs import TINY


def settings(exp) -> dict[str, Any]:
    """Everything that decides what an experiment trains and how it is evaluated, without the run's
    name, paths and versions: two experiments with equal settings train the same network."""
    a = exp.args
    return {"env": exp.env_id, "env_kwargs": exp.env_kwargs, "eval_env_kwargs": exp.eval_env_kwargs,
            "hyperparams": exp.hyperparams, "n_envs": exp.n_envs, "total_timesteps": exp.total,
            "frame_stack": exp.script["frame_stack"], "seed": a.seed, "vec": a.vec,
            "eval_train": a.eval_train, "eval_freq": exp.eval_freq, "eval_episodes": a.eval_episodes,
            "save_freq": exp.save_freq, "time_limit": a.time_limit, "schedule_progress": a.schedule_progress,
            "torch_threads": a.torch_threads, "update_threads": a.update_threads, "device": a.device,
            "resume": None if exp.resume_model is None else str(exp.resume_model),
            "init_from": None if exp.init_model is None else str(exp.init_model)}


@pytest.mark.parametrize("env_id", ["ClothDrag-v0", "cloth_env:ClothDrag-v0", "Pendulum-v1"])
def test_entry_settings_reach_the_envs_and_the_model(env_id, tmp_path):
    """What the experiment builds from an env id's entry of ppo.yml, with --params and --env-kwargs over
    it: the model's settings (a lin_ schedule as the optimiser's rate), the env keywords, and the
    VecNormalize of the training env (the entry's normalize, its gamma) and of the evaluation env (frozen,
    no reward normalisation)."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import VecNormalize

    entry = common.load_hyperparams(env_id)
    kwargs = TINY if "Cloth" in env_id else {"g": 9.0}
    exp = train_ppo.make_experiment(["--env", env_id, "--env-kwargs", json.dumps(kwargs), "--n-envs", "1",
                                     "--vec", "dummy", "--params", "n_steps=32", "learning_rate=lin_1e-3",
                                     "--log-dir", str(tmp_path), "--run-name", "r"])
    assert exp.hyperparams == {**entry, "n_envs": 1, "n_steps": 32, "learning_rate": "lin_1e-3"}
    assert exp.env_kwargs == exp.eval_env_kwargs == kwargs
    assert not exp.run_dir.exists()  # resolving the settings writes nothing
    exp.run_dir.mkdir(parents=True)
    try:
        exp.env, exp.eval_env = exp.create_envs(1), exp.create_envs(1, eval_env=True)
        model, steps = exp.create_model()
        assert steps == int(float(entry["n_timesteps"])) and model.n_steps == 32 and model.gamma == entry["gamma"]
        assert model.lr_schedule(1.0) == pytest.approx(1e-3) and model.lr_schedule(0.5) == pytest.approx(5e-4)
        if "log_std_init" in str(entry.get("policy_kwargs")):  # the entry's policy_kwargs expression, evaluated
            assert (model.policy.log_std.detach().numpy() == -1.0).all()
        assert model.observation_space == gym.make(env_id, **kwargs).observation_space
        for env in (exp.env, exp.eval_env):  # the env keywords reach the envs
            assert env.get_attr("spec")[0].kwargs.items() >= kwargs.items()
        train_norm, eval_norm = exp.env, exp.eval_env
        assert isinstance(train_norm, VecNormalize) and isinstance(eval_norm, VecNormalize)
        norm = common.split_hyperparams(entry)[0]["normalize"]
        assert train_norm.training and train_norm.norm_reward == norm.get("norm_reward", True)
        assert train_norm.gamma == eval_norm.gamma == entry["gamma"]  # the return statistics' discount is PPO's
        assert not eval_norm.training and not eval_norm.norm_reward and eval_norm.norm_obs == train_norm.norm_obs
    finally:
        exp.close()


def test_bad_flags_give_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="--n-envs"):
        train_ppo.train(["--env", "Pendulum-v1", "--n-envs", "0", "--log-dir", str(tmp_path)])
    log = ["--log-dir", str(tmp_path)]
    with pytest.raises(ValueError, match="is in none of"):
        train_ppo.make_experiment(["--recipe", "NoSuchRecipe", *log])
    with pytest.raises(ValueError, match="not --env 'ClothDrag-v0'; drop --env"):
        train_ppo.make_experiment(["--recipe", RESDZ, "--env", "ClothDrag-v0", *log])
    with pytest.raises(ValueError, match=f"is a recipe for 'ClothDrag-v1': train it with --recipe {RESDZ}"):
        train_ppo.make_experiment(["--env", RESDZ, *log])
    with pytest.raises(ValueError, match="eval_freq must be >= 0"):  # a recipe's flag values are checked too
        train_ppo.make_experiment(["--recipe", RESDZ, "--params", "eval_freq=-1", *log])
    with pytest.raises(ValueError, match="time_limit must be > 0 minutes"):
        train_ppo.make_experiment(["--recipe", RESDZ, "--params", "time_limit=0", *log])
    assert not list(tmp_path.iterdir())  # nothing was written
    with pytest.raises(ValueError, match="vec must be one of"):
        common.make_vec_env("Pendulum-v1", 2, vec="nope")
    with pytest.raises(ValueError, match="not a run directory"):
        common.resolve_run(tmp_path)


def test_update_threads_apply_to_the_updates_only(tmp_path, monkeypatch):
    """--update-threads: torch uses that many threads in PPO.train and --torch-threads while the
    envs step (the rollouts and evaluations), and --torch-threads again after training."""
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    seen = {"train": set(), "rollout": set()}
    train, step_wait = PPO.train, DummyVecEnv.step_wait
    monkeypatch.setattr(PPO, "train", lambda self: seen["train"].add(torch.get_num_threads()) or train(self))
    monkeypatch.setattr(DummyVecEnv, "step_wait",
                        lambda self: seen["rollout"].add(torch.get_num_threads()) or step_wait(self))
    train_ppo.train(["--env", "Pendulum-v1", "--n-envs", "2", "--vec", "dummy", "--total-timesteps", "256",
                     "--params", "n_steps=64", "batch_size=64", "n_epochs=1", "--eval-freq", "0", "--save-freq", "0",
                     "--torch-threads", "1", "--update-threads", "2", "--log-dir", str(tmp_path),
                     "--run-name", "threads", "--no-progress-bar"])
    assert seen == {"train": {2}, "rollout": {1}}
    assert torch.get_num_threads() == 1
    with pytest.raises(ValueError, match="--update-threads must be >= 1"):
        train_ppo.train(["--env", "Pendulum-v1", "--update-threads", "0", "--log-dir", str(tmp_path)])


def test_schedule_progress_budget_decays_the_learning_rate_to_the_time_limit(tmp_path):
    """A lin_ learning rate under --time-limit: by steps it barely moves (the step budget is far),
    by budget it ends near 0 (the time budget is spent). The last rate is in the saved optimizer."""
    last = {}
    for mode in ("steps", "budget"):
        run = train_ppo.train(["--env", "Pendulum-v1", "--n-envs", "2", "--vec", "dummy", "--total-timesteps", "10000000",
                               "--params", "n_steps=64", "batch_size=64", "n_epochs=1", "learning_rate=lin_1e-3",
                               "--time-limit", "0.05", "--schedule-progress", mode, "--eval-freq", "0",
                               "--save-freq", "0", "--log-dir", str(tmp_path), "--run-name", mode, "--no-progress-bar"])
        last[mode] = PPO.load(run / "model.zip").policy.optimizer.param_groups[0]["lr"]
    assert last["steps"] > 0.99e-3
    assert last["budget"] < 0.25e-3
    with pytest.raises(ValueError, match="--schedule-progress budget needs --time-limit"):
        train_ppo.train(["--env", "Pendulum-v1", "--schedule-progress", "budget", "--log-dir", str(tmp_path)])


def test_no_flag_training_is_the_benchmark_recipe(tmp_path):
    """`python -m agents.train_ppo` with no flags: common.TRAIN_RECIPE, which trains ClothDrag-v2 on its
    training scenes, evaluates on the validation scenes during training and on the test scenes at the
    end, on the native batch env."""
    exp = train_ppo.make_experiment(["--log-dir", str(tmp_path)])
    assert exp.env_id == common.TRAIN_ENV_ID == "ClothDrag-v2"
    assert exp.recipe["name"] == common.TRAIN_RECIPE
    assert exp.env_kwargs["variations"] == "train" and exp.eval_env_kwargs["variations"] == "validation"
    assert exp.args.heldout == "test" and exp.args.vec == "native"
    assert exp.run_dir.name.startswith(f"{common.TRAIN_RECIPE}_s0_")
    # --env alone still trains that id's own entry, with no env keywords
    v1 = train_ppo.make_experiment(["--env", "ClothDrag-v1", "--log-dir", str(tmp_path)])
    assert v1.env_id == "ClothDrag-v1" and v1.env_kwargs == {} and v1.recipe is None
    assert v1.hyperparams == common.load_hyperparams("ClothDrag-v1") and v1.args.heldout == "none"


# The command docs/training.md reports for the recipe that met issue 13's target (runs ppo_v1_resdz_s0-2,
# git bb66434), without its --run-name and --no-progress-bar.
RESDZ = "ClothDrag-v1-residual-deadzone"
RESDZ_COMMAND = (
    "--env ClothDrag-v1 --env-kwargs variations=train obs_frame=sphere observe_material=true observe_velocities=true "
    "substep_bound=spectral substep_safety=0.9 dtype=float32 action_base=scripted residual_scale=0.05 "
    "residual_after_plan=true residual_deadzone=0.1 --eval-env-kwargs variations=test --eval-train --n-envs 32 "
    "--params target_kl=0.03 n_steps=128 learning_rate=5e-5 "
    "'policy_kwargs=dict(log_std_init=-2.5, net_arch=dict(pi=[256, 256], vf=[256, 256]))' --update-threads 2 "
    "--seed 0 --time-limit 30 --total-timesteps 6000000 --eval-freq 131072 --eval-episodes 10 --save-freq 524288")


def test_recipe_entry_is_the_long_command(tmp_path):
    """`--recipe ClothDrag-v1-residual-deadzone` resolves to the settings of the long command: the same
    env id and keywords, evaluation envs, hyperparameters (so the same PPO arguments), budget and
    cadence. A copy of ppo.yml with one value changed does not, while an unchanged copy does."""
    import shlex

    log = ["--log-dir", str(tmp_path)]
    long = train_ppo.make_experiment([*shlex.split(RESDZ_COMMAND), *log])
    recipe = train_ppo.make_experiment(["--recipe", RESDZ, "--seed", "0", *log])
    assert settings(recipe) == settings(long)
    assert recipe.script == long.script and recipe.ppo_kwargs == long.ppo_kwargs
    assert recipe.env_kwargs["residual_deadzone"] == 0.1 and recipe.eval_env_kwargs["variations"] == "test"
    assert recipe.ppo_kwargs["learning_rate"] == 5e-5 and recipe.script["n_envs"] == 32
    assert recipe.env_id == "ClothDrag-v1" and recipe.conf == common.DEFAULT_HYPERPARAMS
    assert recipe.recipe["name"] == RESDZ and long.recipe is None
    # agents.evaluate finds the evaluation env's scenes in the flags either way (--model best is refused on them)
    for exp in (long, recipe):
        with pytest.raises(ValueError, match="chose its best_model.zip on the test scenes"):
            evaluate.check_best_model("best", [tmp_path], [{"env_kwargs": exp.env_kwargs, "flags": vars(exp.args)}],
                                      ["test"])

    text = common.DEFAULT_HYPERPARAMS.read_text()
    (tmp_path / "same.yml").write_text(text)
    same = train_ppo.make_experiment(["--recipe", RESDZ, "--conf", str(tmp_path / "same.yml"), "--seed", "0", *log])
    assert settings(same) == settings(long)
    import re

    head, rest = text.split(f"\n{RESDZ}:", 1)
    end = re.search(r"\n\S", rest).start()  # the recipe's block: up to the next top-level line
    block, tail = rest[:end], rest[end:]
    for old, new in (("residual_deadzone: 0.1", "residual_deadzone: 0.2"), ("target_kl: 0.03", "target_kl: 0.05"),
                     ("eval_freq: 131072", "eval_freq: 65536")):
        assert block.count(old) == 1, old
        conf = tmp_path / "changed.yml"
        conf.write_text(f"{head}\n{RESDZ}:{block.replace(old, new)}{tail}")
        changed = train_ppo.make_experiment(["--recipe", RESDZ, "--conf", str(conf), "--seed", "0", *log])
        assert settings(changed) != settings(long), new


def test_resolving_leaves_the_parsed_flags_as_they_are(tmp_path):
    """The experiment resolves a copy of the namespace: the parsed flags keep their None defaults
    (no recipe, no vec, no heldout), while ``exp.args`` holds the values from the recipe and defaults."""
    from agents.experiment import FLAG_DEFAULTS, Experiment

    parsed = train_ppo.build_parser().parse_args(["--log-dir", str(tmp_path)])
    before = argparse.Namespace(**vars(parsed))
    exp = Experiment(parsed, [])
    assert parsed == before and parsed.recipe is None and parsed.vec is None and parsed.env is None
    assert exp.args is not parsed and exp.args.recipe == common.TRAIN_RECIPE and exp.args.vec == "native"
    assert exp.args.heldout == "test" and exp.args.env == common.TRAIN_ENV_ID
    assert exp.args.bc_decay == FLAG_DEFAULTS["bc_decay"] and exp.args.eval_episodes == 20  # default, recipe
    assert settings(Experiment(parsed, [])) == settings(exp)  # the same namespace resolves the same twice
