# rl-baselines3-zoo layout: one entry per registered id (python -m rl_zoo3.train -conf this file
# --gym-packages gfm_env reads it unchanged; so does gfm-env train). One timestep = one disturbance event.
gfm_env/DroopTuning-v0: &a2c
  n_timesteps: 20000
  policy: 'MlpPolicy'
  n_envs: 16
  n_steps: 10
  gamma: 0.9
  learning_rate: 7.0e-4
  policy_kwargs: "dict(net_arch=[64, 64])"
gfm_env/DroopTuningSwitching-v0: *a2c
gfm_env/DroopTuningRandom-v0: *a2c
gfm_env/DroopTuningMIMO-v0: *a2c
gfm_env/DroopTuning-v1: *a2c
gfm_env/DroopTuningSwitching-v1: *a2c
gfm_env/DroopTuningRandom-v1: *a2c
gfm_env/DroopTuningMIMO-v1: *a2c
gfm_env/DroopTuningLocal-v1: *a2c
gfm_env/DroopTuningZonal-v1: *a2c
gfm_env/DroopTuningPQ-v1: *a2c
gfm_env/DroopTuning-v2: *a2c
gfm_env/DroopTuningSwitching-v2: *a2c
gfm_env/DroopTuningRandom-v2: *a2c
gfm_env/DroopTuningMIMO-v2: *a2c
gfm_env/DroopTuningLocal-v2: *a2c
gfm_env/DroopTuningZonal-v2: *a2c
gfm_env/DroopTuningPQ-v2: *a2c
gfm_env/DroopTuning-v3: *a2c
gfm_env/DroopTuningSwitching-v3: *a2c
gfm_env/DroopTuningRandom-v3: *a2c
gfm_env/DroopTuningMIMO-v3: *a2c
gfm_env/DroopTuningLocal-v3: *a2c
gfm_env/DroopTuningZonal-v3: *a2c
gfm_env/DroopTuningPQ-v3: *a2c
