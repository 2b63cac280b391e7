"""v0's target drape (the scripted episode) at several substep settings and sphere/ground friction
values, against the defaults' substeps and a 4× finer reference at the same friction (Gershgorin
bound, safety 0.125). Shows whether a setting's drape error shrinks with the step (a
discretisation error) or jumps between outcomes (a sensitive, multi-stable drape).

    python docs/examples/drape_basins.py
"""
import warnings

import gymnasium as gym
import numpy as np

import cloth_env  # noqa: F401

SETTINGS = {"spectral 0.9": {"substep_bound": "spectral", "substep_safety": 0.9},
            "gershgorin 0.9": {"substep_safety": 0.9},
            "spectral 0.5": {"substep_bound": "spectral", "substep_safety": 0.5}}
FRICTIONS = (0.0, 0.3, 0.8, float("inf"))  # 0.8 is v0's default; inf: no sliding on contact


def target(**kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make("ClothDrag-v0", **kw).unwrapped
    return np.asarray(env.target), env.solver.substeps


def mm(a, b):
    d = 1e3 * np.linalg.norm(a - b, axis=1)
    return f"{d.mean():.1f} / {d.max():.1f}"


print("Distances mean / max (mm) over the 256 particles of the target drape.\n")
print("| friction | setting | substeps | vs the defaults at this friction | vs the fine reference |")
print("|---|---|---|---|---|")
for mu in FRICTIONS:
    base, n0 = target(friction=mu)
    fine, nf = target(friction=mu, substep_safety=0.125)
    print(f"| {mu} | defaults | {n0} | 0 / 0 | {mm(base, fine)} |")
    for name, kw in SETTINGS.items():
        t, n = target(friction=mu, **kw)
        print(f"| {mu} | {name} | {n} | {mm(t, base)} | {mm(t, fine)} |")
    print(f"| {mu} | fine reference | {nf} | {mm(fine, base)} | 0 / 0 |")
