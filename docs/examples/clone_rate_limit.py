"""Measure: does limiting the change of the clone's residual per step stop its tears?
The clone of RUN (RUN/clone) on validation scenes 0..N-1 (seeds 1000+i), the action passed
through a_t = a_{t-1} + clip(a_t - a_{t-1}, -d, d) (a_{-1} = 0), for several d (action units;
x residual_scale = metres per step). Needs the teacher run's clone model (train it with
`python -m agents.train_ppo --recipe ClothDrag-v2-teacher --seed 0 --run-name ppo_v2t_s0`):

    NUMBA_NUM_THREADS=1 python docs/examples/clone_rate_limit.py runs/ppo_v2t_s0/clone 40 100 0.1 0.067 0.04
"""
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import cloth_env  # noqa
from agents import common, evaluate

run, n = sys.argv[1], int(sys.argv[2])
limits = [float(x) for x in sys.argv[3:]]
args = common.read_run_args(common.resolve_run(run))
env_id, kw = args["env"], {**args["env_kwargs"], "variations": "validation"}
model, stats = common.model_and_stats(run, "final")
pol = evaluate.ppo_policy(model, stats, env_id, kw)
env = gym.make(env_id, **kw)
scale = kw["residual_scale"]
print(f"clone {run}, validation scenes 0-{n-1}; d in action units (x {scale} m)")
print("| d (cm per step) | mean score | torn | max step change of the raw action (cm, median over episodes) |")
for d in limits:
    sc, torn, dmax = [], 0, []
    for i in range(n):
        obs, _ = env.reset(seed=1000 + i, options={"variation": i})
        prev, done, big = np.zeros(3), False, 0.0
        while not done:
            a = pol(obs)
            big = max(big, float(np.abs(a - prev).max()))
            a = prev + np.clip(a - prev, -d, d)
            obs, r, term, trunc, info = env.step(a)
            prev, done = a, term or trunc
        sc.append(info["drape_score"]); torn += info["torn_total"] > 0; dmax.append(big)
    print(f"| {d*scale*100:.1f} | {np.mean(sc):.3f} | {torn}/{n} | {np.median(dmax)*scale*100:.1f} |", flush=True)
