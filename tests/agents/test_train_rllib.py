"""RLlib PPO on Ray (agents/train_rllib.py): flag validation without Ray, and one short local run on a
6 × 6 cloth that trains, checkpoints, restores, continues and evaluates (the same table twice)."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from agents import train_rllib

ROOT = Path(__file__).resolve().parents[2]
# ClothDrag-v0 (its rllib_ppo.yml entry) on a 6 x 6 cloth, 32-step episodes
TINY = ["--env", "ClothDrag-v0", "--env-kwargs", "rows=6", "cols=6", "max_force=4.5", "max_episode_steps=32"]
SMALL_PPO = ["--params", "train_batch_size_per_learner=128", "minibatch_size=64", "num_epochs=1"]


def test_help():
    proc = subprocess.run([sys.executable, "-m", "agents.train_rllib", "--help"], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: python -m agents.train_rllib") and "--num-env-runners" in proc.stdout


@pytest.mark.parametrize("argv, match", [
    (["--num-env-runners", "-1", "--iterations", "1"], "--num-env-runners must be >= 0"),
    (["--envs-per-runner", "0", "--iterations", "1"], "--envs-per-runner must be >= 1"),
    (["--iterations", "0"], "--iterations must be >= 1"),
    (["--time-limit", "-2"], "--time-limit must be > 0"),
    (["--env", "ClothDrag-v0"], "give a stopping rule"),
    (["--env", "NoSuchEnv-v0", "--iterations", "1"], "not a registered Gymnasium env id"),
    (["--restore", "a", "--evaluate", "b"], "--restore or --evaluate, not both"),
])
def test_bad_flags_fail_before_ray_starts(argv, match, tmp_path, monkeypatch):
    monkeypatch.setattr(train_rllib, "init_ray", lambda *a: pytest.fail("Ray started on bad input"))
    with pytest.raises(ValueError, match=match):
        train_rllib.run_script([*argv, "--log-dir", str(tmp_path)])
    assert train_rllib.main([*argv, "--log-dir", str(tmp_path)]) == 2


def test_entry_and_params(tmp_path):
    entry = train_rllib.load_entry("cloth_env:ClothDrag-v0", train_rllib.DEFAULT_CONF, ["lr=1e-3", "num_epochs=3"])
    assert entry["training"]["lr"] == 1e-3 and entry["training"]["num_epochs"] == 3
    assert entry["model"]["fcnet_hiddens"] == [256, 256]
    bad = tmp_path / "bad.yml"
    bad.write_text("ClothDrag-v0:\n  trainig: {lr: 1}\n")
    with pytest.raises(ValueError, match="only 'training', 'model' and the recipe keys"):
        train_rllib.load_entry("ClothDrag-v0", bad, None)
    for text, match in (("heldout: tests", "heldout must be one of"), ("total_timesteps: 0.5", "total_timesteps must be"),
                        ("env_kwargs: [1]", "env_kwargs must be a mapping"), ("env: 3", "env must be an env id")):
        bad.write_text(f"R:\n  {text}\n")
        with pytest.raises(ValueError, match=match):
            train_rllib.load_recipe("R", bad, None)
    assert train_rllib.vectorize_mode("cloth_env:ClothDrag-v0", "auto") == "vector_entry_point"
    assert train_rllib.vectorize_mode("Pendulum-v1", "auto") == "sync"


def test_default_is_v2_benchmark_recipe(tmp_path):
    # No --env: the rllib_ppo.yml entry named as train_ppo's default recipe, the same task and protocol.
    from agents import common

    assert train_rllib.DEFAULT_RECIPE == common.TRAIN_RECIPE
    run, settings = train_rllib._setup_run(train_rllib.build_parser().parse_args(["--log-dir", str(tmp_path)]))
    sb3 = common.load_hyperparams(common.TRAIN_RECIPE)
    assert settings["recipe"] == common.TRAIN_RECIPE and settings["env"] == f"cloth_env:{common.DEFAULT_ENV_ID}"
    assert settings["env_kwargs"] == sb3["env_kwargs"] and settings["eval_env_kwargs"] == sb3["eval_env_kwargs"]
    assert settings["heldout"] == sb3["heldout"] == "test"
    assert settings["total_timesteps"] == int(sb3["n_timesteps"]) == 2_000_000
    assert settings["hyperparams"]["model"]["log_std_init"] == -2.5
    assert run.name.startswith(f"rllib_{common.TRAIN_RECIPE}_s0_")
    # --total-timesteps and --env-kwargs win over the recipe's
    _, settings = train_rllib._setup_run(train_rllib.build_parser().parse_args(
        ["--log-dir", str(tmp_path), "--total-timesteps", "5000", "--env-kwargs", "rows=8"]))
    assert settings["total_timesteps"] == 5000 and settings["env_kwargs"] == {**sb3["env_kwargs"], "rows": 8}
    with pytest.raises(ValueError, match="needs free_log_std"):
        train_rllib.build_config({**settings, "hyperparams": {"training": {}, "model": {"log_std_init": -1.0}}})


def _progress(run: Path) -> list[dict]:
    with open(run / train_rllib.PROGRESS_FILE) as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_train_checkpoint_restore_continue_and_evaluate(tmp_path):
    common = ["--num-env-runners", "1", "--envs-per-runner", "2", "--log-dir", str(tmp_path),
              "--no-progress-bar", "--eval-episodes", "2", "--baselines", "scripted"]
    run = train_rllib.run_script([*common, *TINY, *SMALL_PPO, "--iterations", "2", "--run-name", "r"])
    assert (run / "checkpoint").is_dir() and not (run / "checkpoint.tmp").exists()
    rows = _progress(run)
    assert [int(r["iteration"]) for r in rows] == [1, 2]
    assert int(rows[-1]["env_steps"]) >= 2 * 128
    assert all(math.isfinite(float(r["episode_return_mean"])) for r in rows)  # 32-step episodes ended
    args = json.loads((run / "args.json").read_text())
    assert args["runners"] == {"num_env_runners": 1, "envs_per_runner": 2, "vectorize": "vector_entry_point"}
    first = json.loads((run / "eval.json").read_text())["policies"]
    ppo = first["RLlib PPO r"]["summary"]
    assert 0.0 <= ppo["drape_score"][0] <= 1.0 and set(first) == {"RLlib PPO r", "scripted"}
    assert all(ep["length"] == 32 for ep in first["RLlib PPO r"]["episodes"])

    # Restore (env and hyperparameters come from the run): iterations and env steps continue.
    with pytest.raises(ValueError, match="cannot change when restoring"):
        train_rllib.run_script([*common, *TINY, "--restore", str(run), "--iterations", "1"])
    train_rllib.run_script([*common, "--restore", str(run), "--iterations", "1", "--eval-episodes", "0"])
    rows = _progress(run)
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3]
    assert int(rows[2]["env_steps"]) > int(rows[1]["env_steps"])
    stats = json.loads((run / "train_stats.json").read_text())
    assert stats["iterations"] == 3 and stats["session_timesteps"] > 0

    # Evaluating the saved checkpoint (no Ray needed) gives the same numbers twice.
    a = train_rllib.evaluate_run(run, 2, 1000, [])
    b = train_rllib.evaluate_run(run, 2, 1000, [])
    assert a["policies"]["RLlib PPO r"]["episodes"] == b["policies"]["RLlib PPO r"]["episodes"]
