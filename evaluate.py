"""``python evaluate.py`` in a checkout: the same as ``thz-uav-evaluate`` and ``python -m agents.cli.evaluate``
(the code lives in :mod:`agents.cli.evaluate`, so that an installed wheel has it too)."""
import sys

from agents.cli.evaluate import *  # noqa: F401,F403 - the module's names, for scripts and tests that import evaluate
from agents.cli.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
