"""PPO for N steps, then a P-controller moves the handle onto the target handle position at 0.1 m/s.
Run from the repo root: PYTHONPATH=. python docs/diagnostics/handle_fix.py runs/ppo_q0"""
import sys, numpy as np, gymnasium as gym, cloth_env
from agents.common import model_and_stats
from agents.evaluate import ppo_policy
kw = dict(max_handle_speed=0.5)
env = gym.make("ClothDrag-v0", **kw)
h = env.unwrapped.model.handle; tgt = env.unwrapped.target
m, s = model_and_stats(sys.argv[1], "final"); pol = ppo_policy(m, s, "ClothDrag-v0", kw)
for switch in (60, 100):
  for seed in (1000, 1001, 1002):
    obs, info = env.reset(seed=seed)
    for t in range(150):
        if t < switch: a = pol(obs)
        else:
            d = tgt[h] - env.unwrapped.state.x[h]; v = d / 0.05; sp = np.linalg.norm(v)
            v = v if sp < 0.1 else v / sp * 0.1
            a = (v / 0.5).astype(np.float32)
        obs, r, te, tr, info = env.step(a)
    print(switch, seed, round(info["drape_distance"]*1000,1), round(info["drape_score"],3), info["torn_total"])
