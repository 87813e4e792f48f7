# TD3 hyperparameters, one entry per environment id (rl-baselines3-zoo's layout).
#
# Keys as in sac.yml: rl-zoo's n_timesteps, policy, n_envs, frame_stack, normalize and
# env_kwargs; every other key is a keyword argument of stable_baselines3.TD3, except the
# residual practice keys of agents/residual.py (residual_zero_init; residual_init_std = std
# of TD3's Gaussian action noise, in units of the normalised action; warmup,
# warmup_noise_std). Mappings are YAML (nothing is eval'd).

QuadResidualBenchmark-v0: &residual
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  n_envs: 4
  env_kwargs:   # the reward and authority of sac.yml's entry (see the comments there)
    residual_scale: [10, 10, 10, 0, 0, 0]
    smoothness_scale: [10, 10, 10, 1000000, 1000000, 1000000]
    reward_weights: {alive: 0.0, position: 60.0, attitude: 15.0, smoothness: 0.05, effort: 0.03}
  frame_stack: 2
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: !!float 5e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.9
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  policy_kwargs: {net_arch: [64, 64]}
  residual_zero_init: true
  residual_init_std: 0.05
  warmup: zero
  warmup_noise_std: 0.05

QuadTrackingResidual-v0:
  <<: *residual

QuadTracking-v0:
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  n_envs: 4
  frame_stack: 2
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: !!float 5e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.98
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  policy_kwargs: {net_arch: [64, 64]}
  residual_zero_init: false
  residual_init_std: 0.1
  warmup: uniform

Pendulum-v1:
  n_timesteps: 20000
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  learning_starts: 1000
  policy_kwargs: {net_arch: [64, 64]}
  residual_zero_init: false
  residual_init_std: 0.1
  warmup: uniform

default:
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  policy_kwargs: {net_arch: [64, 64]}
