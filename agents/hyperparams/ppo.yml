# PPO hyperparameters, one entry per environment id (rl-baselines3-zoo's layout).
#
# Keys as in sac.yml: rl-zoo's n_timesteps, policy, n_envs, frame_stack, normalize and
# env_kwargs; every other key is a keyword argument of stable_baselines3.PPO, except the
# residual practice keys of agents/residual.py (residual_zero_init; residual_init_std =
# initial std of the Gaussian policy; warm-up does not apply to PPO). Mappings are YAML.

QuadResidualBenchmark-v0: &residual
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  n_envs: 8
  env_kwargs:   # the reward and authority of sac.yml's entry (see the comments there)
    residual_scale: [10, 10, 10, 0, 0, 0]
    smoothness_scale: [10, 10, 10, 1000000, 1000000, 1000000]
    reward_weights: {alive: 0.0, position: 60.0, attitude: 15.0, smoothness: 0.05, effort: 0.03}
  frame_stack: 2
  normalize: {norm_obs: true, norm_reward: false}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.9
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64]}
  residual_zero_init: true
  residual_init_std: 0.05

QuadTrackingResidual-v0:
  <<: *residual

QuadTracking-v0:
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  n_envs: 8
  frame_stack: 2
  normalize: {norm_obs: true, norm_reward: false}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64]}
  residual_zero_init: false
  residual_init_std: 0.5

Pendulum-v1:
  n_timesteps: 20000
  policy: MlpPolicy
  n_envs: 4
  n_steps: 1024
  gae_lambda: 0.95
  gamma: 0.9
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 1e-3
  clip_range: 0.2
  policy_kwargs: {net_arch: [64, 64]}
  residual_zero_init: false
  residual_init_std: null

default:
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  policy_kwargs: {net_arch: [64, 64]}
