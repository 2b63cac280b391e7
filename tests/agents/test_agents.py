"""Training scripts (agents/): hyperparameter file, command lines, train → save → reload → evaluate."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stable_baselines3 import PPO

from agents import common, evaluate, plot_curves, reward_audit, train_ppo

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = ("train_ppo", "evaluate", "enjoy", "plot_curves", "reward_audit")
TINY = {"rows": 6, "cols": 6, "max_force": None}  # small cloth: fast steps (its scripted target tears at 2.2 N)


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_help_of_each_script_both_ways():
    procs = [subprocess.Popen([sys.executable, *cmd, "--help"], cwd="/", stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
             for cmd in ([str(ROOT / "agents" / f"{s}.py")] for s in SCRIPTS)]
    procs.append(subprocess.Popen([sys.executable, "-m", "agents.train_ppo", "--help"], cwd=ROOT,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
        assert out.startswith("usage: python -m agents."), out[:200]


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


def test_hyperparams_errors_and_schedules(tmp_path):
    with pytest.raises(ValueError, match="no entry"):
        common.load_hyperparams("NoSuchEnv-v0")
    with pytest.raises(ValueError, match="does not exist"):
        common.load_hyperparams("Pendulum-v1", tmp_path / "missing.yml")
    script, ppo = common.split_hyperparams({"learning_rate": "lin_1e-3", "normalize": "{'norm_reward': False}",
                                            "policy_kwargs": "dict(net_arch=[8], activation_fn=nn.Tanh)"})
    assert ppo["learning_rate"](1.0) == pytest.approx(1e-3) and ppo["learning_rate"](0.5) == pytest.approx(5e-4)
    assert script["normalize"] == {"norm_reward": False}
    assert ppo["policy_kwargs"]["net_arch"] == [8]
    with pytest.raises(ValueError, match="schedule"):
        common.split_hyperparams({"learning_rate": "exp_1e-3"})
    with pytest.raises(ValueError, match="policy_kwargs"):
        common.split_hyperparams({"policy_kwargs": "__import__('os')"})


def test_parse_kwargs():
    assert common.parse_kwargs(['{"rows": 6, "wind": null}']) == {"rows": 6, "wind": None}
    assert common.parse_kwargs(["rows=6", "max_speed=0.5", "name=abc", "flag=true"]) == {
        "rows": 6, "max_speed": 0.5, "name": "abc", "flag": True}
    with pytest.raises(ValueError, match="--env-kwargs"):
        common.parse_kwargs(["rows"])
    with pytest.raises(ValueError, match="JSON"):
        common.parse_kwargs(["{rows: 6}"])


def test_vec_auto_picks_the_native_batch_env_for_cloth_ids():
    assert common.resolve_vec("ClothDrag-v0", "auto") == "native"
    assert common.resolve_vec("cloth_env:ClothDrag-v0", "auto") == "native"
    assert common.resolve_vec("Pendulum-v1", "auto") == "subproc"
    assert common.resolve_vec("ClothDrag-v0", "dummy") == "dummy"
    venv = common.make_vec_env("cloth_env:ClothDrag-v0", 2, TINY, vec="native")  # the prefixed id too
    assert venv.num_envs == 2
    venv.close()
    with pytest.raises(ValueError, match="not a registered"):
        common.env_spec("Nope-v9")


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


@pytest.fixture(scope="module")
def cloth_run(tmp_path_factory):
    """A tiny ClothDrag run: 2 subprocess envs, 256 steps, with evaluations and checkpoints."""
    log = tmp_path_factory.mktemp("runs")
    run = train_ppo.train(["--env", "ClothDrag-v0", "--env-kwargs", json.dumps(TINY), "--n-envs", "2", "--vec", "subproc",
                           "--total-timesteps", "256", "--params", "n_steps=64", "batch_size=64", "n_epochs=2",
                           "--eval-freq", "128", "--eval-episodes", "2", "--save-freq", "128",
                           "--log-dir", str(log), "--run-name", "tiny", "--no-progress-bar"])
    return run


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


def test_plot_curves_and_enjoy(cloth_run, tmp_path):
    out = tmp_path / "curve.png"
    assert plot_curves.main([str(cloth_run), str(cloth_run), "--out", str(out)]) == 0
    assert out.stat().st_size > 1000
    t, mean, std = plot_curves.aggregate([plot_curves.load_curve(cloth_run, "drape_score")] * 2)
    assert t.tolist() == [128, 256] and np.all(std == 0)
    gif = tmp_path / "p.gif"
    proc = _run("-m", "agents.enjoy", str(cloth_run), "--out", str(gif), "--every", "10")
    assert proc.returncode == 0, proc.stderr
    import imageio.v3 as iio

    frames = iio.imread(gif)
    assert frames.ndim == 4 and frames.shape[0] >= 2 and frames.std() > 0


def test_notebook_runs_with_a_tiny_budget(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(ROOT / "notebooks" / "training.ipynb", as_version=4)
    env = {"CLOTH_NB_ENV_KWARGS": json.dumps(TINY), "CLOTH_NB_TIMESTEPS": "128", "CLOTH_NB_N_ENVS": "1",
           "CLOTH_NB_EPISODES": "1", "CLOTH_NB_LOG_DIR": str(tmp_path)}
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)  # the kernel inherits the environment
    try:
        nbclient.NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}).execute()
    finally:
        for k, v in old.items():
            os.environ.pop(k) if v is None else os.environ.__setitem__(k, v)
    assert (tmp_path / "notebook" / "model.zip").is_file()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs)


def test_reward_audit_rescoring_matches_the_env_rewards(cloth_run):
    """The audit re-scores recorded steps; for each mode that must equal what the env pays."""
    import gymnasium as gym

    rows = reward_audit.audit([str(cloth_run), "--baselines", "scripted", "--episodes", "1",
                               "--gammas", "1", "0.9"])
    assert set(rows) == {"PPO tiny", "scripted"}
    scripted = rows["scripted"]
    for mode in ("score", "log", "log_progress"):
        env = gym.make("ClothDrag-v0", **TINY, reward_mode=mode)
        (ep,) = evaluate.run_episodes(env, evaluate.baseline_policies(["scripted"])["scripted"], [1000])
        assert scripted[f"{mode} γ=1"] == pytest.approx(ep["return"], rel=1e-9, abs=1e-12), mode
        assert scripted[f"{mode} γ=0.9"] != pytest.approx(ep["return"]), mode  # the discount is applied
    assert scripted["final drape score"] == pytest.approx(ep["drape_score"])
    with pytest.raises(ValueError, match="--modes"):
        reward_audit.audit(["--modes", "final"])
    with pytest.raises(ValueError, match="--gammas"):
        reward_audit.audit(["--gammas", "0"])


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
    assert recipe.settings() == long.settings()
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
    assert same.settings() == long.settings()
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
        assert changed.settings() != long.settings(), new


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
            exp = train_ppo.make_experiment(["--recipe", name, "--log-dir", str(tmp_path)])
            assert exp.conf == path and exp.env_id == run["env"] and exp.recipe["name"] == name
            assert exp.env_kwargs == run.get("env_kwargs", {})
            recipes.append(name)
    assert RESDZ in recipes and "ClothDrag-v1-depth" in recipes
    assert common.load_hyperparams("ClothDrag-v1") == common.load_hyperparams("ClothDrag-v0")
    assert "ClothDrag-v1:\n  <<: *" in common.DEFAULT_HYPERPARAMS.read_text()
    assert not list(tmp_path.iterdir())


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
