"""``motionlatent generate LATENT_SPACE.pt [options]``: a new movement from an export.

Fits the export run's policy to one training movement's latent path, modulates it, and
writes ``<name>_latent.csv``, ``<name>_joint.csv``, ``<name>_task.csv`` (and ``<name>.bvh``
for motion capture) into ``--out`` (``motionlatent.generation``). Latent points are given as
coordinates, one number per latent dimension, e.g. ``--goal-offset 0.2 0.2``.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="motionlatent generate",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("latent_space", type=Path, help="a latent_space.pt of a run")
    parser.add_argument("--out", type=Path, default=Path("generated"),
                        help="folder for the files (default: ./generated)")
    parser.add_argument("--name", default="generated", help="file name prefix")
    parser.add_argument("--movement", type=int, default=0,
                        help="training movement the policy is fitted to (default 0)")
    discrete = parser.add_argument_group("discrete policies (reaches, punches)")
    discrete.add_argument("--start", type=float, nargs="+", help="new latent start")
    discrete.add_argument("--goal", type=float, nargs="+", help="new latent goal")
    discrete.add_argument("--goal-offset", type=float, nargs="+",
                          help="added to the movement's latent goal")
    periodic = parser.add_argument_group("periodic policies (figure-8)")
    periodic.add_argument("--amplitude", type=float, help="relative amplitude (1: the same)")
    periodic.add_argument("--baseline", type=float, nargs="+", help="new latent centre")
    parser.add_argument("--tau", type=float, default=1.0, help="temporal scale (2: half speed)")
    parser.add_argument("--num-steps", type=int, help="samples (default: the movement's x tau)")
    parser.add_argument("--device", default=None,
                        help="fit, roll out, decode and run FK there (e.g. cuda; default: cpu); "
                             "the files are written from the CPU")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the subcommand; returns the exit code (2 for bad arguments or files)."""
    parser = _parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    if not args.latent_space.is_file():
        parser.error(f"latent space file {args.latent_space} does not exist")
    from motionlatent.export import load_latent_space
    from motionlatent.generation import generate

    try:
        space = load_latent_space(args.latent_space, map_location="cpu")
        movement = generate(space, movement=args.movement, start=args.start, goal=args.goal,
                            goal_offset=args.goal_offset, amplitude=args.amplitude,
                            baseline=args.baseline, tau=args.tau, num_steps=args.num_steps,
                            device=args.device)
    except ValueError as err:
        parser.error(str(err))
    paths = movement.write(args.out, args.name)
    sys.stdout.write(json.dumps({"files": [str(p) for p in paths],
                                 "samples": len(movement.Z)}, indent=2) + "\n")
    return 0
