# rl-baselines3-zoo layout, written by gfm-env benchmark: sac on gfm_env/DroopTuningRandom-v3, the best of 8 configurations (successive halving to 2,400 training events; validation cost 26.21).
gfm_env/DroopTuningRandom-v3:
  n_timesteps: 5000
  policy: MlpPolicy
  n_envs: 16
  learning_rate: 0.007415575271957049
  buffer_size: 50000
  learning_starts: 240
  batch_size: 64
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  policy_kwargs: dict(net_arch=[64, 64])
