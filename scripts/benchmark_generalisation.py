"""The generalisation benchmark (issue 12): ``motionlatent-generalisation`` from a checkout.

    python scripts/benchmark_generalisation.py --quick --out gen_quick/    # 2 seeds, ~2 min
    python scripts/benchmark_generalisation.py --out gen/                  # 10 seeds, all cells

Writes ``generalisation.json`` (records, summary, targets), ``generalisation.md`` (tables,
winners, targets with pass/miss) and one PNG per family; ``--merge a/generalisation.json
b/generalisation.json --out c/`` joins runs split over processes (``--families``).
"""

from motionlatent.experiments.generalisation import main

if __name__ == "__main__":
    main()
