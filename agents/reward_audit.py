"""Which policy does each reward prefer? Replays policies and scores their episodes under several rewards.

A reward is only right for the task if the policy with the better *metric* (the final drape score)
also has the higher *return*. This script plays the same seeded episodes with each policy (PPO runs
and the baselines of ``agents/evaluate.py``) in the runs' own env (id and keywords, as trained),
records the objective's potential after every step (:func:`cloth_env.envs.task.potential_key`: the
drape distance, or the drape score under the objective "cover") and the torn springs, and re-scores
those steps with the objective's reward terms (:func:`cloth_env.envs.objectives.reward_terms`,
:func:`cloth_env.envs.objectives.cover_reward_terms`) under each ``reward_mode`` and discount γ. The
table shows the mean discounted return per policy; a reward that ranks the policies unlike the
final drape score pays for something else (here: speed).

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
from cloth_env.envs import objectives, task


# The objective's reward terms from its potential (task.potential_key), and the reward modes it takes.
_RESCORE = {"drape_distance": (objectives.reward_terms, objectives.REWARD_MODES),
            "drape_score": (objectives.cover_reward_terms, objectives.COVER_REWARD_MODES)}


def record(env: gym.Env, policy, seed: int) -> dict[str, np.ndarray]:
    """Per-step potential of the env's objective (after each step, the start value first), springs
    torn per step, and the final drape score."""
    key = task.potential_key(env.unwrapped.cfg)
    obs, info = env.reset(seed=seed)
    potential, torn = [info[key]], []
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        potential.append(info[key])
        torn.append(info["torn"])
        done = terminated or truncated
    return {"potential": np.array(potential), "torn": np.array(torn, dtype=np.float64),
            "drape_score": float(info["drape_score"])}


def discounted_return(ep: dict[str, np.ndarray], cfg: task.TaskConfig, mode: str, gamma: float) -> float:
    terms_of, _ = _RESCORE[task.potential_key(cfg)]
    terms = terms_of(ep["potential"][1:], ep["torn"], dataclasses.replace(cfg, reward_mode=mode),
                     ep["potential"][:-1])
    r = terms["reward_drape"] + terms["reward_tear"]
    return float(np.sum(r * gamma ** np.arange(r.size)))


def _run_env(runs, env_id: str, env_kwargs: list[str] | None) -> tuple[str, dict[str, Any]]:
    """The env id and keywords the runs were trained on (all the same), else ``env_id``/``env_kwargs``."""
    settings = [common.read_run_args(r) for r in runs]
    if not settings:
        return env_id, common.parse_kwargs(env_kwargs)
    first = settings[0]
    if any((s["env"].split(":")[-1], s["env_kwargs"]) != (first["env"].split(":")[-1], first["env_kwargs"])
           for s in settings):
        raise ValueError("the runs were trained on different envs or env arguments: audit them separately")
    return first["env"], first["env_kwargs"]


def audit(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(prog="python -m agents.reward_audit", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("runs", nargs="*", help="run directories of agents/train_ppo.py (final models), replayed in "
                                           "their own env")
    p.add_argument("--env", default=common.DEFAULT_ENV_ID, help="env id when no run is given")
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KW",
                   help="env arguments when no run is given (JSON object or key=value pairs)")
    p.add_argument("--baselines", nargs="*", default=["scripted"], help="baselines of agents/evaluate.py")
    p.add_argument("--episodes", type=int, default=5, help="episodes per policy (seeds 1000, 1001, ...)")
    p.add_argument("--modes", nargs="+", default=None,
                   help="reward modes to score (default: every mode of the env's objective)")
    p.add_argument("--gammas", nargs="+", type=float, default=[1.0, 0.98], help="discounts to score")
    args = p.parse_args(argv)
    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    bad = sorted(set(args.modes or ()) - set(objectives.REWARD_MODES))
    if bad:
        raise ValueError(f"--modes: unknown {bad}; choose from {list(objectives.REWARD_MODES)}")
    if any(not 0.0 < g <= 1.0 for g in args.gammas):
        raise ValueError(f"--gammas must lie in (0, 1], got {args.gammas}")
    runs = [common.resolve_run(r) for r in args.runs]
    env_id, env_kwargs = _run_env(runs, args.env, args.env_kwargs)
    env = gym.make(env_id, **env_kwargs)
    cfg = env.unwrapped.cfg
    modes = _RESCORE[task.potential_key(cfg)][1]
    bad = sorted(set(args.modes or ()) - set(modes))
    if bad:
        env.close()
        raise ValueError(f"--modes: {bad} are not modes of {env_id}'s objective {cfg.objective!r}; "
                         f"choose from {list(modes)}")
    modes = args.modes or list(modes)
    policies = {}
    for r in runs:
        act = ppo_policy(*common.model_and_stats(r), env_id, env_kwargs)
        policies[f"PPO {r.name}"] = lambda e, s, act=act: act
    policies.update(baseline_policies(args.baselines))
    columns = [(m, g) for m in modes for g in args.gammas]
    rows = {}
    for name, make in policies.items():
        eps = []
        for i in range(args.episodes):
            pol = make(env, 1000 + i)
            eps.append(record(env, pol, 1000 + i))
        rows[name] = {"final drape score": float(np.mean([e["drape_score"] for e in eps])),
                      **{f"{m} γ={g:g}": float(np.mean([discounted_return(e, cfg, m, g) for e in eps]))
                         for m, g in columns}}
    env.close()
    keys = list(next(iter(rows.values())))
    lines = ["| policy | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    lines += [f"| {n} | " + " | ".join(f"{v[k]:.3f}" if k == keys[0] else f"{v[k]:.2f}" for k in keys) + " |"
              for n, v in rows.items()]
    print(f"{env_id} {env_kwargs or '(its defaults)'}")
    print("\n".join(lines))
    return rows


def main(argv: list[str] | None = None) -> int:
    return common.cli_main(audit, argv)


if __name__ == "__main__":
    sys.exit(main())
