"""``python -m amtc.train``: see :mod:`amtc.experiment.cli`."""

import sys

from amtc.experiment.cli import train_main

if __name__ == "__main__":
    sys.exit(train_main())
