# rl-baselines3-zoo layout: one entry per registered id (python -m rl_zoo3.train -conf this file
# --gym-packages gfm_env reads it unchanged; so does gfm-env train). One timestep = one disturbance event.
gfm_env/DroopTuning-v0: &ppo
  n_timesteps: 20000
  policy: 'MlpPolicy'
  n_envs: 16
  n_steps: 60          # one 60-event episode per env per rollout
  batch_size: 240
  n_epochs: 10
  gamma: 0.9
  gae_lambda: 0.9
  learning_rate: 3.0e-4
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64])"
gfm_env/DroopTuningSwitching-v0: *ppo
gfm_env/DroopTuningRandom-v0: *ppo
gfm_env/DroopTuningMIMO-v0: *ppo
gfm_env/DroopTuning-v1: *ppo
gfm_env/DroopTuningSwitching-v1: *ppo
gfm_env/DroopTuningRandom-v1: *ppo
gfm_env/DroopTuningMIMO-v1: *ppo
gfm_env/DroopTuningLocal-v1: *ppo
gfm_env/DroopTuningZonal-v1: *ppo
gfm_env/DroopTuningPQ-v1: *ppo
gfm_env/DroopTuning-v2: *ppo
gfm_env/DroopTuningSwitching-v2: *ppo
gfm_env/DroopTuningRandom-v2: *ppo
gfm_env/DroopTuningMIMO-v2: *ppo
gfm_env/DroopTuningLocal-v2: *ppo
gfm_env/DroopTuningZonal-v2: *ppo
gfm_env/DroopTuningPQ-v2: *ppo
gfm_env/DroopTuning-v3: *ppo
gfm_env/DroopTuningSwitching-v3: *ppo
gfm_env/DroopTuningRandom-v3: *ppo
gfm_env/DroopTuningMIMO-v3: *ppo
gfm_env/DroopTuningLocal-v3: *ppo
gfm_env/DroopTuningZonal-v3: *ppo
gfm_env/DroopTuningPQ-v3: *ppo
