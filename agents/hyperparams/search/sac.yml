# tune.py search space for SAC (format: agents/learning/search_space.py, docs/tuning.md).  One entry per
# tuned key of agents/hyperparams/sac.yml; the file's other keys stay as they are.
#   python tune.py --algo sac --search agents/hyperparams/search/sac.yml --storage runs/tune/sac.log ...
learning_rate: {type: float, low: 1.0e-5, high: 3.0e-3, log: true}
batch_size: {type: categorical, choices: [64, 128, 256, 512]}
gamma: {type: categorical, choices: [0.9, 0.95, 0.98, 0.99]}
tau: {type: categorical, choices: [0.005, 0.01, 0.02, 0.05]}
gradient_steps: {type: int, low: 1, high: 4}
learning_starts: {type: categorical, choices: [1000, 5000, 10000, 20000]}
policy_kwargs.net_arch: {type: categorical, choices: {small: [64, 64], medium: [256, 256], large: [400, 300]}}
