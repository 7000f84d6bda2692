"""``python -m motionlatent ...``: the same Hydra app as the ``motionlatent`` console script."""

from motionlatent.cli.app import main

if __name__ == "__main__":
    main()
