"""Thin wrapper of ``motionlatent-reproduce-paper`` (``motionlatent.cli.reproduce``).

Usage: ``python scripts/reproduce_paper.py [--out DIR] [--seeds 0 1 2]``
"""

import sys

from motionlatent.cli.reproduce import main

if __name__ == "__main__":
    sys.exit(main())
