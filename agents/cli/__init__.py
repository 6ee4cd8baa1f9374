"""The command lines (argument parsing only): ``torsioride-train``, ``torsioride-evaluate``,
``torsioride-tune`` (``train.py``, ``evaluate.py``, ``tune.py`` at the repository root)."""
