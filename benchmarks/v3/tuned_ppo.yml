# rl-baselines3-zoo layout, written by gfm-env benchmark: ppo on gfm_env/DroopTuningRandom-v3, the best of 8 configurations (successive halving to 2,400 training events; validation cost 26.68).
gfm_env/DroopTuningRandom-v3:
  n_timesteps: 5000
  policy: MlpPolicy
  n_envs: 16
  n_steps: 60
  batch_size: 60
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.9
  learning_rate: 0.0008741149231878378
  ent_coef: 0.0001
  policy_kwargs: dict(net_arch=[256, 256])
