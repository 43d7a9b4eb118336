# SAC on BookPlace-v0, beside PPO (docs/rl-baseline.md), read by examples/sb3_ppo.py --algo sac.
#
# The layout is rl-baselines3-zoo's (see ppo.yml); env_kwargs are what rl_zoo3 takes from
# --env-kwargs.
BookPlace-v0:
  policy: MlpPolicy
  n_envs: 1
  n_timesteps: 30000
  gamma: 0.0  # one-step episodes: the critic learns the reward itself
  learning_rate: 0.0003
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs:
    net_arch: [128, 128]
  env_wrapper:
    - gymnasium.wrappers.RescaleObservation: {min_obs: -1.0, max_obs: 1.0}
  env_kwargs:
    action_mode: residual
    reward_mode: improvement
    delta_scale: [2.0, 0.5, 0.02]
    instance_pool: 1500
