# From-scratch agent by evolution strategies (agents/learning/es.py): a linear policy on the sensors
# observation and its low-pass filters, no base law, trained on paired terrains.
#   python train.py --algo es --axle both            (this file is --algo es's default)
# Not an rl-zoo3 file (rl-zoo3 has no ES; its layout is kept: top-level key = env id).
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
  n_timesteps: !!float 1.92e7   # 300 iterations x 64 vehicles x 1000 steps
  population: 32
  sigma: 0.05
  w_scale: 0.3
  learning_rate: 0.01
  episode_s: 10.0
  taus: [0.05, 0.3, 1.0]
  eval_every: 20
  norm_episodes: 16
  env_kwargs: {obs_mode: sensors}
# train.py's validation (as in the SB3 recipes)
train.py:
  n_eval_episodes: 16
