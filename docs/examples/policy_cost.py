"""What the recipe's policy costs in torch on this machine: one forward pass for a 32-env batch
(the rollouts) and one PPO-style update of a 256-sample minibatch (the learner), with 1 and 2
torch threads. An ``ActorCriticPolicy`` of the recipe's size (pi/vf 256-256) on the 32-env
held-out command's observation (1 550 values: positions, velocities, sphere, material, time).

    python docs/examples/policy_cost.py
"""
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

OBS, BATCH, MINIBATCH = 1550, 32, 256


def median_ms(f, n):
    for _ in range(max(5, n // 10)):
        f()
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ts))


print(f"| torch threads | forward, batch {BATCH} (ms) | update, minibatch {MINIBATCH} (ms) |")
print("|---|---|---|")
for threads in (1, 2):
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    policy = ActorCriticPolicy(gym.spaces.Box(-np.inf, np.inf, (OBS,), np.float32),
                               gym.spaces.Box(-1, 1, (3,), np.float32), lambda _: 3e-4,
                               net_arch=dict(pi=[256, 256], vf=[256, 256]), log_std_init=-1.0)
    x, xb, ab = torch.randn(BATCH, OBS), torch.randn(MINIBATCH, OBS), torch.randn(MINIBATCH, 3)

    def forward():
        with torch.no_grad():
            policy(x)

    def update():
        values, log_prob, entropy = policy.evaluate_actions(xb, ab)
        loss = values.sum() + log_prob.sum() + entropy.sum()
        policy.optimizer.zero_grad()
        loss.backward()
        policy.optimizer.step()

    print(f"| {threads} | {median_ms(forward, 300):.2f} | {median_ms(update, 100):.1f} |")
