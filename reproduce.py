"""``python reproduce.py`` in a checkout: the same as ``thz-uav-reproduce`` and ``python -m agents.cli.reproduce``
(the code lives in :mod:`agents.cli.reproduce`, so that an installed wheel has it too)."""
import sys

from agents.cli.reproduce import *  # noqa: F401,F403 - the module's names, for scripts and tests that import reproduce
from agents.cli.reproduce import main

if __name__ == "__main__":
    sys.exit(main())
