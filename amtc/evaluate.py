"""``python -m amtc.evaluate``: see :mod:`amtc.experiment.cli`."""

import sys

from amtc.experiment.cli import evaluate_main

if __name__ == "__main__":
    sys.exit(evaluate_main())
