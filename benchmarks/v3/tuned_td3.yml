# rl-baselines3-zoo layout, written by gfm-env benchmark: td3 on gfm_env/DroopTuningRandom-v3, the best of 8 configurations (successive halving to 2,400 training events; validation cost 17.44).
gfm_env/DroopTuningRandom-v3:
  n_timesteps: 5000
  policy: MlpPolicy
  n_envs: 16
  learning_rate: 0.004231949517477536
  buffer_size: 50000
  learning_starts: 240
  batch_size: 64
  gamma: 0.9
  train_freq: 1
  gradient_steps: 8
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: dict(net_arch=[256, 256])
