"""What exploration noise costs a residual policy on the scripted plan: zero-mean Gaussian
residuals of each std (the untrained policy of the residual runs: std = exp(log_std_init)),
``action_base="scripted"`` with each ``residual_scale`` (m), on the first 32 training scenes at
the residual runs' training setting, one episode (150 steps) per scene, seed 0. Std 0 is the plan.
``--after-plan``: with ``residual_after_plan=True`` (noise only once the plan has ended), scale 0.05.

    python docs/examples/residual_noise.py [--after-plan]
"""
import sys

import gymnasium as gym
import numpy as np

import cloth_env  # noqa: F401

SETTING = dict(variations="train", obs_frame="sphere", observe_material=True, observe_velocities=True,
               substep_bound="spectral", substep_safety=0.9, dtype="float32", action_base="scripted")
N, STEPS = 32, 150
AFTER = "--after-plan" in sys.argv[1:]
if AFTER:
    SETTING["residual_after_plan"] = True

print(f"ClothDrag-v1, training scenes 0–{N - 1} (one each), {STEPS} steps, seed 0"
      f"{', residual_after_plan=True' if AFTER else ''}\n")
print("| residual_scale (m) | residual std | log_std_init | drape score, mean | median | episodes with a tear |")
print("|---|---|---|---|---|---|")
for scale in (0.05,) if AFTER else (0.05, 0.08):
    env = gym.make_vec("ClothDrag-v1", N, vectorization_mode="vector_entry_point", residual_scale=scale, **SETTING)
    for log_std in (None, -3.0, -2.5, -2.0, -1.5):
        std = 0.0 if log_std is None else float(np.exp(log_std))
        rng = np.random.default_rng(0)
        u = env.unwrapped
        u.reset(seed=[1000 + i for i in range(N)])
        for i in range(N):  # scene i in sub-env i
            u.reset(options={"variation": i, "reset_mask": np.arange(N) == i})
        torn = np.zeros(N, bool)
        for _ in range(STEPS):
            _, _, term, trunc, info = env.step(std * rng.standard_normal((N, 3)))
            torn |= np.asarray(info["torn_total"]) > 0
        score = np.asarray(info["drape_score"])
        print(f"| {scale} | {std:.3f} | {'–' if log_std is None else log_std} | {score.mean():.3f} | "
              f"{np.median(score):.3f} | {torn.mean():.0%} |")
    env.close()
