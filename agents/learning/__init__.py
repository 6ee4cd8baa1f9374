"""Learning: recipes (rl-zoo3 format, parsed once), SB3 model building, ES, loaded policies,
callbacks, the experiment manager, multi-seed runs, hyperparameter tuning and launching."""
