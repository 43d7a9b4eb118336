# PPO on BookPlace-v0: the published baseline (docs/rl-baseline.md), read by examples/sb3_ppo.py.
#
# The layout is rl-baselines3-zoo's (one entry per env id: policy, n_envs, n_timesteps, env_wrapper,
# policy_kwargs as a dict, the algorithm's keywords), plus env_kwargs, which rl_zoo3 takes from its
# --env-kwargs flag instead. Every value is plain YAML: the env accepts tuples and dicts.
BookPlace-v0:
  policy: MlpPolicy
  n_envs: 2
  n_timesteps: 100000
  # a one-step contextual bandit: no bootstrapping, the advantage is the reward minus the value
  gamma: 0.0
  gae_lambda: 1.0
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.0003
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs:
    # a small initial spread: exploration of ±0.14 action units (0.3 px in x) keeps the
    # residual's placements verified while the agent learns
    log_std_init: -2.0
    net_arch: {pi: [128, 128], vf: [128, 128]}
  env_wrapper:
    # Θ and the base placement are px and rad of order 100: rescale the observation box to [-1, 1]
    - gymnasium.wrappers.RescaleObservation: {min_obs: -1.0, max_obs: 1.0}
  env_kwargs:
    action_mode: residual
    reward_mode: improvement
    delta_scale: [2.0, 0.5, 0.02]  # px, px, rad per action unit (bookshelf_env.RESIDUAL_SCALE)
    instance_pool: 1500  # training seeds 0..1499, generated once and shared by the n_envs copies
