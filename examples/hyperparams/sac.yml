# SAC on BookPlace-v0, beside PPO (docs/rl-baseline.md), read by examples/sb3_ppo.py --algo sac.
#
# The layout is rl-baselines3-zoo's (see ppo.yml); env_kwargs are what rl_zoo3 takes from
# --env-kwargs. Tried on the 2-core machine (docs/rl-baseline.md): SB3's defaults (uniform random
# actions for 1000 steps, ent_coef auto from 1.0) fell to 95 % verified on the validation episodes
# by 9000 steps; these settings keep the exploration small and start learning from the policy's own
# placements, and still end below the zero action (194 / 200 verified).
BookPlace-v0:
  policy: MlpPolicy
  n_envs: 1
  n_timesteps: 30000
  gamma: 0.0  # one-step episodes: the critic learns the reward itself
  learning_rate: 0.0001
  buffer_size: 100000
  batch_size: 256
  learning_starts: 256  # from the policy's own (small) exploration, not 1000 uniform actions
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.001  # start the temperature low: rewards are of order 0.01-1 (1000 px² units)
  use_sde: true  # state-dependent exploration with a small initial spread, as PPO's log_std_init
  policy_kwargs:
    log_std_init: -3.0
    net_arch: [128, 128]
  env_wrapper:
    - gymnasium.wrappers.RescaleObservation: {min_obs: -1.0, max_obs: 1.0}
  env_kwargs:
    action_mode: residual
    reward_mode: improvement
    delta_scale: [2.0, 0.5, 0.02]
    instance_pool: 1500
