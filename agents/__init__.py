"""The agents of the benchmark and the layers above the environment and its controllers.

Subpackages, each importing only those below it (and :mod:`torsioride_env`):

* :mod:`agents.runs` - run folders: safe files, policy paths, shipping, provenance, errors;
* :mod:`agents.evaluation.episodes` - episodes on the evaluation terrains, statistics, the non-causal
  bound, engineers' outputs, the design model of model-based controllers;
* :mod:`agents.learning` - recipes, SB3 and ES training, loaded policies, tuning, multi-seed runs;
* :mod:`agents.benchmark.suites` - controller suites, yardsticks, seed aggregation, the grid, the report;
* :mod:`agents.cli` - the command lines ``torsioride-train``, ``torsioride-evaluate``, ``torsioride-tune``.

The classic controllers, the Kalman filter and the controller registry live in
:mod:`torsioride_env.control`.
"""
