"""How much a correction after the plan could gain: each scene is played 27 times from the same
seeded start, with ``residual_after_plan=True`` and a constant action, so the handle holds a fixed
offset from the plan's last waypoint once the plan has ended (3 × 3 × 3 grid, ±d per axis; the
centre of the grid is the plan). "best offset" is the best of the 27 per scene: an oracle that
knows the scene's outcome, an upper bound for fixed offsets and not a policy. Training scenes at
the residual runs' training setting, episode i plays variation i with seed 1000 + i.

    python docs/examples/end_offset_oracle.py --scenes 100 --offset 0.03 0.012
"""
import argparse
import itertools

import gymnasium as gym
import numpy as np

import cloth_env  # noqa: F401

SETTING = dict(variations="train", obs_frame="sphere", substep_bound="spectral", substep_safety=0.9,
               dtype="float32", action_base="scripted", residual_after_plan=True)
SCALE = 0.05  # residual_scale (m)

p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
p.add_argument("--scenes", type=int, default=100)
p.add_argument("--offset", type=float, nargs="+", default=[0.03], help="d (m), at most the residual scale")
args = p.parse_args()
if args.scenes < 1 or any(not 0 < d <= SCALE for d in args.offset):
    p.error(f"--scenes must be >= 1 and every --offset in (0, {SCALE}] m")

print(f"ClothDrag-v1 training scenes 0–{args.scenes - 1}, training setting, 150 steps, "
      "handle held at a fixed offset from the plan's last waypoint\n")
print("| offset grid d (m) | scenes | plan: mean | plan: under 0.5 | best offset: mean | best offset: under 0.5 "
      "| scenes where an offset beats the plan by > 0.01 | plan's tears | tears at the best offset |")
print("|---|---|---|---|---|---|---|---|---|")
for d in args.offset:
    offsets = np.array(list(itertools.product((-d, 0.0, d), repeat=3)))
    n = len(offsets)
    centre = int(np.flatnonzero((offsets == 0).all(1))[0])
    env = gym.make_vec("ClothDrag-v1", n, vectorization_mode="vector_entry_point", **SETTING)
    plan, best, torn_plan, torn_best = [], [], 0, 0
    for i in range(args.scenes):
        env.reset(seed=[1000 + i] * n, options={"variation": i})  # the same start in every sub-env
        for _ in range(150):
            *_, info = env.step(offsets / SCALE)
        score, torn = np.asarray(info["drape_score"]), np.asarray(info["torn_total"])
        j = int(score.argmax())
        plan.append(score[centre])
        best.append(score[j])
        torn_plan += int(torn[centre] > 0)
        torn_best += int(torn[j] > 0)
    env.close()
    plan, best = np.array(plan), np.array(best)
    print(f"| {d} | {args.scenes} | {plan.mean():.3f} | {(plan < 0.5).sum()} | {best.mean():.3f} | "
          f"{(best < 0.5).sum()} | {(best > plan + 0.01).sum()} | {torn_plan} | {torn_best} |")
