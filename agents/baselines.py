"""Baseline policies for ClothDrag and the command that measures them.

* ``RandomPolicy``: uniform actions in [-1, 1]³ (a seeded ``action_space.sample()``).
* ``ScriptedPolicy``: the waypoint controller that defines the target drape (lift the handle,
  swing it over the sphere, lower it in front) at ``speed`` m/s; it reads the handle position
  from the observation, so it is an ordinary observation → action policy.
* ``ScriptedPolicy(speed=max_handle_speed)``: the same plan, deliberately too fast (2 m/s): the
  cloth lands on the sphere with a dynamic overshoot that tears the stretched pin edge.

    python -m agents.baselines --episodes 20              # the baselines table (--md FILE writes it)
    python -m agents.baselines --bench                    # env-steps/s of one env, ms per frame
    python -m agents.baselines --png drape.png            # picture of the scripted drape
    python -m agents.baselines --env-id ClothDrag-v0 --png docs/drape.png   # the docs' picture (v0)
    python -m agents.baselines --constant                 # zero and best constant action
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

from agents import common
import cloth_env  # noqa: F401  (registers ClothDrag-v0)
from cloth_env.bench.report import Run, add_md_argument
from cloth_env.envs import task


class RandomPolicy:
    name = "random"

    def __init__(self, env: gym.Env, seed: int = 0) -> None:
        self.space = env.action_space
        self.space.seed(seed)

    def reset(self) -> None:
        pass

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.space.sample()


class ScriptedPolicy:
    """Waypoint controller of :func:`cloth_env.envs.task.scripted_waypoints` at ``speed`` m/s."""

    def __init__(self, env: gym.Env, speed: float | None = None, name: str = "scripted",
                 **plan) -> None:
        self.env = env.unwrapped
        if getattr(self.env, "action_base", None) is not None:  # the env would add the plan twice
            raise ValueError(f"ScriptedPolicy needs an env whose action is the whole handle command, got "
                             f"action_base={self.env.action_base!r}; make the env without action_base")
        self.cfg = self.env.cfg
        self.speed = self.cfg.scripted_speed if speed is None else float(speed)
        self.handle = self.env.model.handle
        self.plan = plan  # TaskConfig overrides of the plan, e.g. scripted_plan=, handle_reach=
        self.name = name
        self.reset()

    def reset(self) -> None:
        """Plan for the env's current scene (call after ``env.reset``: a variation moves the sphere)."""
        import dataclasses

        self.cfg = dataclasses.replace(self.env.scene_config, **self.plan)
        self.waypoints = task.scripted_waypoints(self.cfg)
        self.index = np.zeros((), dtype=np.int64)

    def same_plan(self, other: "ScriptedPolicy") -> bool:
        """Whether ``other`` follows the same waypoints at the same speed (in the current scene)."""
        return self.speed == other.speed and np.array_equal(self.waypoints, other.waypoints)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if getattr(self.env, "obs_mode", "positions") != "positions":  # image observations: the
            obs = self.env.observe_vector()  # controller reads the positions vector it would observe
        h = np.array(obs[3 * self.handle:3 * self.handle + 3], dtype=np.float64)
        if getattr(self.env, "obs_frame", "world") == "sphere":  # x, y observed from the sphere centre
            h[:2] += self.cfg.sphere_center[:2]
        a, self.index = task.scripted_action(h, self.index, self.waypoints, self.speed, self.cfg,
                                             tol=1e-3)  # float32 observations: mm tolerance
        return a.astype(np.float32)


class ConstantPolicy:
    """The same action every step (the task must not be solvable this way)."""

    def __init__(self, action, name: str | None = None) -> None:
        self.action = np.asarray(action, dtype=np.float32)
        self.name = name or f"constant {np.round(self.action.astype(np.float64), 3).tolist()}"

    def reset(self) -> None:
        pass

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.action


