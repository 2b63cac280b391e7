"""Why the scripted plan scores differently through two code paths, scene by scene.

``agents.evaluate``'s baseline (``ScriptedPolicy``) plans from the handle it *observes*: float32,
in the sphere's frame, waypoints reached within 1 mm. A residual env's zero action replays the plan
of the target drape: from the simulator's float64 handle, within 0.1 mm. This script plays the
default test scenes (evaluate's seeds and scenes, the default physics) four ways in the single env:

* ``observed``: ``ScriptedPolicy``, as ``agents.evaluate --baselines scripted``;
* ``exact``: the same controller fed the simulator's float64 handle (the target's plan);
* ``residual 0``: ``action_base="scripted"`` with zero actions;
* ``exact, jittered``: ``exact`` with 10 µm/s of seeded noise on the start velocities (1 µm of
  motion in 0.1 s), a control for how far so small a change moves a drape.

and prints each path's mean and how far its per-scene scores lie from ``exact``'s.

    NUMBA_NUM_THREADS=1 python docs/examples/plan_paths.py [--scenes N]
"""
import argparse
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import cloth_env  # noqa: F401,E402
from agents.baselines import ScriptedPolicy  # noqa: E402
from cloth_env.envs import task  # noqa: E402

SEED = 1000  # agents.evaluate's first seed: episode i plays scene i with seed 1000 + i


def episode(env, scene, mode, rng=None):
    u = env.unwrapped
    obs, _ = env.reset(seed=SEED + scene, options={"variation": scene})
    if mode == "jitter":  # the pins' velocities are the solver's, so all particles may take it
        u.state.v[:] += 1e-5 * rng.standard_normal(u.state.v.shape)
    policy = ScriptedPolicy(env) if mode == "observed" else None
    if policy is None and mode != "residual":
        wps, index = task.scripted_waypoints(u.task_config), np.zeros((), np.int64)
    done = False
    while not done:
        if mode == "observed":
            a = policy(obs)
        elif mode == "residual":
            a = np.zeros(3, np.float32)
        else:
            a, index = task.scripted_action(u.state.x[u.model.handle], index, wps, u.cfg.scripted_speed, u.cfg)
        obs, _, term, trunc, info = env.step(np.asarray(a, np.float32))
        done = term or trunc
    return info["drape_score"], info["torn_total"] > 0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenes", type=int, default=100, help="first N default test scenes (1-100)")
    args = p.parse_args(argv)
    if not 1 <= args.scenes <= 100:
        raise ValueError(f"--scenes must be in 1..100, got {args.scenes}")
    kw = dict(variations="test", obs_frame="sphere")
    plain, res = gym.make("ClothDrag-v1", **kw), gym.make("ClothDrag-v1", action_base="scripted", **kw)
    rng = np.random.default_rng(0)
    modes = {"observed": plain, "exact": plain, "residual 0": res, "exact, jittered": plain}
    keys = {"observed": "observed", "exact": "exact", "residual 0": "residual", "exact, jittered": "jitter"}
    out = {m: np.array([episode(env, i, keys[m], rng) for i in tqdm(range(args.scenes), unit="scene", desc=m)])
           for m, env in modes.items()}
    ref = out["exact"][:, 0]
    print(f"ClothDrag-v1 default physics, default test scenes 0–{args.scenes - 1}, seed 1000 + scene\n")
    print("| plan path | mean drape score | torn | scenes off `exact` by > 0.01 | largest difference | "
          "mean abs. difference |")
    print("|---|---|---|---|---|---|")
    for m, r in out.items():
        d = np.abs(r[:, 0] - ref)
        print(f"| {m} | {r[:, 0].mean():.4f} | {int(r[:, 1].sum())} | {(d > 0.01).sum()} | {d.max():.3f} | "
              f"{d.mean():.4f} |")


if __name__ == "__main__":
    main()
