"""How often PPO's first, untrained actions tear v0's cloth at each physics setting: zero-mean
Gaussian actions (std 0.37 = exp(-1), the recipe's log_std_init; and std 1.0), native vector env,
16 envs, the main-job task settings. Episodes end by the horizon or by tearing the cloth apart.

    python docs/examples/noise_tears.py
"""
import warnings

import gymnasium as gym
import numpy as np

import cloth_env  # noqa: F401

RECIPE = dict(max_handle_speed=0.5, reward_mode="log_progress", horizon=150, observe_time=True)
SETTINGS = {"defaults": {}, "float32": {"dtype": "float32"},
            "spectral 0.9": {"substep_bound": "spectral", "substep_safety": 0.9},
            "spectral 0.9 + float32 (fast)": {"substep_bound": "spectral", "substep_safety": 0.9,
                                              "dtype": "float32"}}
N, STEPS = 16, 600

print(f"ClothDrag-v0, {N} envs × {STEPS} steps per row, seed 0; episodes counted when they end\n")
print("| physics | action std | episodes | episodes with a tear | springs torn per episode |")
print("|---|---|---|---|---|")
for name, kw in SETTINGS.items():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make_vec("ClothDrag-v0", num_envs=N, vectorization_mode="vector_entry_point", **RECIPE, **kw)
    for std in (0.37, 1.0):
        rng = np.random.default_rng(0)
        env.reset(seed=0)
        torn = []
        for _ in range(STEPS):
            a = np.clip(std * rng.standard_normal((N, 3)), -1, 1).astype(np.float32)
            _, _, term, trunc, info = env.step(a)
            done = term | trunc
            torn += np.asarray(info["torn_total"])[done].tolist()
        torn = np.array(torn)
        print(f"| {name} | {std} | {torn.size} | {np.mean(torn > 0):.0%} | {torn.mean():.2f} |")
    env.close()
