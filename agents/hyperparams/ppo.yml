# PPO hyperparameters in rl-baselines3-zoo format (one entry per env id). Read by agents/train_ppo.py,
# and usable as: python -m rl_zoo3.train --algo ppo --env ClothDrag-v0 --gym-packages cloth_env -conf agents/hyperparams/ppo.yml

# Stand-in used by the tests (rl-baselines3-zoo's tuned Pendulum entry).
Pendulum-v1:
  normalize: true
  n_envs: 4
  policy: 'MlpPolicy'
  n_timesteps: !!float 1e5
  n_steps: 1024
  gae_lambda: 0.95
  gamma: 0.9
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 1e-3
  clip_range: 0.2
  use_sde: True
  sde_sample_freq: 4

# Tuned with the native batch env and the final-drape objective (README, "Training PPO"):
#   NUMBA_NUM_THREADS=$(nproc) python -m agents.train_ppo --vec native \
#     --env-kwargs max_handle_speed=0.5 reward_mode=log_progress horizon=150 observe_time=true
# γ 0.999: with horizon=150 the return of log_progress is log(D_0 / D_final), paid for the final drape.
# The earlier per-step-reward recipe (README's ppo_q runs) is --params n_envs=2 n_steps=512 gamma=0.98.
ClothDrag-v0:
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_envs: 16
  policy: 'MlpPolicy'
  n_timesteps: !!float 1e6
  n_steps: 256
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.999
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[256, 256], vf=[256, 256]))"

# The benchmark id: its registered defaults are the task settings the v0 entry above trains with
# (0.5 m/s, log_progress, horizon 150, observe_time), so no --env-kwargs are needed;
# `python -m agents.train_ppo` with no flags trains this entry.
ClothDrag-v1:
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_envs: 16
  policy: 'MlpPolicy'
  n_timesteps: !!float 1e6
  n_steps: 256
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.999
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
