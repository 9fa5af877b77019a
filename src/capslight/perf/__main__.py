"""``python -m capslight.perf``: see :mod:`capslight.perf`."""

import sys

from capslight.perf.cli import main

sys.exit(main())
