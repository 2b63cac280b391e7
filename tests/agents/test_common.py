"""Shared helpers of the training scripts (agents/common.py): hyperparameter files, env keywords, vec envs,
and every script's command line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from agents import common
from tests.agents.runs import TINY

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = ("train_ppo", "evaluate", "enjoy", "plot_curves", "reward_audit")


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


def test_every_script_defaults_to_the_newest_id(tmp_path):
    """One constant (cloth_env/_versions.py, exported as cloth_env.NEWEST_ID) names the default env id
    of the scripts; the trainers with no --env train its benchmark recipe, whose env it is."""
    from agents import evaluate, sweep, train_rllib
    from cloth_env import NEWEST_ID

    assert common.DEFAULT_ENV_ID == common.TRAIN_ENV_ID == NEWEST_ID == "ClothDrag-v2"
    assert evaluate.build_parser().get_default("env") == NEWEST_ID
    assert sweep.resolve_target(sweep.build_parser().parse_args([]))["env"] == NEWEST_ID
    _, settings = train_rllib._setup_run(train_rllib.build_parser().parse_args(["--log-dir", str(tmp_path)]))
    assert settings["env"].split(":")[-1] == NEWEST_ID
