# PPO hyperparameters per armbench task, in the format rl-baselines3-zoo reads
# (rl_zoo3 train --gym-packages armbench --algo ppo --env <id> --conf-file <this file>).
# Start: rl-zoo's tuned Pendulum-v1 values (gSDE, gamma 0.9, 1024-step rollouts, lr 1e-3);
# changed for these tasks: many parallel envs on the native vector env (64), longer horizons
# (gamma 0.99: the tasks run 5-6 s), smaller lr, log_std_init -2 (precise regulation).
# What was tried is recorded in armbench/agents/TUNING.md.
armbench/BhadraUpright-v0:
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_envs: 64
  policy: 'MlpPolicy'
  n_timesteps: !!float 1e7
  n_steps: 128
  batch_size: 2048
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 5
  learning_rate: !!float 1e-4
  target_kl: 0.02
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: 4
  policy_kwargs: "dict(log_std_init=-2, net_arch=[64, 64])"

armbench/KhanTracking-v0:
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_envs: 64
  policy: 'MlpPolicy'
  n_timesteps: !!float 1e7
  n_steps: 128
  batch_size: 2048
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 5
  learning_rate: !!float 1e-4
  target_kl: 0.02
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: 4
  policy_kwargs: "dict(log_std_init=-2, net_arch=[64, 64])"

armbench/MarquesStable-v0:
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_envs: 64
  policy: 'MlpPolicy'
  n_timesteps: !!float 1e7
  n_steps: 128
  batch_size: 2048
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 5
  learning_rate: !!float 1e-4
  target_kl: 0.02
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: 4
  policy_kwargs: "dict(log_std_init=-2, net_arch=[64, 64])"

armbench/MarquesInverted-v0:
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_envs: 64
  policy: 'MlpPolicy'
  n_timesteps: !!float 1e7
  n_steps: 128
  batch_size: 2048
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 5
  learning_rate: !!float 1e-4
  target_kl: 0.02
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: 4
  policy_kwargs: "dict(log_std_init=-2, net_arch=[64, 64])"

# v2 agents: the -v1 ids (the benchmark score as reward), trained with domain randomisation
# over the task's documented ranges (armbench train's defaults). The v0 recipe above, 2e7 steps.
armbench/BhadraUpright-v1: &ppo_v2
  normalize: "dict(norm_obs=True, norm_reward=True)"
  n_envs: 64
  policy: 'MlpPolicy'
  n_timesteps: !!float 2e7
  n_steps: 128
  batch_size: 2048
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 5
  learning_rate: !!float 1e-4
  target_kl: 0.02
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: 4
  policy_kwargs: "dict(log_std_init=-2, net_arch=[64, 64])"

armbench/KhanTracking-v1: *ppo_v2
armbench/MarquesStable-v1: *ppo_v2
armbench/MarquesInverted-v1: *ppo_v2
