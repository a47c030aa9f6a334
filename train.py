"""``python train.py`` in a checkout: the same as ``thz-uav-train`` and ``python -m agents.cli.train``
(the code lives in :mod:`agents.cli.train`, so that an installed wheel has it too)."""
import sys

from agents.cli.train import *  # noqa: F401,F403 - the module's names, for scripts and tests that import train
from agents.cli.train import main

if __name__ == "__main__":
    sys.exit(main())
