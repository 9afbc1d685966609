# rl-baselines3-zoo layout, written by gfm-env benchmark: sac on gfm_env/DroopTuningRandom-v3, the best of 8 configurations (successive halving to 2,400 training events; validation cost 17.28).
gfm_env/DroopTuningRandom-v3:
  n_timesteps: 5000
  policy: MlpPolicy
  n_envs: 16
  learning_rate: 0.0018789852661499496
  buffer_size: 50000
  learning_starts: 240
  batch_size: 128
  gamma: 0.5
  train_freq: 1
  gradient_steps: 2
  policy_kwargs: dict(net_arch=[64, 64])
