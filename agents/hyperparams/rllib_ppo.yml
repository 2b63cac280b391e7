# RLlib PPO (new API stack) hyperparameters, one entry per env id. Read by agents/train_rllib.py.
#   training: keyword arguments of PPOConfig.training()
#   model:    fields of ray.rllib.core.rl_module.default_model_config.DefaultModelConfig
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
  training:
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
