#!/usr/bin/env python
"""Evaluate controllers on TorsioRide-v0 against the passive suspension: a thin caller of
``agents.cli.evaluate`` (the same command as the installed ``torsioride-evaluate``;
``python evaluate.py --help`` for the options)."""

import sys

from agents.cli.evaluate import main

if __name__ == "__main__":
    sys.exit(main(prog="evaluate.py"))
