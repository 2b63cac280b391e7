"""A planner with the true simulator as its model: CEM over the handle's path (SoftGym's
"dynamics oracle").

For one episode (a scene and a seed, so one start state) the planner runs ``population`` candidate
action sequences side by side in the native vector env, every sub-env reset with the episode's
seed and scene, so every candidate starts from the episode's own start state. A candidate is a
handle path: the scene's scripted waypoints plus offsets (one more waypoint after the last), with
a handle speed, turned into per-step actions by the scripted controller
(:func:`cloth_env.envs.task.scripted_action`). The cross-entropy method (Rubinstein 1999) keeps
the ``elites`` best final drape scores (a torn cloth ranks last), refits a diagonal Gaussian to
them and samples again, ``iterations`` times. The physics is deterministic, so the best
candidate's recorded action sequence, replayed in the env from the same seed, gives the same
episode: that is the planner's episode. Cost per episode: ``population × iterations`` rollouts of
the whole horizon.

    python -m agents.planner --variations test --episodes 100 --out runs/planner_v2_test.npz --md docs/results/planner_v2.md
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from agents import common
import cloth_env  # noqa: F401  (registers the ids)
from cloth_env.bench.report import Run, add_md_argument
from cloth_env.envs import task
from cloth_env.sim import _validate as check

MAX_OFFSET = 0.15  # m, largest waypoint offset from the scripted plan per axis
SPEED_RANGE = (0.15, 0.5)  # m/s, the handle's speed along the path


@dataclass(frozen=True)
class CEMConfig:
    population: int = 24  # candidates per iteration (= sub-envs of the vector env)
    iterations: int = 5
    elites: int = 5
    init_std: float = 0.06  # m, first sampling spread of the waypoint offsets
    extra_waypoints: int = 1  # waypoints after the plan's last one
    seed: int = 0  # the planner's own sampling stream (not the episodes')

    def __post_init__(self) -> None:
        check.integer("population", self.population, 2, 4096)
        check.integer("iterations", self.iterations, 1, 1000)
        check.integer("elites", self.elites, 1, self.population)
        check.positive("init_std", self.init_std)
        check.integer("extra_waypoints", self.extra_waypoints, 0, 8)
        check.integer("seed", self.seed, 0)


class CEMPlanner:
    """Plans one episode at a time in ``gym.make_vec(env_id, population, "vector_entry_point")``."""

    def __init__(self, env_id: str = common.DEFAULT_ENV_ID, config: CEMConfig | None = None, **env_kwargs) -> None:
        self.config = config or CEMConfig()
        self.env_id = env_id
        self.venv = gym.make_vec(env_id, num_envs=self.config.population,
                                 vectorization_mode="vector_entry_point", **env_kwargs)
        self.unwrapped = self.venv.unwrapped if hasattr(self.venv, "unwrapped") else self.venv
        self.cfg = self.unwrapped.cfg
        if self.unwrapped.options.action_base is not None:
            raise ValueError("CEMPlanner needs whole handle commands, got action_base='scripted'; "
                             "make the env without action_base")
        self.horizon = self.unwrapped.horizon or self.unwrapped.max_episode_steps
        self.rng = np.random.default_rng(self.config.seed)

    def close(self) -> None:
        self.venv.close()

    def scene_config(self, variation: int | None):
        var = self.unwrapped.variations
        return self.cfg if var is None or variation is None else var.config(variation)

    def rollout(self, seeds, variations, waypoints: np.ndarray,
                speeds: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every candidate's episode: (final drape scores (P,), springs torn (P,), actions
        (P, T, 3)). Candidate ``i`` starts from ``reset(seed=seeds[i])`` in scene
        ``variations[i]`` (an int or None: one for all); ``waypoints`` (P, K, 3), ``speeds``
        (P,) m/s."""
        return run_batch(self.venv, seeds, variations, waypoint_controller(waypoints, speeds, self.cfg),
                         self.horizon)

    def plan(self, seed: int, variation: int | None = None) -> dict:
        """CEM for the episode (``seed``, ``variation``): the best candidate's actions (T, 3),
        score, tears and waypoints, the plan's own score (the first candidate of the first
        iteration is the scripted plan) and the rollouts spent."""
        c, cfg = self.config, self.scene_config(variation)
        base = task.scripted_waypoints(cfg)
        base = np.concatenate([base, np.repeat(base[-1:], c.extra_waypoints, 0)])
        k = base.shape[0]
        mean = np.zeros(k * 3 + 1)
        mean[-1] = cfg.scripted_speed
        std = np.full(k * 3 + 1, c.init_std)
        std[-1] = 0.05
        best = {"score": -np.inf}
        plan_score = None
        for it in range(c.iterations):
            z = mean + std * self.rng.standard_normal((c.population, mean.size))
            if it == 0:
                z[0] = mean  # the scripted plan itself
            else:
                z[0] = best["z"]  # keep the best so far (elitism)
            z[:, :-1] = np.clip(z[:, :-1], -MAX_OFFSET, MAX_OFFSET)
            z[:, -1] = np.clip(z[:, -1], *SPEED_RANGE)
            wps = task.constrain_waypoints(base[None] + z[:, :-1].reshape(-1, k, 3), cfg)
            score, torn, actions = self.rollout(seed, variation, wps, z[:, -1])
            rank = np.where(torn > 0, -1.0 - torn, score)
            if it == 0:
                plan_score = float(score[0])
            i = int(np.argmax(rank))
            if rank[i] > best["score"]:
                best = {"score": float(rank[i]), "drape_score": float(score[i]), "torn": int(torn[i]),
                        "actions": actions[i].copy(), "waypoints": wps[i].copy(), "speed": float(z[i, -1]),
                        "z": z[i].copy()}
            elite = z[np.argsort(-rank)[: c.elites]]
            mean, std = elite.mean(0), np.maximum(elite.std(0), 1e-3)
        return {"actions": best["actions"], "drape_score": best["drape_score"], "torn": best["torn"],
                "waypoints": best["waypoints"], "speed": best["speed"], "plan_score": plan_score,
                "rollouts": c.population * c.iterations, "env_steps": c.population * c.iterations * self.horizon}


