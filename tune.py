#!/usr/bin/env python
"""Tune an SB3 agent's hyperparameters with Optuna: a thin caller of ``agents.cli.tune`` (the same
command as the installed ``torsioride-tune``; ``python tune.py --help`` for the options)."""

import sys

from agents.cli.tune import main

if __name__ == "__main__":
    sys.exit(main(prog="tune.py"))
