# rl-zoo3 format (agents/learning/recipes.py; keys: see sac.yml).  PPO from scratch on the sensors track with
# the passive-twin reward (torsioride_env.twin: the agent's reward minus that of a passive vehicle
# on the same terrain, for training only; the optimal policy is unchanged and the return's std
# across terrains falls from 63.5 to 2.19).  The settings of the study ("Measured
# before filing": -2.54 % [-2.96, -2.17] against passive after 11.8 min, 34M steps, still
# improving), not yet tuned by tune.py:
#   gamma 0.998, gae_lambda 1.0  a horizon of seconds: a pulse of soft damping pays over the first
#                                0.1 s and costs over 4 s, so a short horizon rewards softness;
#   128 vehicles x 512 steps     65 536 samples per update from the native vector env;
#   log-ratio action             agent output 0 = the passive damping.
#   python train.py --algo ppo --hyperparams agents/hyperparams/ppo_twin.yml
#   python -m rl_zoo3.train --algo ppo --env TorsioRide-v0 --gym-packages torsioride_env -conf agents/hyperparams/ppo_twin.yml
TorsioRide-v0: &recipe
  n_timesteps: !!float 3.4e7
  policy: 'MlpPolicy'
  n_envs: 128
  normalize: {norm_obs: true, norm_reward: true}
  env_kwargs: {obs_mode: sensors}
  n_steps: 512
  batch_size: 8192
  n_epochs: 5
  learning_rate: !!float 1e-4
  gamma: 0.998
  gae_lambda: 1.0
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  frame_stack: 3  # the last 3 (normalised) observations: velocities from accelerations and rates
  policy_kwargs: "dict(log_std_init=-1, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[128, 128]))"
  env_wrapper:  # the passive-twin reward (training only), then the action: log(Ct / Ct_nominal) scaled to ct_range
    - torsioride_env.twin.PassiveTwinReward
    - torsioride_env.wrappers.LogRatioAction
# the same recipe under the benchmark's task ids (rl-zoo3: --env TorsioRide-Front-v0 ...)
TorsioRide-Both-v0: *recipe
TorsioRide-Front-v0: *recipe
TorsioRide-Rear-v0: *recipe
# train.py's periodic validation (rl-zoo3 never reads this section: it is not an env id;
# it takes the same settings from its --eval-freq / --eval-episodes flags)
train.py:
  eval_freq: 2000000
  n_eval_episodes: 8
