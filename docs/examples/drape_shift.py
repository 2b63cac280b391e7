"""How far each speed setting moves the target drape from the defaults' (mean and largest particle
distance), for v0 and v1: the figure that decides whether a setting could become a default
without re-running the results that rest on the target.

    python docs/examples/drape_shift.py
"""
import warnings

import gymnasium as gym
import numpy as np

import cloth_env  # noqa: F401

SETTINGS = [
    {"dtype": "float32"},
    {"substep_bound": "spectral", "substep_safety": 0.5},
    {"substep_bound": "spectral", "substep_safety": 0.5, "dtype": "float32"},
    {"substep_bound": "spectral", "substep_safety": 0.7, "dtype": "float32"},
    {"substep_bound": "spectral", "substep_safety": 0.9, "dtype": "float32"},
]


def target(env_id, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make(env_id, **kw).unwrapped
    return np.asarray(env.target), env.solver.substeps


print("| env | setting | substeps | target moved from the defaults': mean / max (mm) |")
print("|---|---|---|---|")
for env_id in ("ClothDrag-v0", "ClothDrag-v1"):
    base, n0 = target(env_id)
    print(f"| {env_id} | defaults | {n0} | 0 / 0 |")
    for kw in SETTINGS:
        t, n = target(env_id, **kw)
        d = 1e3 * np.linalg.norm(t - base, axis=-1)
        label = ", ".join(f"{k}={v!r}" for k, v in kw.items())
        print(f"| {env_id} | {label} | {n} | {d.mean():.2f} / {d.max():.2f} |")
