# Pixel PPO (issue 16, docs/proposals/obs_mode.md section 6) in rl-baselines3-zoo format. A file of its
# own, so the ClothDrag-v1 entry keeps its key (the env id, as the zoo looks entries up) and the
# positions entry in ppo.yml stays as it is. A zoo entry does not carry the observation mode (env
# kwargs); the recipe ClothDrag-v1-depth below does:
#   NUMBA_NUM_THREADS=2 python -m agents.train_ppo --recipe ClothDrag-v1-depth --seed 0
# which is
#   NUMBA_NUM_THREADS=2 python -m agents.train_ppo --env ClothDrag-v1 --conf agents/hyperparams/ppo_pixels.yml \
#     --env-kwargs obs_mode=depth image_size=[64,64] --time-limit 30 --total-timesteps 700000 ...
# Wrappers (the zoo's order): native batch env -> VecMonitor -> VecNormalize(rewards only: images stay
# uint8, CnnPolicy divides by 255) -> VecFrameStack(2): (64, 64, 2), velocity from two frames ->
# VecTransposeImage: (2, 64, 64). n_epochs 4 instead of 10: the CNN update dominates the wall time.
# Anchors and recipe keys: see ppo.yml's header.
ClothDrag-v1: &pixels
  normalize: "{'norm_obs': False, 'norm_reward': True}"
  frame_stack: 2
  n_envs: 16
  policy: 'CnnPolicy'
  n_timesteps: !!float 1e6
  n_steps: 256
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.999
  n_epochs: 4
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, features_extractor_kwargs=dict(features_dim=256), net_arch=dict(pi=[256], vf=[256]))"

# 64 × 64 depth images of v1's nominal scene, one seed × 30 min (docs/training.md, "Pixel PPO": run ppo_px0).
ClothDrag-v1-depth:
  <<: *pixels
  env: ClothDrag-v1
  env_kwargs:
    obs_mode: depth
    image_size: [64, 64]
  n_timesteps: 700000
  time_limit: 30
  eval_freq: 16384
  eval_episodes: 5
  save_freq: 131072
