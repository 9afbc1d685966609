# rl-baselines3-zoo layout: one entry per registered id (python -m rl_zoo3.train -conf this file
# --gym-packages gfm_env reads it unchanged; so does gfm-env train). One timestep = one disturbance event.
gfm_env/DroopTuning-v0: &td3
  n_timesteps: 10000
  policy: 'MlpPolicy'
  n_envs: 16
  learning_rate: 1.0e-3
  buffer_size: 50000
  learning_starts: 240
  batch_size: 128
  gamma: 0.9
  train_freq: 1
  gradient_steps: 4
  noise_type: 'normal'
  noise_std: 0.2
  policy_kwargs: "dict(net_arch=[64, 64])"
gfm_env/DroopTuningSwitching-v0: *td3
gfm_env/DroopTuningRandom-v0: *td3
gfm_env/DroopTuningMIMO-v0: *td3
gfm_env/DroopTuning-v1: *td3
gfm_env/DroopTuningSwitching-v1: *td3
gfm_env/DroopTuningRandom-v1: *td3
gfm_env/DroopTuningMIMO-v1: *td3
gfm_env/DroopTuningLocal-v1: *td3
gfm_env/DroopTuningZonal-v1: *td3
gfm_env/DroopTuningPQ-v1: *td3
gfm_env/DroopTuning-v2: *td3
gfm_env/DroopTuningSwitching-v2: *td3
gfm_env/DroopTuningRandom-v2: *td3
gfm_env/DroopTuningMIMO-v2: *td3
gfm_env/DroopTuningLocal-v2: *td3
gfm_env/DroopTuningZonal-v2: *td3
gfm_env/DroopTuningPQ-v2: *td3
