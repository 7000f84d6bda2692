"""Interactive latent-space explorer in the browser (needs ``pip install "motionlatent[viewer]"``).

``explore(model, robot)`` serves a local page (Dash/Plotly, 127.0.0.1 by default) showing
a fitted 2-D GPLVM's latent plane beside the robot or skeleton it poses; see
:mod:`motionlatent.viewer.app`. The web libraries are imported only when a page is built,
so ``import motionlatent.viewer`` works (and the pure parts are usable) without them.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from motionlatent.viewer.bodies import (Body, RobotBody, SkeletonBody, body_from_metadata,
                                        skeleton_metadata)
from motionlatent.viewer.session import ExplorerSession, Pose, Synthesis

if TYPE_CHECKING:
    from motionlatent.dmp import DiscreteDMP, PeriodicDMP
    from motionlatent.gplvm import GPLVM
    from motionlatent.kinematics import Robot
    from motionlatent.viewer.app import ExplorerServer

__all__ = ["Body", "ExplorerSession", "Pose", "RobotBody", "SkeletonBody", "Synthesis",
           "body_from_metadata", "explore", "explore_file", "skeleton_metadata"]

log = logging.getLogger(__name__)

_MISSING = ('the explorer needs the optional web dependencies: pip install '
            '"motionlatent[viewer]" (Dash and Plotly)')


def _serve_module() -> Any:
    try:
        from motionlatent.viewer import app
    except ImportError as err:  # dash / plotly absent
        raise ImportError(f"{_MISSING} ({err})") from err
    return app


def explore(model: GPLVM, body: Body | Robot | Any, *,
            policy: DiscreteDMP | PeriodicDMP | None = None, dt: float = 0.01,
            demonstration_names: list[str] | None = None, host: str = "127.0.0.1",
            port: int = 8050, block: bool = True) -> ExplorerServer:
    """Open the explorer for a fitted latent space.

    Args:
        model: a fitted GPLVM with a 2-D latent space.
        body: a :class:`Body`, a :class:`~motionlatent.kinematics.Robot` (the data are its
            joint angles) or a :class:`~motionlatent.data.punches.PunchSet` (the skeleton).
        policy: DMP template for synthesis (default ``DiscreteDMP()``).
        dt: sample spacing of the demonstrations, seconds (playback rate).
        demonstration_names: labels of the training sequences.
        host: interface to bind; loopback unless asked otherwise.
        port: TCP port (0: any free one).
        block: serve until Ctrl-C (``True``) or return the running server at once.

    Returns:
        The :class:`~motionlatent.viewer.app.ExplorerServer` (``.url``, ``.shutdown()``).
    """
    from motionlatent.data.punches import PunchSet
    from motionlatent.kinematics import Robot

    if isinstance(body, Robot):
        body = RobotBody(body)
    elif isinstance(body, PunchSet):
        if demonstration_names is None and model.sequence_lengths is not None and len(
                model.sequence_lengths) == len(body.labels):
            demonstration_names = list(body.labels)
        body = SkeletonBody.from_punches(body)
    if not isinstance(body, Body):
        raise TypeError(f"body must be a Body, Robot or PunchSet, got {type(body).__name__}")
    session = ExplorerSession(model, body, policy=policy, dt=dt,
                              demonstration_names=demonstration_names)
    server = _serve_module().serve(session, host=host, port=port)
    if block:
        server.wait()
    return server


def explore_file(path: str | Path, *, policy: DiscreteDMP | PeriodicDMP | None = None,
                 **kwargs: Any) -> ExplorerServer:
    """:func:`explore` an exported latent space (``latent_space.pt`` of a run).

    The body comes from the export's metadata (:func:`body_from_metadata`); ``kwargs`` go
    to :func:`explore`.
    """
    from motionlatent.export import load_latent_space

    space = load_latent_space(path)
    body = body_from_metadata(space.metadata, space.Y.shape[-1])
    names = space.metadata.get("demonstration_names")
    return explore(space, body, policy=policy, demonstration_names=names, **kwargs)
