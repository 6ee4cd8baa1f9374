"""``python -m torsioride_env.calibrate``: forwards to :mod:`torsioride_env.paper.calibrate`
(the identification moved into the paper-reproduction subpackage, issue 11)."""

import sys

from .paper.calibrate import main

if __name__ == "__main__":
    sys.exit(main())
