# PPO hyperparameters in rl-baselines3-zoo format. Read by agents/train_ppo.py (agents/experiment.py).
#
# Two kinds of entries:
# - Keyed by an env id (Pendulum-v1, ClothDrag-v0, ClothDrag-v1): hyperparameters only, trained by
#   `python -m agents.train_ppo --env ID`, and by the zoo as
#   `python -m rl_zoo3.train --algo ppo --env ClothDrag-v1 --gym-packages cloth_env -conf agents/hyperparams/ppo.yml`.
# - Named recipes (ClothDrag-v1-residual-deadzone, ...): the recipes docs/training.md reports, each
#   trained by `python -m agents.train_ppo --recipe NAME --seed S --run-name R`. A recipe is a zoo
#   entry plus run keys the zoo does not have: `env` (the env id), `env_kwargs`, `eval_env_kwargs`
#   (the evaluation env's overrides), and defaults of train_ppo's flags of the same names
#   (eval_train, eval_freq, eval_episodes, save_freq, time_limit in minutes, update_threads,
#   schedule_progress, vec). A flag given on the command line wins; --env-kwargs and
#   --eval-env-kwargs add to the recipe's.
# Entries share blocks with YAML anchors (`&name`) and merge keys (`<<: *name`, or `<<: [*a, *b]`); a
# key written after the merge replaces the merged one (a merge is shallow: env_kwargs are merged the
# same way, below). Equal values are written once and referred to (`*name`), e.g. policy_kwargs.
# Physics keys come from the version: a ClothDrag-v2 entry does not restate v2's default physics
# (cloth_env/_versions.py's V2_PHYSICS); an entry of an older id that trains at that setting merges
# &fast_physics.
# PyYAML reads `5e-5` (no dot) as a string: write `!!float 5e-5`.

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

# Tuned with the native batch env and the final-drape objective (v0's task settings are the
# recipe ClothDrag-v0-log-progress below). γ 0.999: with horizon=150 the return of log_progress
# is log(D_0 / D_final), paid for the final drape.
ClothDrag-v0: &cloth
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

# The v1 id: its registered defaults are the task settings v0's recipe trains with (0.5 m/s,
# log_progress, horizon 150, observe_time), so the same hyperparameters and no env kwargs.
ClothDrag-v1:
  <<: *cloth

# -- Recipes ---------------------------------------------------------------------------------------

# v0 (legacy), the README's main job: v0's single scene with the final-drape objective
# (docs/training.md, "ClothDrag-v0 (legacy)": runs ppo_n0-2, 3 seeds × 30 min).
ClothDrag-v0-log-progress: &v0_recipe
  <<: *cloth
  env: ClothDrag-v0
  env_kwargs: &v0_task
    max_handle_speed: 0.5
    reward_mode: log_progress
    horizon: 150
    observe_time: true
  time_limit: 30
  eval_freq: 32768
  eval_episodes: 5
  save_freq: 131072

# The same at the fast physics setting (docs/performance.md: run ppo_nf0): the spectral substep bound at
# 0.9 of the stability limit and float32 kernels, v2's default physics (V2_PHYSICS), which v0 and v1
# do not set.
ClothDrag-v0-log-progress-fast:
  <<: *v0_recipe
  env_kwargs:
    <<: [*v0_task, &fast_physics {substep_bound: spectral, substep_safety: 0.9, dtype: float32}]

# v1's nominal scene with the v1 entry, 30 min (docs/training.md, "The v1 entry with no flags": ppo_v1n_s0).
ClothDrag-v1-nominal:
  <<: *cloth
  env: ClothDrag-v1
  time_limit: 30
  eval_freq: 16384
  eval_episodes: 5
  save_freq: 131072

# The v1 entry on the 500 training scenes, evaluated on the held-out test scenes, 25 min
# (docs/benchmark.md's ppo_v1var row; README's v1 command).
ClothDrag-v1-variations: &v1_variations
  <<: *cloth
  env: ClothDrag-v1
  env_kwargs:
    variations: train
  eval_env_kwargs:
    variations: test
  eval_train: true
  time_limit: 25
  eval_freq: 65536
  eval_episodes: 10
  save_freq: 262144

