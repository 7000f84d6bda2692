"""The explorer's state and computations, free of any web library.

:class:`ExplorerSession` answers what the page asks: the confidence map of the latent
plane, the training latents per demonstration, the decoded pose at a latent point, and a
movement synthesised by the DMP from a demonstration with a new start/goal (discrete) or
amplitude/baseline (periodic). The Dash app (:mod:`motionlatent.viewer.app`) only renders
these answers, so the tests check the numbers here and the page separately.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass
from typing import Any

import torch

from motionlatent.dmp import DiscreteDMP, PeriodicDMP
from motionlatent.gplvm import GPLVM
from motionlatent.gplvm.priors import sequence_slices
from motionlatent.pipeline import decode
from motionlatent.viewer.bodies import Body

__all__ = ["ExplorerSession", "Pose", "Synthesis"]

log = logging.getLogger(__name__)


@dataclass
class Pose:
    """The body at one latent point.

    Attributes:
        z: (2,) latent point.
        y: (D,) decoded data (GPLVM posterior mean, data units).
        joints: (J,) the body's joint vector (radians, metres).
        points: (P, 3) stick-figure points, metres.
        confidence: the GPLVM's confidence at ``z`` (the latent plot's shading).
    """

    z: torch.Tensor
    y: torch.Tensor
    joints: torch.Tensor
    points: torch.Tensor
    confidence: float


@dataclass
class Synthesis:
    """A movement synthesised in the latent space and decoded.

    Attributes:
        demonstration: index of the demonstration the DMP was fitted to.
        parameters: the modulation, ``{"z0", "g"}`` or ``{"A", "z_m"}``, each (2,).
        Z: (T, 2) latent path (the DMP's rollout).
        joints: (T, J) joint vectors of the decoded path.
        points: (T, P, 3) stick-figure points per frame, metres.
    """

    demonstration: int
    parameters: dict[str, torch.Tensor]
    Z: torch.Tensor
    joints: torch.Tensor
    points: torch.Tensor


class ExplorerSession:
    """A fitted 2-D latent space, the body it poses and the policy that moves through it.

    Args:
        model: a fitted GPLVM with a 2-D latent space (``latent_dim == 2``).
        body: what the decoded data pose (:class:`~motionlatent.viewer.bodies.RobotBody`,
            :class:`~motionlatent.viewer.bodies.SkeletonBody`).
        policy: an unfitted DMP template, copied for every synthesis; ``DiscreteDMP()`` by
            default. A :class:`PeriodicDMP` is modulated by amplitude and baseline.
        dt: sample spacing of the demonstrations (seconds); sets the playback rate.
        demonstration_names: one label per training sequence (default ``"demo <m>"``).

    Raises:
        ValueError: the latent space is not 2-D.
    """

    def __init__(self, model: GPLVM, body: Body, policy: DiscreteDMP | PeriodicDMP | None = None,
                 dt: float = 0.01, demonstration_names: list[str] | None = None) -> None:
        if model.latent_dim != 2:
            raise ValueError(f"the explorer shows 2-D latent spaces; this GPLVM has "
                             f"latent_dim={model.latent_dim}")
        self.model = model
        self.body = body
        self.policy = DiscreteDMP() if policy is None else policy
        self.dt = float(dt)
        with torch.no_grad():
            Z = model.Z.detach().clone()
        self.Z = Z
        # Training sequences (demonstrations); a grid's latent space has one "sequence" of
        # unordered points and nothing to synthesise from.
        self.demonstrations = [Z[s] for s in sequence_slices(Z.shape[0],
                                                             model.sequence_lengths)]
        if model.sequence_lengths is None:
            self.demonstrations = []
        if demonstration_names is not None and len(demonstration_names) != len(
                self.demonstrations):
            raise ValueError(f"{len(demonstration_names)} demonstration names for "
                             f"{len(self.demonstrations)} training sequences")
        self.demonstration_names = demonstration_names or [
            f"demo {m}" for m in range(len(self.demonstrations))]
        self.periodic = isinstance(self.policy, PeriodicDMP)

    # ------------------------------------------------------------------ latent plane
    def bounds(self, pad: float = 0.15) -> tuple[tuple[float, float], tuple[float, float]]:
        """``((u_lo, u_hi), (v_lo, v_hi))``: the training latents' box grown by ``pad``,
        square (equal aspect) so the plane is not distorted."""
        lo, hi = self.Z.min(dim=0).values, self.Z.max(dim=0).values
        centre, half = (lo + hi) / 2, float((hi - lo).max()) * (0.5 + pad)
        return ((float(centre[0]) - half, float(centre[0]) + half),
                (float(centre[1]) - half, float(centre[1]) + half))

    def confidence_map(self, resolution: int = 120) -> dict[str, Any]:
        """The shading of the latent plot on a ``resolution`` x ``resolution`` grid.

        Returns:
            ``{"u": (R,) list, "v": (R,) list, "confidence": (R, R) nested list}``, rows
            along ``v``.
        """
        (u0, u1), (v0, v1) = self.bounds()
        u = torch.linspace(u0, u1, resolution, dtype=self.Z.dtype)
        v = torch.linspace(v0, v1, resolution, dtype=self.Z.dtype)
        vv, uu = torch.meshgrid(v, u, indexing="ij")
        with torch.no_grad():
            conf = self.model.confidence(torch.stack([uu.reshape(-1), vv.reshape(-1)], -1))
        return {"u": u.tolist(), "v": v.tolist(),
                "confidence": conf.reshape(resolution, resolution).tolist()}

    # ------------------------------------------------------------------ posing
    def pose(self, z: Any) -> Pose:
        """Decode the latent point ``z`` (2,) and pose the body there.

        Raises:
            ValueError: ``z`` is not two finite numbers.
        """
        z = torch.as_tensor(z, dtype=self.Z.dtype).reshape(-1)
        if z.shape != (2,) or not torch.isfinite(z).all():
            raise ValueError(f"a latent point is two finite numbers, got {z.tolist()}")
        with torch.no_grad():
            y = decode(self.model, z[None])[0]
            return Pose(z=z, y=y, joints=self.body.joints(y), points=self.body.points(y),
                        confidence=float(self.model.confidence(z[None])[0]))

    def pose_path(self, Z: torch.Tensor) -> torch.Tensor:
        """Stick-figure points ``(T, P, 3)`` (metres) along a latent path ``Z (T, 2)``."""
        with torch.no_grad():
            return self.body.points(decode(self.model, torch.as_tensor(Z, dtype=self.Z.dtype)))

    @staticmethod
    def scene_box(points: list[torch.Tensor], pad: float = 0.1) -> list[list[float]]:
        """Equal-length ``[lo, hi]`` ranges per axis (metres) holding every ``(..., 3)``
        point, so the 3-D view keeps its scale while the body moves."""
        flat = torch.cat([p.reshape(-1, 3) for p in points])
        lo, hi = flat.min(dim=0).values, flat.max(dim=0).values
        centre, half = (lo + hi) / 2, float((hi - lo).max()) * (0.5 + pad)
        return [[float(c) - half, float(c) + half] for c in centre]

    # ------------------------------------------------------------------ synthesis
    def default_parameters(self, demonstration: int) -> dict[str, list[float]]:
        """The modulation that reproduces demonstration ``demonstration``: its start and
        goal, or amplitude 1 and its mean as the baseline."""
        Z = self._demonstration(demonstration)
        if self.periodic:
            return {"A": [1.0, 1.0], "z_m": Z.mean(dim=0).tolist()}
        return {"z0": Z[0].tolist(), "g": Z[-1].tolist()}

    def _demonstration(self, demonstration: int) -> torch.Tensor:
        if not 0 <= demonstration < len(self.demonstrations):
            raise ValueError(f"demonstration {demonstration} does not exist: this latent space "
                             f"has {len(self.demonstrations)} training sequences")
        return self.demonstrations[demonstration]

    def synthesise(self, demonstration: int, **parameters: Any) -> Synthesis:
        """Fit the DMP to a demonstration's latent path, modulate it and decode the rollout.

        Args:
            demonstration: index into :attr:`demonstrations`.
            **parameters: ``z0``/``g`` (discrete) or ``A``/``z_m`` (periodic), each two
                numbers; a missing one keeps the demonstration's value.

        Returns:
            The :class:`Synthesis`, as many samples as the demonstration.

        Raises:
            ValueError: unknown demonstration, unknown or malformed parameter.
        """
        Z = self._demonstration(demonstration)
        allowed = set(self.default_parameters(demonstration))
        unknown = set(parameters) - allowed
        if unknown:
            raise ValueError(f"unknown modulation parameter(s) {sorted(unknown)} for a "
                             f"{type(self.policy).__name__}; expected {sorted(allowed)}")
        values = {}
        for key, default in self.default_parameters(demonstration).items():
            value = torch.as_tensor(parameters.get(key, default), dtype=Z.dtype).reshape(-1)
            if value.shape != (2,) or not torch.isfinite(value).all():
                raise ValueError(f"modulation parameter {key!r} must be two finite numbers, "
                                 f"got {value.tolist()}")
            values[key] = value
        with torch.no_grad():
            policy = copy.deepcopy(self.policy).fit(Z[None], dt=self.dt)
            modulated = policy.modulate(**{k: v[None] for k, v in values.items()})
            Z_new = modulated.rollout(num_steps=Z.shape[0])[0][0]
            Y = decode(self.model, Z_new)
            synthesis = Synthesis(demonstration, values, Z_new, self.body.joints(Y),
                                  self.body.points(Y))
        log.info("synthesised %d frames from %s with %s", Z.shape[0],
                 self.demonstration_names[demonstration],
                 {k: [round(x, 4) for x in v.tolist()] for k, v in values.items()})
        return synthesis
