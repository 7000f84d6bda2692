"""``motionlatent explore latent_space.pt``: open a run's latent space in the browser.

The body comes from the export's metadata (the robot's URDF, its name, or the captured
skeleton), the DMP from the run's resolved config (``policy``), the sample spacing from the
metadata's ``dt``. Serves on 127.0.0.1 unless ``--host`` names another interface.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence

from hydra.utils import instantiate

__all__ = ["main"]

log = logging.getLogger(__name__)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="motionlatent explore",
        description="Explore an exported latent space in the browser: point at the latent "
                    "plane to pose the robot or skeleton, synthesise and play movements.")
    parser.add_argument("path", help="an exported latent space (a run's latent_space.pt)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="interface to bind (default 127.0.0.1: this machine only; the "
                             "page has no authentication)")
    parser.add_argument("--port", type=int, default=8050, help="TCP port (0: any free one)")
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    """Parse ``argv`` (without the ``explore`` word) and serve until Ctrl-C."""
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    from motionlatent.export import load_latent_space
    from motionlatent.viewer import body_from_metadata, explore

    space = load_latent_space(args.path)
    metadata = space.metadata
    config = metadata.get("config") or {}
    # The run's own DMP (discrete or periodic, its basis); Hydra builds it from its config.
    policy = instantiate(config["policy"]) if "policy" in config else None
    explore(space, body_from_metadata(metadata, space.Y.shape[-1]), policy=policy,
            dt=float(metadata.get("dt", 0.01)),
            demonstration_names=metadata.get("demonstration_names"),
            host=args.host, port=args.port)