def waypoint_controller(waypoints: np.ndarray, speeds, cfg):
    """``policy(t, handle) -> actions`` of the scripted controller along per-row ``waypoints``
    (B, K, 3) at ``speeds`` (B,) m/s (it reads only the kinematic handle, so its actions do not
    depend on the physics)."""
    index = np.zeros(waypoints.shape[0], dtype=np.int64)

    def policy(t, handle):
        nonlocal index
        a, index = task.scripted_action(handle, index, waypoints, speeds, cfg)
        return a

    return policy


def sequence_controller(actions: np.ndarray):
    """``policy(t, handle) -> actions[:, t]``: open-loop action sequences (B, T, 3)."""
    return lambda t, handle: actions[:, t]


def run_batch(venv, seeds, variations, policy, horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One episode per sub-env of the native vector env ``venv``: sub-env ``i`` from
    ``reset(seed=seeds[i])`` in scene ``variations[i]`` (an int, None, or -1: none), stepped by
    ``policy(t, handle positions (B, 3)) -> actions (B, 3)`` until every episode has ended.
    Returns (final drape scores, springs torn, actions (B, T, 3))."""
    u = venv.unwrapped if hasattr(venv, "unwrapped") else venv
    b, h = u.num_envs, u.model.handle
    seeds = np.broadcast_to(np.asarray(seeds, dtype=np.int64), (b,))
    var = np.broadcast_to(np.asarray(-1 if variations is None else variations, dtype=np.int64), (b,))
    for sd, vi in sorted(set(zip(seeds.tolist(), var.tolist()))):  # one reset per start state
        mask = (seeds == sd) & (var == vi)
        options = {"reset_mask": mask} if vi < 0 else {"reset_mask": mask, "variation": vi}
        venv.reset(seed=[sd if m else None for m in mask], options=options)
    actions = np.zeros((b, horizon, 3))
    score, torn = np.zeros(b), np.zeros(b, dtype=np.int64)
    live = np.ones(b, dtype=bool)
    for t in range(horizon):
        a = np.array(policy(t, u.state.x[:, h]), dtype=np.float64)
        a[~live] = 0.0
        actions[:, t] = a
        _, _, term, trunc, info = venv.step(a)
        score = np.where(live, info["drape_score"], score)
        torn = np.where(live, info["torn_total"], torn)
        live &= ~(term | trunc)
        if not live.any():
            break
    return score, torn, actions


def tune_plan(env_id: str = common.DEFAULT_ENV_ID, scenes: int = 8, candidates: int = 6, iterations: int = 8,
              plan: str = "lay_over", extra_waypoints: int = 1, seed0: int = 5000, seed: int = 0,
              init_std: float = 0.04) -> dict:
    """Tune one scripted plan for every scene: CEM over the plan's offsets (its
    :data:`~cloth_env.envs.task.PLAN_OFFSETS`, in the same units) and its speed, maximising the
    mean final drape score over the first ``scenes`` *training* variations, one episode each
    (seeds ``seed0 + i``). Returns the best offsets (``first``, ``rest``), speed and mean score."""
    p = candidates * scenes
    planner = CEMPlanner(env_id, CEMConfig(population=p, iterations=1, elites=1, seed=seed), variations="train")
    cfgs = [planner.scene_config(i) for i in range(scenes)]
    first, rest = task.PLAN_OFFSETS[plan]
    rest = list(rest) + [rest[-1]] * extra_waypoints
    x0 = np.concatenate([np.ravel(first), np.ravel(rest), [cfgs[0].scripted_speed]])
    mean, std = np.zeros_like(x0), np.full(x0.size, init_std)
    std[-1] = 0.05
    rng = np.random.default_rng(seed)
    scene_of = np.tile(np.arange(scenes), candidates)  # row = candidate * scenes + scene
    best = {"score": -np.inf}
    history = []
    for it in range(iterations):
        z = mean + std * rng.standard_normal((candidates, x0.size))
        z[0] = mean if it == 0 else best["z"]
        z[:, -1] = np.clip(x0[-1] + z[:, -1], *SPEED_RANGE) - x0[-1]
        params = x0 + z
        wps = np.stack([task.plan_waypoints(cfgs[s], params[c, :3], params[c, 3:-1].reshape(-1, 3))
                        for c in range(candidates) for s in range(scenes)])
        score, torn, _ = planner.rollout(seed0 + scene_of, scene_of, wps, np.repeat(params[:, -1], scenes))
        per = np.where(torn > 0, -1.0, score).reshape(candidates, scenes).mean(1)
        i = int(np.argmax(per))
        history.append(float(per[0]) if it == 0 else float(per.max()))
        if per[i] > best["score"]:
            best = {"score": float(per[i]), "z": z[i].copy(), "params": params[i].copy()}
        elite = z[np.argsort(-per)[: max(2, candidates // 3)]]
        mean, std = elite.mean(0), np.maximum(elite.std(0), 1e-3)
    planner.close()
    b = best["params"]
    return {"first": tuple(np.round(b[:3], 3)), "rest": tuple(tuple(r) for r in np.round(b[3:-1].reshape(-1, 3), 3)),
            "speed": round(float(b[-1]), 3), "score": best["score"], "plan_score": history[0], "history": history}


def replay(env: gym.Env, actions: np.ndarray, seed: int, variation: int | None = None) -> dict:
    """An action sequence replayed in a single env from ``reset(seed)``: the final info."""
    options = {} if variation is None else {"variation": int(variation)}
    env.reset(seed=int(seed), options=options)
    info = {}
    for a in actions:
        _, _, term, trunc, info = env.step(a)
        if term or trunc:
            break
    return info


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default=common.DEFAULT_ENV_ID)
    p.add_argument("--variations", choices=("train", "validation", "test"), default="test")
    p.add_argument("--episodes", type=int, default=100, help="scenes 0..n-1 of the split, one episode each")
    p.add_argument("--first", type=int, default=0, help="start at this scene (split a run over processes; "
                                                        "--merge joins their --out files)")
    p.add_argument("--merge", nargs="+", default=None, metavar="NPZ",
                   help="instead: join these --out files (in scene order) into --out and print the table")
    p.add_argument("--seed0", type=int, default=1000, help="episode i uses seed seed0 + i (the evaluation's)")
    p.add_argument("--population", type=int, default=CEMConfig.population)
    p.add_argument("--iterations", type=int, default=CEMConfig.iterations)
    p.add_argument("--elites", type=int, default=CEMConfig.elites)
    p.add_argument("--out", default=None, help=".npz of every episode's actions, scores and waypoints")
    p.add_argument("--tune-plan", action="store_true",
                   help="instead: tune one scripted plan for all of the first 16 training scenes (how "
                        "task.PLAN_OFFSETS['drape'] was made from 'lay_over')")
    add_md_argument(p)
    args = p.parse_args(argv)
    run = Run("agents.planner", argv).tee()
    if args.tune_plan:
        out = tune_plan(args.env, scenes=16, candidates=4, iterations=8, plan="lay_over", init_std=0.05)
        print(f"tuned on training scenes 0-15 (seeds 5000-5015): mean final score {out['plan_score']:.4f} "
              f"(lay_over) -> {out['score']:.4f}\n")
        print(f"first = {tuple(float(a) for a in out['first'])}\nrest = "
              f"{tuple(tuple(float(a) for a in r) for r in out['rest'])}\nspeed = {out['speed']}")
        run.finish(args.md)
        return
    cfg = CEMConfig(population=args.population, iterations=args.iterations, elites=args.elites)
    if args.merge:
        parts = [dict(np.load(f)) for f in args.merge]
        res = {k: np.concatenate([p[k] for p in parts]) for k in parts[0] if k not in ("config",)}
        res["config"] = parts[0]["config"]
        if not np.array_equal(res["variations"], np.arange(res["variations"].size)):
            raise ValueError("--merge: the files must cover scenes 0..n-1 in order")
    else:
        planner = CEMPlanner(args.env, cfg, variations=args.variations)
        stop = check.integer("--first + --episodes", args.first + args.episodes, 1, len(planner.unwrapped.variations))
        scenes = range(check.integer("--first", args.first, 0, stop - 1), stop)
        rows = []
        try:
            from tqdm.auto import tqdm
            scenes = tqdm(scenes, desc="planner episodes")
        except ImportError:
            pass
        for i in scenes:
            t = time.perf_counter()
            out = planner.plan(args.seed0 + i, i)
            out["wall"] = time.perf_counter() - t
            rows.append(out)
        res = {"actions": np.stack([r["actions"] for r in rows]),
               "drape_score": np.array([r["drape_score"] for r in rows]),
               "plan_score": np.array([r["plan_score"] for r in rows]), "torn": np.array([r["torn"] for r in rows]),
               "waypoints": np.stack([r["waypoints"] for r in rows]), "speed": np.array([r["speed"] for r in rows]),
               "wall": np.array([r["wall"] for r in rows]), "seeds": args.seed0 + np.arange(args.first, stop),
               "variations": np.arange(args.first, stop),
               "config": np.array([cfg.population, cfg.iterations, cfg.elites, planner.horizon])}
    if args.out:
        np.savez(args.out, **res)
    scores, n = res["drape_score"], res["drape_score"].size
    pop, its, _, horizon = (int(a) for a in res["config"])
    ci = 1.96 * scores.std(ddof=1) / np.sqrt(n) if n > 1 else float("nan")
    print(f"{args.env}, {args.variations} scenes {int(res['variations'][0])}–{int(res['variations'][-1])}, "
          f"seeds {int(res['seeds'][0])}–{int(res['seeds'][-1])}\n")
    print("| method | final drape score (mean ± 95 % CI) | torn episodes | env-steps per episode | wall per episode (s) |\n"
          "|---|---|---|---|---|\n"
          f"| CEM planner ({pop} candidates × {its} iterations) | {scores.mean():.3f} ± {ci:.3f} | "
          f"{int((res['torn'] > 0).sum())}/{n} | {pop * its * horizon} | {res['wall'].mean():.1f} |\n"
          f"| its first candidate: the scripted plan | {res['plan_score'].mean():.3f} | | {horizon} | |")
    run.finish(args.md)


if __name__ == "__main__":
    main()
