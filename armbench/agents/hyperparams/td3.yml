# TD3 hyperparameters (rl-baselines3-zoo format). Start: rl-zoo's Pendulum-v1 (gamma 0.98,
# normal action noise 0.1, lr 1e-3, net [400, 300]); changed: a smaller net, 8 parallel envs,
# observation normalisation, gamma 0.99.
armbench/BhadraUpright-v0: &td3_bhadraupright
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_envs: 8
  policy: 'MlpPolicy'
  n_timesteps: !!float 2e5
  gamma: 0.99
  buffer_size: 300000
  learning_starts: 5000
  noise_type: 'normal'
  noise_std: 0.1
  gradient_steps: 8
  train_freq: 1
  learning_rate: !!float 1e-3
  policy_kwargs: "dict(net_arch=[64, 64])"

armbench/KhanTracking-v0: &td3_khantracking
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_envs: 8
  policy: 'MlpPolicy'
  n_timesteps: !!float 2e5
  gamma: 0.99
  buffer_size: 300000
  learning_starts: 5000
  noise_type: 'normal'
  noise_std: 0.1
  gradient_steps: 8
  train_freq: 1
  learning_rate: !!float 1e-3
  policy_kwargs: "dict(net_arch=[64, 64])"

armbench/MarquesStable-v0: &td3_marquesstable
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_envs: 8
  policy: 'MlpPolicy'
  n_timesteps: !!float 2e5
  gamma: 0.99
  buffer_size: 300000
  learning_starts: 5000
  noise_type: 'normal'
  noise_std: 0.1
  gradient_steps: 8
  train_freq: 1
  learning_rate: !!float 1e-3
  policy_kwargs: "dict(net_arch=[64, 64])"

armbench/MarquesInverted-v0: &td3_marquesinverted
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_envs: 8
  policy: 'MlpPolicy'
  n_timesteps: !!float 2e5
  gamma: 0.99
  buffer_size: 300000
  learning_starts: 5000
  noise_type: 'normal'
  noise_std: 0.1
  gradient_steps: 8
  train_freq: 1
  learning_rate: !!float 1e-3
  policy_kwargs: "dict(net_arch=[64, 64])"

# the -v1 ids (the benchmark score as reward): the same hyperparameters
armbench/BhadraUpright-v1: *td3_bhadraupright
armbench/KhanTracking-v1: *td3_khantracking
armbench/MarquesInverted-v1: *td3_marquesinverted
armbench/MarquesStable-v1: *td3_marquesstable
