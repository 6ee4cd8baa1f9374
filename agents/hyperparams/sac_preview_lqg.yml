# rl-zoo3 format (agents/learning/recipes.py): the rear-axle headline (docs/training.md).
#   python train.py --axle rear --hyperparams agents/hyperparams/sac_preview_lqg.yml
# sac.yml's recipe (residual SAC started at its law, critic-only first 40k steps, actor lr 0.1x,
# observing the law's action, sensors track) over preview_lqg instead of lqg: the lqg law plus the
# optimal feedforward of the rear wheels' terrain, previewed from the Kalman filter's own history of
# its front-terrain estimates (torsioride_env/control/preview.py).  The observation is the plain sensors one (no
# preview=True entries): the law's memory holds the past.  Why for rear: with sac.yml three of five
# rear seeds never left lqg (their best validation was the law itself), so its median seed ties lqg.
TorsioRide-v0: &recipe
  n_timesteps: !!float 7e4  # the actor moves from 40k; its best validation checkpoints came at 60k-70k (docs/agents.md)
  policy: 'MlpPolicy'
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {obs_mode: sensors}
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 10000
  gamma: 0.9
  tau: 0.01
  train_freq: 1
  gradient_steps: 2
  ent_coef: !!float 1e-4
  use_sde: False
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], qf=[256, 256]))"
  env_wrapper:  # residual over a classic law: agent output 0 = the law itself (torsioride_env.wrappers)
    - torsioride_env.wrappers.ResidualAction: {base: preview_lqg, span: 0.25, observe_base: true}
  callback:
    - agents.learning.callbacks.InitActorOutput: {zero_mean: true, log_std: -3}
    - agents.learning.callbacks.ActorStepSize: {scale: 0.1, delay: 10000}
# the same recipe under the benchmark's task ids (rl-zoo3: --env TorsioRide-Front-v0 ...)
TorsioRide-Both-v0: *recipe
TorsioRide-Front-v0: *recipe
TorsioRide-Rear-v0: *recipe
# train.py's periodic validation (rl-zoo3 never reads this section: it is not an env id;
# it takes the same settings from its --eval-freq / --eval-episodes flags)
train.py:
  eval_freq: 10000
  n_eval_episodes: 8
