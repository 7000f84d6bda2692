"""Thin wrapper of ``motionlatent-aggregate-sweep`` (``motionlatent.cli.aggregate``).

Usage: ``python scripts/aggregate_sweep.py multirun/<date_time> [--out table.md]``
"""

import sys

from motionlatent.cli.aggregate import main

if __name__ == "__main__":
    sys.exit(main())
