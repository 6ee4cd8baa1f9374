#!/usr/bin/env python
"""Train an SB3 agent on TorsioRide-v0: a thin caller of ``agents.cli.train`` (the same command
as the installed ``torsioride-train``; ``python train.py --help`` for the options)."""

import sys

from agents.cli.train import main

if __name__ == "__main__":
    sys.exit(main(prog="train.py"))