def constant_sweep(env: gym.Env, magnitudes=(0.125, 1.0), seed: int = 1000) -> tuple[dict, dict]:
    """Zero action and every constant direction in {-1, 0, 1}³ (normalised) at each magnitude,
    one seeded episode each; returns (zero-action episode, best constant episode by return)."""
    zero = run_episode(env, ConstantPolicy(np.zeros(3)), seed)
    best = None
    dirs = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                     if (i, j, k) != (0, 0, 0)], dtype=np.float64)
    for m in magnitudes:
        for d in dirs:
            pol = ConstantPolicy(m * d / np.linalg.norm(d))
            r = run_episode(env, pol, seed)
            if best is None or r["return"] > best["return"]:
                best = {**r, "action": pol.name}
    return zero, best


def make_policies(env: gym.Env, seed: int = 0) -> list:
    cfg = env.unwrapped.cfg
    fast = cfg.max_handle_speed
    scripted = ScriptedPolicy(env)
    out = [RandomPolicy(env, seed), scripted,
           ScriptedPolicy(env, speed=fast, name=f"scripted, too fast ({fast:g} m/s)")]
    # v0's plan, which pulls the handle 0.64 m from the pin: a baseline of its own where the env's
    # plan is another one (a plan within a reach limit).
    over = ScriptedPolicy(env, name="scripted, over-reaching (v0 plan, no reach limit)",
                          scripted_plan="swing_front", handle_reach=None, plan_ground_margin=False)
    if not over.same_plan(scripted):
        out.append(over)
    return out


def run_episode(env: gym.Env, policy, seed: int, options: dict | None = None) -> dict:
    obs, info = env.reset(seed=seed, options=options)
    policy.reset()
    ret, steps = 0.0, 0
    while True:
        obs, r, terminated, truncated, info = env.step(policy(obs))
        ret += r
        steps += 1
        if terminated or truncated:
            break
    return {"return": ret, "drape_score": info["drape_score"], "coverage": info["coverage"],
            "success": float(info["is_success"]), "torn": info["torn_total"],
            "tore": float(info["torn_total"] > 0), "destroyed": float(info["destroyed"]), "steps": steps}


def evaluate(env: gym.Env, policy, episodes: int, seed0: int = 1000) -> dict[str, np.ndarray]:
    """``episodes`` seeded episodes; with scene variations episode i plays variation i (mod n)."""
    var = getattr(env.unwrapped, "variations", None)
    rows = [run_episode(env, policy, seed0 + i, None if var is None else {"variation": i % len(var)})
            for i in range(episodes)]
    return {k: np.array([r[k] for r in rows], dtype=np.float64) for k in rows[0]}