# Residual PPO after the scripted plan with a dead zone: the recipe that met issue 13's target
# (docs/training.md, "ClothDrag-v1: residual PPO after the plan, with a dead zone": runs
# ppo_v1_resdz_s0-2, 3 seeds × 30 min; 0.877 ± 0.004 on the 100 test scenes). Trained at the fast
# physics setting; its evaluation (agents.evaluate --env-kwargs substep_bound=gershgorin
# substep_safety=0.5 dtype=float64) restores the default physics.
ClothDrag-v1-residual-deadzone:
  <<: *v1_variations
  env_kwargs:
    <<: *fast_physics
    variations: train
    obs_frame: sphere
    observe_material: true
    observe_velocities: true
    action_base: scripted
    residual_scale: 0.05
    residual_after_plan: true
    residual_deadzone: 0.1
  n_envs: 32
  n_steps: 128
  n_timesteps: 6000000
  target_kl: 0.03
  learning_rate: !!float 5e-5
  # Small exploration noise for residuals on the plan (log std -2.5: an action std of 0.082).
  policy_kwargs: &residual_policy "dict(log_std_init=-2.5, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
  update_threads: 2
  time_limit: 30
  eval_freq: 131072
  save_freq: 524288

# -- ClothDrag-v2 ------------------------------------------------------------------------------------

# The v2 id: v0's block with a larger batch (the fast physics makes rollouts cheaper, so the update
# is a larger share of the wall time: 4 epochs of 1 024-sample minibatches).
ClothDrag-v2: &v2
  <<: *cloth
  batch_size: 1024
  n_epochs: 4

# The benchmark's protocol (issue 44): every learner trains 2 M env-steps per seed on the 500
# training scenes (SoftGym's reduced-state budget; wall time and the machine are reported next to
# it, not used as the rule), is evaluated during training on the validation scenes (a third seed
# stream) and at the end once on the 100 held-out test scenes (heldout).
ClothDrag-v2-from-scratch: &v2_protocol
  <<: *v2
  env: ClothDrag-v2
  env_kwargs: &v2_scenes
    variations: train
    obs_frame: sphere
  eval_env_kwargs:
    variations: validation
  n_timesteps: !!float 2e6
  eval_freq: 65536
  eval_episodes: 20
  save_freq: 262144
  heldout: test

# What `python -m agents.train_ppo` trains with no flags (common.TRAIN_RECIPE): residual PPO on
# the v2 plan, at the protocol's budget.
ClothDrag-v2-benchmark:
  <<: *v2_protocol
  env_kwargs:
    <<: *v2_scenes
    action_base: scripted
    residual_scale: 0.05
  # Small exploration noise and residuals: v1's cloth tears above 15 % strain. Gaussian residuals
  # of std 0.082 on the plan tore 14 of 32 training episodes at residual_scale 0.1 and 2 of 32 at
  # 0.05 (the plan alone: 0); at log_std -1.0 most first episodes were destroyed within 2-7 steps.
  policy_kwargs: *residual_policy
  learning_rate: !!float 1e-4
  target_kl: 0.03

# The planner as a teacher (issue 44): residual PPO whose start policy is the behaviour clone of the
# CEM planner's episodes on training scenes (agents/teacher.py; the planner's paths stay within 0.3 m
# of the plan's per axis, so residual_scale 0.3 replays them exactly), with DART copies (each
# episode replayed 4 more times with 2 cm of smooth noise on the handle, labelled back towards the
# planner's path), fine-tuned with smooth exploration (gSDE: docs/results/noise_probe_v2.md, white
# noise of 1.5 cm tore 25 of 32 episodes, gSDE 5-12 of 32) and a decaying behaviour-cloning term.
ClothDrag-v2-teacher: &v2_teacher
  <<: *v2_protocol
  env_kwargs:
    <<: *v2_scenes
    action_base: scripted
    residual_scale: 0.3
  teacher: runs/planner_train/train_*.npz
  teacher_copies: 4
  teacher_noise: 0.02
  bc_epochs: 60
  bc_weight: 1.0
  bc_decay: 0.99
  use_sde: true
  sde_sample_freq: -1
  policy_kwargs: "dict(log_std_init=-6.0, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
  learning_rate: !!float 3e-5
  target_kl: 0.02
  eval_freq: 131072
