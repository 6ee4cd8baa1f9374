# From-scratch agent by evolution strategies within a budget of 1M env steps
# (agents/learning/es.py; es.yml's policy and method, shorter episodes, fewer pairs, a larger step):
#   python train.py --algo es --axle both --hyperparams agents/hyperparams/es/es_1m.yml
# Found by a small search on both axles, seed 0, validation terrains 20000-20015 (A(8) change
# against passive of the final policy; docs/training.md): P=16 pairs, 2 s episodes,
# learning rate 0.01: -11.9 %; 0.02: -16.5 %; 0.04: -20.4 %; 0.08: -21.5 % (this file); P=32, 5 s,
# 0.02: -12.4 %; P=16, 3 s, 0.04: -20.1 %; 1 s episodes (P=8 or 16, 0.02): -5.7 %, -5.3 %.
# Settings (agents/learning/es.py, module docstring):
#   n_timesteps     env steps in all (every vehicle's control steps; iterations = n_timesteps / (2 population x episode steps))
#   population      P direction pairs per iteration: 2P vehicles, pair i on one training terrain
#   sigma           exploration std of theta = (W, b) (normalised features: sigma is the std of z from b)
#   w_scale         the W part of a direction is scaled by this (W has F times more entries than b)
#   learning_rate   Adam step on the normalised ES gradient
#   episode_s       training episode length, s (after the env's 5 s passive pre-roll)
#   taus            low-pass filters of the observation, s
#   eval_every      iterations between validations (20 000 + k: the train.py section's n_eval_episodes terrains, 30 s each)
#   norm_episodes   vehicles of the passive rollout that fixes the feature normalisation
TorsioRide-v0:
  n_timesteps: !!float 1e6   # 156 iterations x 32 vehicles x 200 steps (998 400)
  population: 16
  sigma: 0.05
  w_scale: 0.3
  learning_rate: 0.08
  episode_s: 2.0
  taus: [0.05, 0.3, 1.0]
  eval_every: 20
  norm_episodes: 16
  env_kwargs: {obs_mode: sensors}
# train.py's validation (as in the SB3 recipes)
train.py:
  n_eval_episodes: 16
