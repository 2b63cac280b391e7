"""Soak run of the environment: many seeds, scenes and action sequences, nothing may go wrong.

For each scene (default, stiff, heavy tearing) and each policy (uniform random, and adversarial:
full-magnitude bang-bang that flips every step, holds a random corner of the action box for a
few steps, or yanks in one direction until the episode ends) the command steps the env and
counts, over all steps:

* observations that are non-finite or outside ``observation_space``,
* rewards that are non-finite,
* episodes that ended because the simulation became non-finite (``info`` says so),

and prints the process memory (resident set size) after warm-up and at the end. All counts but
the last must be 0; memory must not grow with the number of episodes.

    python -m cloth_env.bench.soak                       # 10⁶ env steps
    python -m cloth_env.bench.soak --steps 20000         # a short check
    python -m cloth_env.bench.soak --steps 20000 --md docs/results/soak.md   # also write the summary
    python -m cloth_env.bench.soak --env-kwargs '{"substep_bound": "spectral", "substep_safety": 0.9}'
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from cloth_env.bench.report import Run, add_md_argument

ENV_ID = "cloth_env:ClothDrag-v0"

# Env constructor arguments per scene (the env's own names; see cloth_env/envs).
# Stiff: 100× the default springs with the tearing force scaled alike (same tearing strain),
# semi-implicit Euler with its automatic substeps (≈1250 per control step), velocities observed.
# (Implicit Euler at one step per control step tears such a cloth at once: one linearised step
# cannot follow a handle that moves 3× a spring length per step.)
SCENES = {
    "default": {},
    "stiff": {"stiffness": (1e4, 5e3, 1e3), "max_force": 220.0, "observe_velocities": True},
    "heavy tearing": {"max_force": 1.2},
    # Projective dynamics at its default 1 substep and 10 iterations, default and stiff cloth.
    "projective": {"integrator": "projective"},
    "stiff, projective": {"stiffness": (1e4, 5e3, 1e3), "max_force": 220.0, "observe_velocities": True,
                          "integrator": "projective"},
}

POLICIES = ("random", "bang-bang", "corner-hold", "yank")


def rss_mb() -> float:
    """Current resident set size (MB), from /proc (Linux), else the peak from getrusage."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def make_policy(kind: str, space, rng: np.random.Generator):
    """A function step_index -> action; adversarial kinds use the extremes of the action box."""
    lo, hi = space.low.astype(np.float64), space.high.astype(np.float64)
    if kind == "random":
        return lambda i: rng.uniform(lo, hi).astype(space.dtype)
    if kind == "bang-bang":
        sign = rng.choice([-1.0, 1.0], size=lo.shape)
        return lambda i: np.where(sign * (-1) ** i > 0, hi, lo).astype(space.dtype)
    if kind == "corner-hold":
        hold = int(rng.integers(2, 10))
        corners = rng.choice([0, 1], size=(1000,) + lo.shape)
        return lambda i: np.where(corners[(i // hold) % 1000] > 0, hi, lo).astype(space.dtype)
    if kind == "yank":
        corner = np.where(rng.choice([0, 1], size=lo.shape) > 0, hi, lo).astype(space.dtype)
        return lambda i: corner
    raise ValueError(f"policy must be one of {POLICIES}, got {kind!r}")


def diverged(info: dict) -> bool:
    """Whether the env ended the episode because the state became non-finite."""
    return bool(info.get("instability", False))


def _check_obs(env, obs, counts: dict) -> None:
    if not np.all(np.isfinite(obs)):
        counts["bad_obs"] += 1
    if not env.observation_space.contains(obs):
        counts["out_of_space"] += 1


def soak(steps: int, scenes: dict, seed0: int = 0, log=print, env_id: str = ENV_ID) -> dict:
    import gymnasium as gym

    per = max(1, -(-steps // (len(scenes) * len(POLICIES))))  # round up: at least `steps` in all
    totals = dict(steps=0, episodes=0, bad_obs=0, out_of_space=0, bad_reward=0, diverged=0)
    per_scene = {}
    envs = {name: gym.make(env_id, **kw) for name, kw in scenes.items()}
    for env in envs.values():  # warm-up: JIT compile / cache load before the memory baseline
        env.reset(seed=seed0)
        env.step(env.action_space.sample())
    mem0 = rss_mb()
    t0 = time.perf_counter()
    seed = seed0
    for name, env in envs.items():
        counts = dict(steps=0, episodes=0, bad_obs=0, out_of_space=0, bad_reward=0, diverged=0)
        for kind in POLICIES:
            done_steps = 0
            while done_steps < per:
                seed += 1
                rng = np.random.default_rng(seed)
                obs, info = env.reset(seed=seed)
                policy = make_policy(kind, env.action_space, rng)
                i = 0
                while True:
                    _check_obs(env, obs, counts)
                    obs, reward, terminated, truncated, info = env.step(policy(i))
                    i += 1
                    done_steps += 1
                    counts["steps"] += 1
                    if not np.isfinite(reward):
                        counts["bad_reward"] += 1
                    if terminated or truncated or done_steps >= per:
                        _check_obs(env, obs, counts)
                        counts["episodes"] += 1
                        counts["diverged"] += int(terminated and diverged(info))
                        break
            log(f"  {name:14s} {kind:12s} {counts['steps']:9d} steps  {counts['episodes']:6d} episodes  "
                f"{time.perf_counter() - t0:7.0f} s  RSS {rss_mb():.0f} MB")
        per_scene[name] = counts
        for k in totals:
            totals[k] += counts[k]
    for env in envs.values():
        env.close()
    return dict(totals=totals, per_scene=per_scene, rss_start_mb=mem0, rss_end_mb=rss_mb(),
                seconds=time.perf_counter() - t0)


def soak_vector(steps: int, scenes: dict, env_id: str, num_envs: int, seed0: int = 0, log=print) -> dict:
    """:func:`soak` on the native vector env: ``num_envs`` sub-envs per scene, sub-env ``i`` playing
    policy ``POLICIES[i % 4]`` with a new seed every episode (its next-step autoreset included)."""
    import gymnasium as gym

    per = max(1, -(-steps // len(scenes)))
    totals = dict(steps=0, episodes=0, bad_obs=0, out_of_space=0, bad_reward=0, diverged=0)
    per_scene = {}
    mem0 = None
    t0 = time.perf_counter()
    seed = seed0
    for name, kw in scenes.items():
        envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kw)
        space = envs.single_action_space
        counts = dict(steps=0, episodes=0, bad_obs=0, out_of_space=0, bad_reward=0, diverged=0)
        obs, _ = envs.reset(seed=seed)
        seed += num_envs
        policies, clock = [], np.zeros(num_envs, dtype=np.int64)
        for i in range(num_envs):
            seed += 1
            policies.append(make_policy(POLICIES[i % len(POLICIES)], space, np.random.default_rng(seed)))
        resetting = np.zeros(num_envs, dtype=bool)
        if mem0 is None:
            envs.step(np.zeros((num_envs, 3), dtype=np.float32))  # warm-up before the memory baseline
            mem0 = rss_mb()
            obs, _ = envs.reset(seed=seed)
        while counts["steps"] < per:
            for i in range(num_envs):
                if not np.all(np.isfinite(obs[i])):
                    counts["bad_obs"] += 1
                if not envs.single_observation_space.contains(obs[i]):
                    counts["out_of_space"] += 1
            actions = np.stack([policies[i](int(clock[i])) for i in range(num_envs)])
            obs, reward, terminated, truncated, info = envs.step(actions)
            live = ~resetting
            counts["steps"] += int(live.sum())
            counts["bad_reward"] += int((~np.isfinite(reward[live])).sum())
            clock += 1
            ended = live & (terminated | truncated)
            counts["episodes"] += int(ended.sum())
            counts["diverged"] += int((ended & terminated & info["instability"]).sum())
            for i in np.flatnonzero(ended):  # a new policy and seed for the next episode
                seed += 1
                policies[i] = make_policy(POLICIES[i % len(POLICIES)], space, np.random.default_rng(seed))
                clock[i] = 0
            resetting = ended
        envs.close()
        log(f"  {name:14s} {counts['steps']:9d} steps  {counts['episodes']:6d} episodes  "
            f"{time.perf_counter() - t0:7.0f} s  RSS {rss_mb():.0f} MB")
        per_scene[name] = counts
        for k in totals:
            totals[k] += counts[k]
    return dict(totals=totals, per_scene=per_scene, rss_start_mb=mem0, rss_end_mb=rss_mb(),
                seconds=time.perf_counter() - t0)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=1_000_000, help="total env steps over all scenes")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenes", type=str, default=None,
                    help='JSON {"name": {env kwargs}} replacing the built-in scenes')
    ap.add_argument("--env-kwargs", type=str, default=None,
                    help="JSON {env kwargs} added to every scene (e.g. a substep setting)")
    ap.add_argument("--env", default=ENV_ID, help="env id (default ClothDrag-v0)")
    ap.add_argument("--num-envs", type=int, default=None,
                    help="soak the native vector env with this many sub-envs per scene instead of one env")
    add_md_argument(ap)
    args = ap.parse_args(argv)
    run = Run("cloth_env.bench.soak", argv)
    if args.num_envs is not None and args.num_envs < 1:
        ap.error(f"--num-envs must be an int >= 1, got {args.num_envs}")
    scenes = json.loads(args.scenes) if args.scenes else SCENES
    if args.env_kwargs:
        extra = json.loads(args.env_kwargs)
        if not isinstance(extra, dict):
            ap.error(f"--env-kwargs must be a JSON object of env keywords, got {args.env_kwargs!r}")
        scenes = {name: {**kw, **extra} for name, kw in scenes.items()}
    if args.num_envs is None:
        r = soak(args.steps, scenes, args.seed, env_id=args.env)
    else:
        r = soak_vector(args.steps, scenes, args.env, args.num_envs, args.seed)
    t = r["totals"]
    run.tee()
    print(f"\nsoak: {t['steps']} env steps, {t['episodes']} episodes, {r['seconds']:.0f} s "
          f"({t['steps'] / r['seconds']:.0f} steps/s)\n")
    print("| scene | steps | episodes | non-finite obs | obs out of space | non-finite rewards | "
          "episodes ended by instability |")
    print("|---|---|---|---|---|---|---|")
    for name, c in r["per_scene"].items():
        print(f"| {name} | {c['steps']} | {c['episodes']} | {c['bad_obs']} | {c['out_of_space']} | "
              f"{c['bad_reward']} | {c['diverged']} |")
    print(f"\nprocess RSS after warm-up {r['rss_start_mb']:.0f} MB, at the end {r['rss_end_mb']:.0f} MB")
    run.finish(args.md)
    bad = t["bad_obs"] + t["out_of_space"] + t["bad_reward"]
    raise SystemExit(1 if bad else 0)


if __name__ == "__main__":
    main()
