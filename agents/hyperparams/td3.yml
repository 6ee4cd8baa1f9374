# rl-zoo3 format (see sac.yml for the keys).  `python train.py --algo td3`
TorsioRide-v0: &recipe
  n_timesteps: !!float 4e5
  policy: 'MlpPolicy'
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {obs_mode: sensors}
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 10000
  gamma: 0.95
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  noise_type: 'normal'
  noise_std: 0.2
  policy_kwargs: "dict(net_arch=[256, 256])"
  frame_stack: 1  # >1: stack the last k (normalised) observations (VecFrameStack)
  env_wrapper:  # agent output = log(Ct / Ct_nominal) scaled to ct_range; 0 = passive
    - torsioride_env.wrappers.LogRatioAction
# the same recipe under the benchmark's task ids (rl-zoo3: --env TorsioRide-Front-v0 ...)
TorsioRide-Both-v0: *recipe
TorsioRide-Front-v0: *recipe
TorsioRide-Rear-v0: *recipe
# train.py's periodic validation (rl-zoo3 never reads this section: it is not an env id;
# it takes the same settings from its --eval-freq / --eval-episodes flags)
train.py:
  eval_freq: 40000
  n_eval_episodes: 4
