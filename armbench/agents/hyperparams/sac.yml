# SAC hyperparameters (rl-baselines3-zoo format). Start: rl-zoo's Pendulum-v1 entry; changed
# after the variants in armbench/agents/TUNING.md: observation and reward normalisation, 8
# parallel envs on the native vector env, lr 3e-4, tau 0.005, gamma 0.98, no gSDE, 2 gradient
# steps per 8 env steps (the critic updates dominate the wall time on 2 cores), [64, 64].

armbench/BhadraUpright-v0:
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_envs: 8
  policy: 'MlpPolicy'
  n_timesteps: !!float 1.5e+06
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 2
  use_sde: false
  policy_kwargs: "dict(net_arch=[64, 64])"

armbench/KhanTracking-v0:
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_envs: 8
  policy: 'MlpPolicy'
  n_timesteps: !!float 1.5e+06
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 2
  use_sde: false
  policy_kwargs: "dict(net_arch=[64, 64])"

armbench/MarquesStable-v0:
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_envs: 8
  policy: 'MlpPolicy'
  n_timesteps: !!float 800000
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 2
  use_sde: false
  policy_kwargs: "dict(net_arch=[64, 64])"

armbench/MarquesInverted-v0:
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_envs: 8
  policy: 'MlpPolicy'
  n_timesteps: !!float 800000
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 2
  use_sde: false
  policy_kwargs: "dict(net_arch=[64, 64])"

# v2 agents: the -v1 ids (the benchmark score as reward: tracking, effort and input rate),
# trained with domain randomisation over the task's documented ranges (armbench train's
# defaults). The v0 recipe above; see TUNING.md for what was changed and measured.
armbench/BhadraUpright-v1: &sac_v2
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_envs: 8
  policy: 'MlpPolicy'
  n_timesteps: !!float 1.5e+06
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 2
  use_sde: false
  policy_kwargs: "dict(net_arch=[64, 64])"

armbench/KhanTracking-v1: *sac_v2

armbench/MarquesStable-v1:
  <<: *sac_v2
  n_timesteps: !!float 800000

armbench/MarquesInverted-v1:
  <<: *sac_v2
  n_timesteps: !!float 800000
