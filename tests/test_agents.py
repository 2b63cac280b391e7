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

ROOT = Path(__file__).resolve().parent.parent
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
def test_hyperparams_load_and_build_ppo(env_id):
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    script, ppo_kwargs = common.split_hyperparams(common.load_hyperparams(env_id))
    assert script["n_envs"] >= 1 and script["n_timesteps"] > 0 and script["policy"] == "MlpPolicy"
    kwargs = TINY if "Cloth" in env_id else {}
    model = PPO(script["policy"], DummyVecEnv([lambda: gym.make(env_id, **kwargs)]), device="cpu", **ppo_kwargs)
    for key in ("n_steps", "batch_size", "gamma", "n_epochs"):
        if key in ppo_kwargs:
            assert getattr(model, key) == ppo_kwargs[key]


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


def test_no_flag_training_is_the_benchmark_recipe():
    """`python -m agents.train_ppo` with no flags: ClothDrag-v1 (its registered defaults are the
    recipe) with the v1 entry of ppo.yml, 16 native envs, 1 M steps."""
    args = train_ppo.build_parser().parse_args([])
    assert args.env == "ClothDrag-v1" and args.env_kwargs is None
    assert str(args.conf) == str(common.DEFAULT_HYPERPARAMS)
    entry = common.load_hyperparams(args.env)
    assert entry["n_envs"] == 16 and float(entry["n_timesteps"]) == 1e6 and entry["policy"] == "MlpPolicy"
    assert common.resolve_vec(args.env, args.vec) == "native"
