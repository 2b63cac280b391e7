# RLlib PPO (new API stack) hyperparameters. Read by agents/train_rllib.py.
#   training: keyword arguments of PPOConfig.training()
#   model:    fields of ray.rllib.core.rl_module.default_model_config.DefaultModelConfig, plus
#             log_std_init (with free_log_std: true, the free log std's start value, as SB3's)
# Two kinds of entries, as in ppo.yml: keyed by an env id (`--env ID`: hyperparameters only), and
# named recipes (`--recipe NAME`), which also name their run: env, env_kwargs, eval_env_kwargs (the
# final evaluation's overrides), heldout (the scene set of the table written at the end) and
# total_timesteps (the env-step budget; --total-timesteps wins). With no --env and no --recipe,
# train_rllib trains ClothDrag-v2-benchmark (common.TRAIN_RECIPE, train_ppo's default too).
# The values mirror agents/hyperparams/ppo.yml (SB3) where the two libraries have the same knob.

# Stand-in used by the tests (small and quick to learn).
Pendulum-v1:
  training:
    train_batch_size_per_learner: 512
    minibatch_size: 128
    num_epochs: 5
    lr: !!float 1e-3
    gamma: 0.9
    lambda_: 0.95
    vf_clip_param: 10000.0
  model:
    fcnet_hiddens: [64, 64]

ClothDrag-v0:
  training: &v0_training
    train_batch_size_per_learner: 2048
    minibatch_size: 256
    num_epochs: 10
    lr: !!float 3e-4
    gamma: 0.98
    lambda_: 0.95
    clip_param: 0.2
    # Returns reach ~100 (drape reward ≤ 1 per step, 150 steps): RLlib's default value-loss clip
    # of 10 would cap the critic's error signal, so it is opened up.
    vf_clip_param: 10000.0
    entropy_coeff: 0.0
    grad_clip: 0.5
  model:
    fcnet_hiddens: [256, 256]
    vf_share_layers: false

# v2's benchmark: the task and protocol of ppo.yml's ClothDrag-v2-benchmark (residual PPO on the v2
# plan, the 500 training scenes, 2 M env-steps, no time limit; the final policy is evaluated on the
# validation scenes and once on every held-out test scene). The batch is SB3's 16 envs × 256 steps,
# in 4 epochs of 1 024-sample minibatches.
ClothDrag-v2-benchmark:
  env: ClothDrag-v2
  env_kwargs:
    variations: train
    obs_frame: sphere
    action_base: scripted
    residual_scale: 0.05
  eval_env_kwargs:
    variations: validation
  heldout: test
  total_timesteps: 2000000
  training:
    <<: *v0_training
    train_batch_size_per_learner: 4096
    minibatch_size: 1024
    num_epochs: 4
    lr: !!float 1e-4
    gamma: 0.999
    # SB3's value-loss weight (vf_coef 0.5; RLlib's default is 1.0).
    vf_loss_coeff: 0.5
    # SB3 stops an update's epochs past target_kl 0.03; RLlib has no early stop, only an adaptive KL
    # penalty, which aims at the same KL.
    kl_target: 0.03
  model:
    fcnet_hiddens: [256, 256]
    fcnet_activation: tanh  # SB3's MlpPolicy
    vf_share_layers: false
    # A state-independent log std starting at -2.5 (an action std of 0.082), SB3's log_std_init: at
    # RLlib's start value 0, residuals tear v1's cloth (see ppo.yml's ClothDrag-v2-benchmark).
    free_log_std: true
    log_std_init: -2.5
