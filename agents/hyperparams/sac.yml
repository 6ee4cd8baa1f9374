# rl-zoo3 format (agents/learning/recipes.py), top-level key = environment id: the default recipe of
#   python train.py --axle both            (--algo sac, --hyperparams agents/hyperparams/sac.yml)
#   python -m rl_zoo3.train --algo sac --env TorsioRide-v0 --gym-packages torsioride_env -conf agents/hyperparams/sac.yml
# Keys besides SB3's constructor arguments (rl-zoo3's): n_timesteps (default budget), n_envs
# (vehicles stepped together; train.py: in the native vector env), frame_stack, normalize
# (VecNormalize kwargs), env_kwargs (TorsioRide-v0 kwargs), env_wrapper (the action wrapper,
# torsioride_env.wrappers), callback (agents.learning.callbacks).  The "train.py" section at the end:
# train.py's periodic validation, eval_freq (env steps, all vehicles counted) and n_eval_episodes
# (validation terrains); rl-zoo3 takes these from --eval-freq / --eval-episodes instead.
# Every shipped file is on the realistic sensors track (TorsioRide-v0's default), the track
# rl-zoo3 2.9.2 also gives its evaluation env (docs/agents.md, "rl-zoo3"); the oracle-state
# recipes of the earlier agents are in oracle/.
#
# Residual SAC over lqg (the clipped-optimal LQR law fed by the Kalman filter of torsioride_env.control.observer:
# the best classic law of the sensors track on every axle set-up), started *at* the law and
# moved slowly (docs/agents.md, "Pretrained agents"):
#   InitActorOutput zero_mean  the actor's mean layer starts at 0, i.e. the deterministic policy is the law itself;
#   InitActorOutput log_std    exploration std exp(-3) = 0.05 in the agent output from the start (SB3's
#                              policy_kwargs log_std_init only acts with gSDE);
#   ResidualAction span        u = +-1 scales the law's damping by 10 ** +-0.25 (default 0.5);
#   ActorStepSize delay        10 000 critic-only gradient steps (40k env steps) before the actor moves;
#   ActorStepSize scale        actor (and entropy-coefficient) learning rate = 0.1 x the critic's.
# The wrapper tells lqg the damping really applied, so its Kalman filter predicts with it;
# observe_base: the policy also sees lqg's action (the last observation entries).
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
    - torsioride_env.wrappers.ResidualAction: {base: lqg, span: 0.25, observe_base: true}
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
