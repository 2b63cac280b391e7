"""How fast would an off-policy learner train here? SB3 SAC on ClothDrag-v2's benchmark env
(16 native envs; gradient_steps=16 per vector step = one batch-256 gradient step per env-step,
the usual update-to-data ratio of 1), 256x256 nets, 1 torch thread: env-steps/s over 4096 steps
after 2048 random ones. The argument is gradient_steps per 16-env vector step (16: one per env-step).

    NUMBA_NUM_THREADS=1 python docs/examples/sac_speed.py 16   # and 1
"""
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import cloth_env  # noqa
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import VecNormalize
from agents import common
torch.set_num_threads(1)
kw = {"variations": "train", "obs_frame": "sphere", "action_base": "scripted", "residual_scale": 0.05}
venv = VecNormalize(common.make_vec_env("ClothDrag-v2", 16, kw, vec="native"), norm_reward=False)
g = int(sys.argv[1]) if len(sys.argv) > 1 else 16
model = SAC("MlpPolicy", venv, learning_starts=2048, batch_size=256, train_freq=1, gradient_steps=g,
            policy_kwargs=dict(net_arch=[256, 256]), seed=0, device="cpu")
model.learn(2048 + 16)
t = time.perf_counter(); model.learn(4096, reset_num_timesteps=False); dt = time.perf_counter() - t
print(f"SAC, gradient_steps={g} per 16 env-steps: {4096 / dt:.0f} env-steps/s; 2 M env-steps would take {2e6 / (4096 / dt) / 3600:.1f} h")
