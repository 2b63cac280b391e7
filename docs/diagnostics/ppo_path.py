"""PPO vs scripted drape distance over an episode (README, "What limits it").
Run from the repo root: PYTHONPATH=. python docs/diagnostics/ppo_path.py runs/ppo_q0"""
import sys, numpy as np, gymnasium as gym, cloth_env
from pathlib import Path
from agents.common import model_and_stats
from agents.evaluate import ppo_policy
from agents.baselines import ScriptedPolicy
kw = dict(max_handle_speed=0.5)
env = gym.make("ClothDrag-v0", **kw)
h = env.unwrapped.model.handle
tgt = env.unwrapped.target
for run in sys.argv[1:]:
    m, s = model_and_stats(run, "final")
    pol = ppo_policy(m, s, "ClothDrag-v0", kw)
    sp = ScriptedPolicy(env)
    for name, p in (("ppo", pol), ("scripted", sp)):
        for seed in (1000, 1001):
            if hasattr(p, "reset"): p.reset()
            obs, info = env.reset(seed=seed); D = []; hd = []; acts = []
            for t in range(150):
                a = p(obs); acts.append(np.abs(a).mean())
                obs, r, te, tr, info = env.step(a)
                D.append(info["drape_distance"]); hd.append(np.linalg.norm(env.unwrapped.state.x[h]-tgt[h]))
                if te or tr: break
            D = np.array(D) * 1000; hd = np.array(hd)*1000
            print(run, name, seed, "D(mm) at", [(t, round(D[t],1)) for t in (40,60,80,100,120,140,149)],
                  "handle err", [round(hd[t],1) for t in (100,120,149)], "|a| last 30", round(float(np.mean(acts[-30:])),3), "torn", info["torn_total"])
