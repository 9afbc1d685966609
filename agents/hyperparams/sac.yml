# rl-baselines3-zoo layout: one entry per registered id (python -m rl_zoo3.train -conf this file
# --gym-packages gfm_env reads it unchanged; so does gfm-env train). One timestep = one disturbance event.
gfm_env/DroopTuning-v0: &sac
  n_timesteps: 10000
  policy: 'MlpPolicy'
  n_envs: 16
  learning_rate: 1.0e-3
  buffer_size: 50000
  learning_starts: 240
  batch_size: 128
  gamma: 0.9
  train_freq: 1
  gradient_steps: 4    # per vector step (16 events)
  policy_kwargs: "dict(net_arch=[64, 64])"
gfm_env/DroopTuningSwitching-v0: *sac
gfm_env/DroopTuningRandom-v0: *sac
gfm_env/DroopTuningMIMO-v0: *sac
gfm_env/DroopTuning-v1: *sac
gfm_env/DroopTuningSwitching-v1: *sac
gfm_env/DroopTuningRandom-v1: *sac
gfm_env/DroopTuningMIMO-v1: *sac
gfm_env/DroopTuningLocal-v1: *sac
gfm_env/DroopTuningZonal-v1: *sac
gfm_env/DroopTuningPQ-v1: *sac
gfm_env/DroopTuning-v2: *sac
gfm_env/DroopTuningSwitching-v2: *sac
gfm_env/DroopTuningRandom-v2: *sac
gfm_env/DroopTuningMIMO-v2: *sac
gfm_env/DroopTuningLocal-v2: *sac
gfm_env/DroopTuningZonal-v2: *sac
gfm_env/DroopTuningPQ-v2: *sac
gfm_env/DroopTuning-v3: *sac
gfm_env/DroopTuningSwitching-v3: *sac
gfm_env/DroopTuningRandom-v3: *sac
gfm_env/DroopTuningMIMO-v3: *sac
gfm_env/DroopTuningLocal-v3: *sac
gfm_env/DroopTuningZonal-v3: *sac
gfm_env/DroopTuningPQ-v3: *sac
