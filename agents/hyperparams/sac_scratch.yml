# rl-zoo3 format (agents/learning/recipes.py; keys: see sac.yml).  SAC from scratch on the sensors track:
# no base law, the log-ratio action (agent output 0 = the passive damping, +-1 = Ct_max / Ct_min),
# a long horizon (gamma 0.99: ~1 s, the body modes' periods).  No frame stack: with VecNormalize
# below it, SB3's off-policy algorithms store the unstacked original observation in the replay
# buffer (a shape error in rl-zoo3 2.9.2 / SB3 2.x), so frame_stack > 1 works with PPO only here.  Read unchanged by
#   python train.py --algo sac --hyperparams agents/hyperparams/sac_scratch.yml
#   python -m rl_zoo3.train --algo sac --env TorsioRide-v0 --gym-packages torsioride_env -conf agents/hyperparams/sac_scratch.yml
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
  gamma: 0.99
  tau: 0.01
  train_freq: 1
  gradient_steps: 2
  ent_coef: 'auto'
  use_sde: False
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
