gfm_env/DroopTuningSwitching-v0: &a2c
  n_envs: 16
  policy: MlpPolicy
  n_steps: 10
  gamma: 0.9
  learning_rate: 7.0e-4
  policy_kwargs: "dict(net_arch=[64, 64])"
gfm_env/DroopTuningRandom-v0: *a2c
gfm_env/DroopTuning-v0: *a2c
