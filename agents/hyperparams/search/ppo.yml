# tune.py search space for PPO (format: agents/learning/search_space.py, docs/tuning.md).  One entry per
# tuned key of agents/hyperparams/ppo.yml; the file's other keys stay as they are.  With the
# file's 32 vehicles, n_steps x 32 is a multiple of every batch_size below.
learning_rate: {type: float, low: 1.0e-5, high: 1.0e-3, log: true}
n_steps: {type: categorical, choices: [64, 128, 256, 512]}
batch_size: {type: categorical, choices: [128, 256, 512, 1024]}
n_epochs: {type: categorical, choices: [5, 10, 20]}
gamma: {type: categorical, choices: [0.9, 0.95, 0.98, 0.99]}
gae_lambda: {type: categorical, choices: [0.8, 0.9, 0.95, 0.98]}
clip_range: {type: categorical, choices: [0.1, 0.2, 0.3]}
ent_coef: {type: float, low: 1.0e-8, high: 1.0e-2, log: true}
policy_kwargs.log_std_init: {type: float, low: -4.0, high: 0.0}
