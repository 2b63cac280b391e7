"""Where a policy leaves the handle and the cloth: per policy (trained runs and the scripted plan),
the mean final handle position against the target drape's handle, and the mean particle distance
to the target. Tells a policy stuck in a different pose from one that is merely imprecise.

    python docs/examples/policy_end.py runs/diag_def0 runs/ppo_nf0 --episodes 20
"""
import argparse
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import cloth_env  # noqa: F401,E402
from agents.baselines import ScriptedPolicy  # noqa: E402
from agents.common import model_and_stats, parse_kwargs, read_run_args, resolve_run  # noqa: E402
from agents.evaluate import PPOPolicy  # noqa: E402


# The v0 recipe's task kwargs, left out of the table's physics column.
DEFAULT_RECIPE = ("max_handle_speed", "reward_mode", "horizon", "observe_time")


def episode(env, act, seed):
    u = env.unwrapped
    obs, _ = env.reset(seed=seed)
    act.reset()
    for _ in range(10_000):
        obs, _, terminated, truncated, info = env.step(act(obs))
        if terminated or truncated:
            break
    handle = u.model.handle
    x = np.asarray(u.state.x, dtype=np.float64).reshape(-1, 3)
    dist = np.linalg.norm(x - u.target, axis=1)
    return info["drape_score"], x[handle], np.asarray(u.target[handle]), dist.mean()


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", help="run directories of agents/train_ppo.py (same env id)")
    p.add_argument("--env-kwargs", nargs="*", default=None, help="key=value pairs that replace the runs' own")
    p.add_argument("--episodes", type=int, default=5)
    args = p.parse_args(argv)
    if args.episodes < 1:
        raise SystemExit(f"--episodes must be >= 1, got {args.episodes}")
    over = parse_kwargs(args.env_kwargs)
    first = read_run_args(resolve_run(args.runs[0]))
    env_id = first["env"]
    print("| policy | physics kwargs | drape score | mean distance (mm) "
          "| final handle x, y, z (m) | target handle x, y, z (m) |")
    print("|---|---|---|---|---|---|")
    done = set()
    for run in args.runs:
        ra = read_run_args(resolve_run(run))
        if ra["env"] != env_id:
            raise SystemExit(f"runs must share one env id: {run} is {ra['env']}, not {env_id}")
        kwargs = {**ra.get("env_kwargs", {}), **over}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = gym.make(env_id, **kwargs)
        key = repr(sorted(kwargs.items()))
        # The plan once per physics, next to the first run played at it.
        players = ([("scripted plan", ScriptedPolicy(env))] if key not in done else [])
        done.add(key)
        players.append((f"PPO {Path(run).name}", PPOPolicy(*model_and_stats(run), env_id, kwargs)))
        for label, act in players:
            res = [episode(env, act, 1000 + i) for i in range(args.episodes)]
            score = np.mean([r[0] for r in res])
            hand = np.mean([r[1] for r in res], axis=0)
            tgt = np.mean([r[2] for r in res], axis=0)
            dist = 1e3 * np.mean([r[3] for r in res])
            kw = ", ".join(f"{k}={v}" for k, v in kwargs.items() if k not in DEFAULT_RECIPE) or "—"
            fmt = lambda v: ", ".join(f"{c:.3f}" for c in v)  # noqa: E731
            print(f"| {label} | {kw} | {score:.3f} | {dist:.1f} | {fmt(hand)} | {fmt(tgt)} |")


if __name__ == "__main__":
    main()
