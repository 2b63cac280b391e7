"""Final drape distance of the scripted plan at several handle speeds (4 seeds).
Run from the repo root: PYTHONPATH=. python docs/diagnostics/scripted_speeds.py"""
import numpy as np, gymnasium as gym, cloth_env
from agents.baselines import ScriptedPolicy
env = gym.make("ClothDrag-v0", max_handle_speed=0.5)
for sp in (0.25, 0.3, 0.35, 0.4, 0.45, 0.5):
    res = []
    for seed in (1000, 1001, 1002, 1003):
        p = ScriptedPolicy(env, speed=sp); p.reset()
        obs, info = env.reset(seed=seed); R = 0
        for t in range(150):
            obs, r, te, tr, info = env.step(p(obs)); R += r
            if te: break
        res.append((info["drape_distance"]*1000, R, info["torn_total"]))
    res = np.array(res)
    print(sp, "D mm", res[:,0].round(1), "ret", res[:,1].mean().round(1), "torn", res[:,2])
