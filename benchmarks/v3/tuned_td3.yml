# rl-baselines3-zoo layout, written by gfm-env benchmark: td3 on gfm_env/DroopTuningRandom-v3, the best of 8 configurations (successive halving to 2,400 training events; validation cost 26.81).
gfm_env/DroopTuningRandom-v3:
  n_timesteps: 5000
  policy: MlpPolicy
  n_envs: 16
  learning_rate: 0.0028773528450070835
  buffer_size: 50000
  learning_starts: 240
  batch_size: 128
  gamma: 0.9
  train_freq: 1
  gradient_steps: 4
  noise_type: normal
  noise_std: 0.2
  policy_kwargs: dict(net_arch=[64, 64])
