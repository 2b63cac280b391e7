"""Which policy does each reward prefer? Replays policies and scores their episodes under several rewards.

A reward is only right for the task if the policy with the better *metric* (the final drape score)
also has the higher *return*. This script plays the same seeded episodes with each policy (PPO runs
and the baselines of ``agents/evaluate.py``), records the drape distance and the torn springs of
every step, and re-scores those steps with :func:`cloth_env.envs.task.reward_terms` under each
``reward_mode`` and discount γ. The table shows the mean discounted return per policy; a reward
that ranks the policies unlike the final drape score pays for something else (here: speed).

Example::

    python -m agents.reward_audit runs/ppo_q0 --baselines scripted --episodes 5 --gammas 1 0.98
"""

from __future__ import annotations

if __package__ in (None, ""):  # `python agents/reward_audit.py`: make `agents` importable
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import argparse
import dataclasses
import sys
from typing import Any

import gymnasium as gym
import numpy as np

from agents import common
from agents.evaluate import baseline_policies, ppo_policy
from cloth_env.envs import task


def record(env: gym.Env, policy, seed: int) -> dict[str, np.ndarray]:
    """Per-step drape distance (after each step) and springs torn, plus the start distance."""
    obs, info = env.reset(seed=seed)
    d, torn = [info["drape_distance"]], []
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        d.append(info["drape_distance"])
        torn.append(info["torn"])
        done = terminated or truncated
    return {"distance": np.array(d), "torn": np.array(torn, dtype=np.float64)}


def discounted_return(ep: dict[str, np.ndarray], cfg: task.TaskConfig, mode: str, gamma: float) -> float:
    terms = task.reward_terms(ep["distance"][1:], ep["torn"], dataclasses.replace(cfg, reward_mode=mode),
                              prev_distance=ep["distance"][:-1])
    r = terms["reward_drape"] + terms["reward_tear"]
    return float(np.sum(r * gamma ** np.arange(r.size)))


def audit(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(prog="python -m agents.reward_audit", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("runs", nargs="*", help="run directories of agents/train_ppo.py (final models)")
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KW",
                   help="env arguments when no run is given (JSON object or key=value pairs)")
    p.add_argument("--baselines", nargs="*", default=["scripted"], help="baselines of agents/evaluate.py")
    p.add_argument("--episodes", type=int, default=5, help="episodes per policy (seeds 1000, 1001, ...)")
    p.add_argument("--modes", nargs="+", default=list(task.REWARD_MODES), help="reward modes to score")
    p.add_argument("--gammas", nargs="+", type=float, default=[1.0, 0.98], help="discounts to score")
    args = p.parse_args(argv)
    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    bad = sorted(set(args.modes) - set(task.REWARD_MODES))
    if bad:
        raise ValueError(f"--modes: unknown {bad}; choose from {list(task.REWARD_MODES)}")
    if any(not 0.0 < g <= 1.0 for g in args.gammas):
        raise ValueError(f"--gammas must lie in (0, 1], got {args.gammas}")
    runs = [common.resolve_run(r) for r in args.runs]
    kwargs = [common.read_run_args(r)["env_kwargs"] for r in runs] or [common.parse_kwargs(args.env_kwargs)]
    if any(k != kwargs[0] for k in kwargs):
        raise ValueError("the runs were trained on different env arguments: audit them separately")
    env_kwargs = kwargs[0]
    env = gym.make(common.DEFAULT_ENV_ID, **env_kwargs)
    cfg = env.unwrapped.cfg
    policies = {}
    for r in runs:
        act = ppo_policy(*common.model_and_stats(r), common.DEFAULT_ENV_ID, env_kwargs)
        policies[f"PPO {r.name}"] = lambda e, s, act=act: act
    policies.update(baseline_policies(args.baselines))
    columns = [(m, g) for m in args.modes for g in args.gammas]
    rows = {}
    for name, make in policies.items():
        eps = []
        for i in range(args.episodes):
            pol = make(env, 1000 + i)
            eps.append(record(env, pol, 1000 + i))
        final = np.mean([task.drape_score(e["distance"][-1], cfg) for e in eps])
        rows[name] = {"final drape score": float(final),
                      **{f"{m} γ={g:g}": float(np.mean([discounted_return(e, cfg, m, g) for e in eps]))
                         for m, g in columns}}
    env.close()
    keys = list(next(iter(rows.values())))
    lines = ["| policy | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    lines += [f"| {n} | " + " | ".join(f"{v[k]:.3f}" if k == keys[0] else f"{v[k]:.2f}" for k in keys) + " |"
              for n, v in rows.items()]
    print("\n".join(lines))
    return rows


def main(argv: list[str] | None = None) -> int:
    return common.cli_main(audit, argv)


if __name__ == "__main__":
    sys.exit(main())
