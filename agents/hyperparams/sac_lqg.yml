# rl-zoo3 format (agents/learning/recipes.py), top-level key = environment id.  Read unchanged by
#   python train.py --algo sac --hyperparams agents/hyperparams/sac_lqg.yml
#   python -m rl_zoo3.train --algo sac --env TorsioRide-v0 --gym-packages torsioride_env -conf agents/hyperparams/sac_lqg.yml
# Keys besides SB3's constructor arguments (rl-zoo3's): n_timesteps (default budget), n_envs
# (vehicles stepped together; train.py: in the native vector env), frame_stack, normalize
# (VecNormalize kwargs), env_kwargs (TorsioRide-v0 kwargs), env_wrapper (the action wrapper,
# torsioride_env.wrappers), callback (agents.learning.callbacks).  The "train.py" section at the end:
# train.py's periodic validation, eval_freq (env steps, all vehicles counted) and n_eval_episodes
# (validation terrains); rl-zoo3 takes these from --eval-freq / --eval-episodes instead.
# Budget: measured on 2 cores, see docs/agents.md (steps/s) -> n_timesteps fits in 30 min.
TorsioRide-v0: &recipe
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {obs_mode: sensors}
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 10000
  gamma: 0.98
  tau: 0.01
  train_freq: 1
  gradient_steps: 2
  ent_coef: 'auto'
  use_sde: False
  policy_kwargs: "dict(net_arch=[256, 256], log_std_init=-2)"
  frame_stack: 1  # >1: stack the last k (normalised) observations (VecFrameStack)
  # residual policy learning over lqg (the clipped-optimal LQR law on the Kalman filter's estimate,
  # the best classic law of the sensors track): agent output 0 = the law itself, +-1 = x/ 10**0.5 its damping (torsioride_env.wrappers.ResidualAction)
  env_wrapper:  # residual over a classic law: agent output 0 = the law itself (torsioride_env.wrappers)
    - torsioride_env.wrappers.ResidualAction: {base: lqg}
# the same recipe under the benchmark's task ids (rl-zoo3: --env TorsioRide-Front-v0 ...)
TorsioRide-Both-v0: *recipe
TorsioRide-Front-v0: *recipe
TorsioRide-Rear-v0: *recipe
# train.py's periodic validation (rl-zoo3 never reads this section: it is not an env id;
# it takes the same settings from its --eval-freq / --eval-episodes flags)
train.py:
  eval_freq: 40000
  n_eval_episodes: 4
