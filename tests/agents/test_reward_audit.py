"""Re-scoring replayed episodes under other rewards (agents/reward_audit.py), in the run's own env."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import pytest

from agents import common, evaluate, reward_audit
from tests.agents.runs import TINY


def test_reward_audit_rescoring_matches_the_env_rewards(cloth_run):
    """The audit re-scores recorded steps; for each mode that must equal what the env pays."""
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


def _run_dir(path: Path, env_id: str, env_kwargs: dict) -> Path:
    """A run directory as agents.train_ppo writes it (args.json, model.zip), of an untrained policy."""
    from stable_baselines3 import PPO

    path.mkdir()
    (path / common.ARGS_FILE).write_text(json.dumps({"env": env_id, "env_kwargs": env_kwargs}))
    env = gym.make(env_id, **env_kwargs)
    PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=0, device="cpu").save(path / common.MODEL_FILE)
    env.close()
    return path


def test_reward_audit_replays_a_v2_run_in_v2_under_its_objectives_rewards(tmp_path):
    """A ClothDrag-v2 run is replayed in ClothDrag-v2 with its keywords (not in v0), and re-scored under
    the reward modes of its objective ("cover"): each equals what that env pays."""
    run = _run_dir(tmp_path / "v2", "ClothDrag-v2", TINY)
    rows = reward_audit.audit([str(run), "--baselines", "scripted", "--episodes", "1", "--gammas", "1"])
    assert set(rows) == {"PPO v2", "scripted"}
    assert list(rows["scripted"]) == ["final drape score", "score γ=1", "progress γ=1"]
    ppo = evaluate.ppo_policy(*common.model_and_stats(run), "ClothDrag-v2", TINY)
    policies = {"PPO v2": lambda env, seed: ppo, **evaluate.baseline_policies(["scripted"])}
    for name, make in policies.items():
        for mode in ("score", "progress"):
            (ep,) = evaluate.run_episodes(gym.make("ClothDrag-v2", **TINY, reward_mode=mode), make, [1000])
            assert rows[name][f"{mode} γ=1"] == pytest.approx(ep["return"], rel=1e-9, abs=1e-12), (name, mode)
        assert rows[name]["final drape score"] == ep["drape_score"], name
    with pytest.raises(ValueError, match="not modes of ClothDrag-v2's objective 'cover'"):
        reward_audit.audit([str(run), "--modes", "log", "--episodes", "1"])
    other = _run_dir(tmp_path / "v1", "ClothDrag-v1", TINY)
    with pytest.raises(ValueError, match="different envs"):
        reward_audit.audit([str(run), str(other)])
    # without a run: the newest id (the scripts' default), here on the small cloth
    rows = reward_audit.audit(["--env-kwargs", "rows=6", "cols=6", "--episodes", "1", "--gammas", "1"])
    assert common.DEFAULT_ENV_ID == "ClothDrag-v2"
    assert list(rows["scripted"]) == ["final drape score", "score γ=1", "progress γ=1"]
