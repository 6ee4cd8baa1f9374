"""Reproduction of the paper (Chai, Rakheja, Shangguan), above the physics layer.

* :mod:`.tables`    -- the paper's published numbers (Tables 1-2, named modes);
* :mod:`.vehicle`   -- fixed estimates, free parameters with plausibility bounds, payload model;
* :mod:`.objective` -- cheap evaluation of the six set-ups and the calibration targets;
* :mod:`.calibrate` -- the global identification (``python -m torsioride_env.paper.calibrate``);
* :mod:`.report`    -- parameter files, docs/parameters.md, docs/calibration_report.json;
* :mod:`.reproduce` -- ``python evaluate.py --paper`` (Tables 1-2, Fig. 2, modes).

Nothing in the physics layer (params, model, terrain, spectral, simulate) or the environment
imports this package.
"""

from .reproduce import compute, format_tables, main, plot_fig2  # noqa: F401  (evaluate.py --paper)
