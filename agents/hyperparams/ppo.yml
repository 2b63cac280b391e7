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

ClothDrag-v0:
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_envs: 2
  policy: 'MlpPolicy'
  n_timesteps: !!float 1e6
  n_steps: 512
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.98
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
