# rl-zoo3 format (see sac.yml for the keys).  `python train.py --algo ppo`
# PPO is cheap per step but sample-hungry: a larger budget for the same wall time.
TorsioRide-v0: &recipe
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  n_envs: 32
  normalize: {norm_obs: true, norm_reward: true}
  env_kwargs: {obs_mode: sensors}
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.95
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  use_sde: True
  sde_sample_freq: 4
  policy_kwargs: "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[128, 128], vf=[128, 128]))"
  env_wrapper:  # agent output = log(Ct / Ct_nominal) scaled to ct_range; 0 = passive
    - torsioride_env.wrappers.LogRatioAction
# the same recipe under the benchmark's task ids (rl-zoo3: --env TorsioRide-Front-v0 ...)
TorsioRide-Both-v0: *recipe
TorsioRide-Front-v0: *recipe
TorsioRide-Rear-v0: *recipe
# train.py's periodic validation (rl-zoo3 never reads this section: it is not an env id;
# it takes the same settings from its --eval-freq / --eval-episodes flags)
train.py:
  eval_freq: 100000
  n_eval_episodes: 4
