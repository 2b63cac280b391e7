"""Env-steps/s of the registered versions at their own defaults, side by side in one run.

The native vector env (``vectorization_mode="vector_entry_point"``) of each id at ``--num-envs``
sub-envs, and optionally SB3's ``SubprocVecEnv`` over single envs of the same id, with the same
uniform random actions (autoresets included). The versions and backends are timed round-robin
within each repeat, so machine load drifts over all of them alike; figures are medians over the
repeats.

    python -m cloth_env.bench.versions --md docs/results/versions_speed.md
    python -m cloth_env.bench.versions --ids ClothDrag-v2 --subproc --repeats 5
"""

from __future__ import annotations

import argparse
import functools
import time

import numpy as np

from cloth_env.bench.report import Run, add_md_argument


def _native(env_id: str, n: int, kwargs: dict):
    import gymnasium as gym

    import cloth_env  # noqa: F401

    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def _monitored(env_id: str, kwargs: dict):
    """One env as SB3's training wraps it (``Monitor``: episode statistics)."""
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor

    return Monitor(gym.make(f"cloth_env:{env_id}", **kwargs))


def _subproc(env_id: str, n: int, kwargs: dict):
    from stable_baselines3.common.vec_env import SubprocVecEnv

    return SubprocVecEnv([functools.partial(_monitored, env_id, kwargs) for _ in range(n)])


def _rate(env, n: int, steps: int, rng: np.random.Generator, sb3: bool) -> float:
    actions = rng.uniform(-1, 1, (steps, n, 3)).astype(np.float32)
    t = time.perf_counter()
    for a in actions:
        if sb3:
            env.step_async(a)
            env.step_wait()
        else:
            env.step(a)
    return n * steps / (time.perf_counter() - t)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ids", nargs="+", default=["ClothDrag-v1", "ClothDrag-v2"])
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--steps", type=int, default=100, help="vector steps per backend and repeat")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--subproc", action="store_true", help="also time SB3 SubprocVecEnv (one worker per env)")
    p.add_argument("--variations", default=None, help="a split for every id (default: the nominal scene)")
    add_md_argument(p)
    args = p.parse_args(argv)
    run = Run("cloth_env.bench.versions", argv).tee()
    kwargs = {} if args.variations is None else {"variations": args.variations}
    n = args.num_envs
    envs = {}
    for env_id in args.ids:
        envs[(env_id, "native")] = (_native(env_id, n, kwargs), False)
        if args.subproc:
            envs[(env_id, "SB3 SubprocVecEnv")] = (_subproc(env_id, n, kwargs), True)
    substeps = {}
    for (env_id, backend), (env, sb3) in envs.items():  # warm-up: compile, first resets
        env.reset() if sb3 else env.reset(seed=0)
        _rate(env, n, 5, np.random.default_rng(0), sb3)
        if not sb3:
            substeps[env_id] = env.unwrapped.solver.substeps
    rates = {k: [] for k in envs}
    for r in range(args.repeats):
        for k, (env, sb3) in envs.items():
            rates[k].append(_rate(env, n, args.steps, np.random.default_rng(r), sb3))
    for env, sb3 in envs.values():
        env.close()
    lines = [f"{n} envs, uniform random actions, {args.steps} vector steps × {args.repeats} repeats "
             f"(round-robin), {'nominal scene' if args.variations is None else args.variations + ' variations'}\n",
             "| id | backend | substeps per control step | env-steps/s (median) | range | ratio to the first row |",
             "|---|---|---|---|---|---|"]
    first = None
    for (env_id, backend), vals in rates.items():
        med = float(np.median(vals))
        first = first or med
        lines.append(f"| {env_id} | {backend} | {substeps[env_id]} | {med:,.0f} | {min(vals):,.0f}–{max(vals):,.0f} | "
                     f"{med / first:.2f}× |")
    print("\n".join(lines))
    run.finish(args.md)


if __name__ == "__main__":
    main()
