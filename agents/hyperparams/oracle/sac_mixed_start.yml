# ORACLE-TRACK recipe (obs_mode: state) of the earlier shipped agents (agents/pretrained/*_oracle,
# docs/agents.md).  train.py reads it as it is:
#   python train.py --axle front --hyperparams agents/hyperparams/oracle/sac_mixed_start.yml --seed 1 --timesteps 120000
# rl-zoo3 2.9.2 builds its evaluation env with the command line's env kwargs only (rl_zoo3/
# exp_manager.py: eval_env_kwargs is bound before the file's env_kwargs are read), so there it
# needs them again:  --eval-env-kwargs obs_mode:"'state'"  (the files of agents/hyperparams/
# are on the default sensors track and need nothing).
# rl-zoo3 format (see sac.yml for the keys).  Residual SAC over the
# mixed skyhook-ADD law (the best classic law with one axle suspended), started *at* the law and moved slowly (docs/agents.md, "Pretrained agents"):
#   InitActorOutput zero_mean  the actor's mean layer starts at 0, i.e. the deterministic policy is the law itself;
#   InitActorOutput log_std    exploration std exp(-3) = 0.05 in the agent output from the start (SB3's
#                              policy_kwargs log_std_init only acts with gSDE);
#   ResidualAction span        u = +-1 scales the law's damping by 10 ** +-0.25 (default 0.5);
#   ActorStepSize delay        10 000 critic-only gradient steps (40k env steps) before the actor moves;
#   ActorStepSize scale        actor (and entropy-coefficient) learning rate = 0.1 x the critic's.
# The best validation checkpoint comes 20k-30k steps after the actor starts (60k-90k here);
# eval_freq 10000 on 16 validation terrains catches it.
TorsioRide-v0: &recipe
  n_timesteps: !!float 1.6e5
  policy: 'MlpPolicy'
  n_envs: 8
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {obs_mode: state}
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
    - torsioride_env.wrappers.ResidualAction: {base: mixed, span: 0.25}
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
  n_eval_episodes: 16
