# tune.py search space for TD3 (format: agents/learning/search_space.py, docs/tuning.md).  One entry per
# tuned key of agents/hyperparams/td3.yml; the file's other keys stay as they are.
learning_rate: {type: float, low: 1.0e-5, high: 3.0e-3, log: true}
batch_size: {type: categorical, choices: [64, 128, 256, 512]}
gamma: {type: categorical, choices: [0.9, 0.95, 0.98, 0.99]}
tau: {type: categorical, choices: [0.001, 0.005, 0.01, 0.02]}
gradient_steps: {type: int, low: 1, high: 4}
noise_std: {type: float, low: 0.05, high: 0.5}
policy_kwargs.net_arch: {type: categorical, choices: {small: [64, 64], medium: [256, 256], large: [400, 300]}}
