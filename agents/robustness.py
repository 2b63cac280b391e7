"""Is ClothDrag-v2's score a property of the drape or of one discretisation? Replay the same
controllers while the physics changes, and from other noisy starts.

Controllers, one episode per test scene (seed ``seed0 + i`` in scene ``i``, as the evaluations):

* the scripted plan (it reads only the kinematic handle, so its actions are the same whatever
  the physics);
* the planner's recorded action sequences (``agents.planner --out``), replayed open loop.

Physics: v2's default (spectral bound at 0.9, float32), 2× its substeps, float64 kernels, and
the Gershgorin bound at 0.5 (v0/v1's default bound). Then, at the default physics, the per-scene
spread of each controller's final score over ``--starts`` noisy starts (other seeds; the planner's
sequence is replayed open loop, so its spread is what an open-loop plan costs).

    python -m agents.robustness --planner runs/planner_v2_test.npz --md docs/results/robustness_v2.md
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import cloth_env  # noqa: F401  (registers the ids)
from agents import common
from agents.planner import run_batch, sequence_controller, waypoint_controller
from cloth_env.bench.report import Run, add_md_argument
from cloth_env.envs import task
from cloth_env.sim import _validate as check


def make(env_id: str, n: int, split: str, **physics):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", variations=split, **physics)


def controllers(venv, plan_actions: np.ndarray | None):
    """name → policy factory for the scenes 0..B-1 of ``venv``'s variations."""
    u = venv.unwrapped
    b = u.num_envs
    cfgs = [u.variations.config(i) for i in range(b)]
    wps = np.stack([task.scripted_waypoints(c) for c in cfgs])
    out = {"scripted plan": lambda: waypoint_controller(wps, np.full(b, u.cfg.scripted_speed), u.cfg)}
    if plan_actions is not None:
        out["planner (its action sequences)"] = lambda: sequence_controller(plan_actions[:b])
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default=common.DEFAULT_ENV_ID)
    p.add_argument("--variations", choices=("train", "validation", "test"), default="test")
    p.add_argument("--scenes", type=int, default=100)
    p.add_argument("--seed0", type=int, default=1000)
    p.add_argument("--starts", type=int, default=10, help="noisy starts per scene for the spread")
    p.add_argument("--planner", default=None, help="the .npz of agents.planner --out (its action sequences)")
    add_md_argument(p)
    args = p.parse_args(argv)
    n = check.integer("--scenes", args.scenes, 1, 500)
    check.integer("--starts", args.starts, 1, 1000)
    if args.planner and not Path(args.planner).is_file():
        raise ValueError(f"--planner {args.planner!r}: no such file; make it with python -m agents.planner "
                         f"--variations {args.variations} --seed0 {args.seed0} --episodes {n} --out {args.planner}")
    run = Run("agents.robustness", argv).tee()
    plan_actions = None
    if args.planner:
        with np.load(args.planner) as f:
            plan_actions = f["actions"]
            if not np.array_equal(f["seeds"][:n], args.seed0 + np.arange(n)):
                raise ValueError(f"--planner {args.planner}: its episodes' seeds are not --seed0 + i")
        if plan_actions.shape[0] < n:
            raise ValueError(f"--planner {args.planner} has {plan_actions.shape[0]} episodes, --scenes is {n}")
    base = make(args.env, n, args.variations)
    substeps = base.unwrapped.solver.substeps
    variants = {"v2 default (spectral 0.9, float32)": {},
                f"2× substeps ({2 * substeps})": {"substeps": 2 * substeps},
                "float64": {"dtype": "float64"},
                "Gershgorin bound at 0.5": {"substep_bound": "gershgorin", "substep_safety": 0.5}}
    seeds = args.seed0 + np.arange(n)
    scores: dict[str, dict[str, np.ndarray]] = {}
    tears: dict[str, dict[str, int]] = {}
    for label, physics in variants.items():
        venv = base if not physics else make(args.env, n, args.variations, **physics)
        for name, ctl in controllers(venv, plan_actions).items():
            s, torn, _ = run_batch(venv, seeds, np.arange(n), ctl(), venv.unwrapped.horizon)
            scores.setdefault(name, {})[label] = s
            tears.setdefault(name, {})[label] = int((torn > 0).sum())
            print(f"{label}, {name}: {s.mean():.4f}", flush=True)
        if venv is not base:
            venv.close()
    lines = [f"{args.env}, {n} {args.variations} scenes, seeds {args.seed0}–{args.seed0 + n - 1} "
             "(the evaluations' episodes)\n",
             "| controller | physics | substeps | mean final score | change of the mean | largest change in a scene | torn episodes |",
             "|---|---|---|---|---|---|---|"]
    sub = {label: (2 * substeps if "2×" in label else None) for label in variants}
    for name, by in scores.items():
        ref = by[next(iter(variants))]
        for label, s in by.items():
            d = s - ref
            lines.append(f"| {name} | {label} | {sub[label] or '—'} | {s.mean():.4f} | {d.mean():+.4f} | "
                         f"{np.abs(d).max():.3f} | {tears[name][label]}/{n} |")
    # The spread over noisy starts, at the default physics.
    k = args.starts
    spread = {}
    for name, ctl in controllers(base, plan_actions).items():
        runs = np.stack([run_batch(base, seeds + 100_000 * (j + 1), np.arange(n), ctl(), base.unwrapped.horizon)[0]
                         for j in range(k)])  # (k, n)
        spread[name] = runs
        print(f"spread, {name}: done", flush=True)
    lines += ["", f"Per-scene spread over {k} noisy starts (seeds seed0 + i + 100 000·j, j = 1…{k}), default physics:\n",
              "| controller | mean final score | per-scene std (mean over scenes) | largest per-scene std | "
              "scenes whose mean moves > 0.05 from the evaluation episode's score |",
              "|---|---|---|---|---|"]
    for name, runs in spread.items():
        ref = scores[name][next(iter(variants))]
        sd = runs.std(axis=0, ddof=1)
        lines.append(f"| {name} | {runs.mean():.4f} | {sd.mean():.4f} | {sd.max():.4f} | "
                     f"{int((np.abs(runs.mean(0) - ref) > 0.05).sum())}/{n} |")
    print("\n".join(lines))
    run.finish(args.md)


if __name__ == "__main__":
    main()
