# rl-baselines3-zoo layout, written by gfm-env benchmark: a2c on gfm_env/DroopTuningRandom-v3, the best of 8 configurations (successive halving to 2,400 training events; validation cost 26.48).
gfm_env/DroopTuningRandom-v3:
  n_timesteps: 5000
  policy: MlpPolicy
  n_envs: 16
  n_steps: 16
  gamma: 0.9
  learning_rate: 0.00042743981616939005
  policy_kwargs: dict(net_arch=[256, 256])