def table(results: dict[str, dict[str, np.ndarray]], episodes: int) -> str:
    lines = [f"| policy ({episodes} episodes, seeds 1000–{999 + episodes}) | return | final drape score "
             "| final coverage | success rate | tear rate | springs torn | destroyed |",
             "|---|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        pm = lambda k: f"{r[k].mean():.3g} ± {r[k].std():.2g}"  # noqa: E731
        lines.append(f"| {name} | {pm('return')} | {pm('drape_score')} | {pm('coverage')} | "
                     f"{r['success'].mean():.0%} | {r['tore'].mean():.0%} | {pm('torn')} | "
                     f"{r['destroyed'].mean():.0%} |")
    return "\n".join(lines)


def bench(env_id: str = common.DEFAULT_ENV_ID, repeats: int = 5, steps: int = 100) -> str:
    """Median env-steps/s of one env of ``env_id`` (random actions) and ms per rgb_array frame."""
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    env.action_space.seed(0)
    env.step(env.action_space.sample())  # JIT warm-up
    rates, frames = [], []
    for rep in range(repeats):
        env.reset(seed=rep)
        t = time.perf_counter()
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                env.reset()
        rates.append(steps / (time.perf_counter() - t))
        t = time.perf_counter()
        for _ in range(20):
            env.render()
        frames.append((time.perf_counter() - t) / 20 * 1e3)
    # Where one step's time goes: the solver call alone vs the task's metrics + observation.
    from cloth_env.sim import Control

    u = env.unwrapped
    m = u.model
    split = {"env.step": [], "solver.step": [], "task metrics + obs": []}
    zero = np.zeros(3, np.float32)
    for rep in range(repeats):
        u.reset(seed=rep)
        for key, fn in (("env.step", lambda: u.step(zero)),
                        ("solver.step", lambda: u.solver.step(u.state, control=Control(np.zeros(3)))),
                        ("task metrics + obs", lambda: (u.metrics(), u.observe()))):
            t = time.perf_counter()
            for _ in range(steps):
                fn()
            split[key].append((time.perf_counter() - t) / steps * 1e3)
    env.close()
    parts = ", ".join(f"{k} {np.median(v):.2f} ms" for k, v in split.items())
    width, height = u.options.render_size
    return (f"one {env_id} env: {np.median(rates):.0f} env-steps/s (median of {repeats}×{steps} random steps; "
            f"{u.solver.substeps} substeps per step, {m.n_springs} springs), "
            f"rgb_array {width}×{height}: {np.median(frames):.2f} ms/frame (median of {repeats}×20); "
            f"per zero-action step (median of {repeats}×{steps}): {parts}")


def save_png(path: str, env_id: str = common.DEFAULT_ENV_ID, seed: int = 0) -> None:
    """Start, mid-way and final frame of a scripted episode of ``env_id`` side by side."""
    import imageio.v3 as iio

    env = gym.make(env_id, render_mode="rgb_array")
    policy = ScriptedPolicy(env)
    obs, _ = env.reset(seed=seed)
    frames, t = [env.render()], 0
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        t += 1
        if t == 60:
            frames.append(env.render())
        if term or trunc:
            break
    frames.append(env.render())
    iio.imwrite(path, np.concatenate(frames, axis=1))
    env.close()
    print(f"wrote {path} (steps 0, 60, {t}; final drape score {info['drape_score']:.3f}, "
          f"coverage {info['coverage']:.2f}, torn {info['torn_total']})")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=20,
                   help="episodes per policy (with --variations: variation i in episode i)")
    p.add_argument("--env-id", default=common.DEFAULT_ENV_ID, help="registered ClothDrag id (also of --bench and --png)")
    p.add_argument("--variations", choices=["train", "validation", "test"], default=None,
                   help="evaluate on the scene variations of this split")
    p.add_argument("--bench", action="store_true", help="measure env-steps/s and ms/frame instead")
    p.add_argument("--png", help="save start/mid/final frames of a scripted episode to this PNG")
    p.add_argument("--constant", action="store_true",
                   help="zero action and the best of 52 constant actions (one episode each)")
    add_md_argument(p)
    args = p.parse_args(argv)
    run = Run("agents.baselines", argv)
    if args.episodes < 1:
        p.error("--episodes must be >= 1")
    if args.bench:
        out = bench(args.env_id)
        print(out)
        run.write(args.md, out)
        return
    if args.png:
        save_png(args.png, args.env_id)
        return
    env = gym.make(args.env_id, **({} if args.variations is None else {"variations": args.variations}))
    if args.constant:
        zero, best = constant_sweep(env)
        lines = [f"- {name}: return {r['return']:.2f}, final drape score {r['drape_score']:.3f}, "
                 f"coverage {r['coverage']:.2f}, success {r['success']:.0f}, torn {r['torn']:.0f}"
                 for name, r in (("zero action", zero), (f"best {best['action']}", best))]
        print("\n".join(lines))
        run.write(args.md, "\n".join(lines))
        return
    results = {}
    for policy in make_policies(env):
        t = time.perf_counter()
        results[policy.name] = evaluate(env, policy, args.episodes)
        print(f"{policy.name}: {time.perf_counter() - t:.1f} s", flush=True)
    where = f"{args.env_id}" + (f", {args.variations} variations" if args.variations else ", nominal scene")
    print(where)
    print(table(results, args.episodes))
    run.write(args.md, f"{where}\n\n" + table(results, args.episodes))


if __name__ == "__main__":
    main()
