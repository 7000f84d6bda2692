"""Seeded generators of the paper's task-space data sets.

All generators return positions in metres in the robot's base frame. A data set is laid
out in a 2-D *task plane*: its local coordinates ``(u, v)`` are mapped to 3-D by
``x = centre + u * axis_u + v * axis_v``, where ``axis_u`` is ``plane_axes[0]`` rotated
about the plane normal by ``rotation`` (rad) and ``axis_v`` completes the right-handed
in-plane pair. ``seed`` draws a small random placement (offset ``placement_jitter`` m per
in-plane axis, rotation ``rotation_jitter`` rad) and optional measurement noise, so that
results can be reported over several seeds of the same geometry.

Trajectories are sampled at ``num_steps`` equally spaced times ``t`` (s) including both
ends; minimum-jerk reaches follow ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``. A reach may
have its own velocity profile ``s(tau)^p`` (``profile_powers``, one ``p`` per reach: ``p > 1``
shifts the speed peak later; still monotone from 0 to 1) and, via :func:`reach_path`, its
own duration at a common sample spacing: the generalisation benchmark's variations.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import torch

from motionlatent._checks import check_count, check_positive

__all__ = [
    "GridDataset",
    "TrajectoryDataset",
    "figure8",
    "grid",
    "minimum_jerk",
    "parallel_reaches",
    "reach_path",
    "star",
]


@dataclass
class GridDataset:
    """Points of a regular grid in a task plane.

    Attributes:
        x: ``(rows * cols, 3)`` positions (m), row-major over ``(row, col)``.
        shape: ``(rows, cols)``.
        spacing: distance between neighbouring grid points (m).
        name: data set name for reports.
    """

    x: torch.Tensor
    shape: tuple[int, int]
    spacing: float
    name: str = "grid"


@dataclass
class TrajectoryDataset:
    """Task-space movements of one class, sampled at common time stamps.

    Attributes:
        x: ``(M, T, 3)`` end-effector positions (m) of M movements.
        t: ``(T,)`` time stamps (s), starting at 0.
        labels: one label per movement (e.g. its amplitude or its index).
        periodic: whether the movements are rhythmic (periodic policies) or discrete.
        name: data set name for reports.
        params: the generator's geometric parameters per movement (e.g. starts, goals,
            amplitudes), for reports and interpolation in task space.
    """

    x: torch.Tensor
    t: torch.Tensor
    labels: list[str]
    periodic: bool
    name: str
    params: dict[str, torch.Tensor] = field(default_factory=dict)

    @property
    def dt(self) -> float:
        """Sampling interval (s)."""
        return float(self.t[1] - self.t[0])


def minimum_jerk(num_steps: int, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """Minimum-jerk progress ``s(tau)`` on ``num_steps`` samples of ``tau`` in [0, 1].

    Zero velocity and acceleration at both ends; ``s(0) = 0``, ``s(1) = 1``.
    """
    check_count(num_steps, "num_steps", 3)
    tau = torch.linspace(0.0, 1.0, num_steps, dtype=dtype)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


class _Placement:
    """Maps in-plane coordinates ``(..., 2)`` to 3-D positions ``(..., 3)``."""

    def __init__(
        self,
        centre: Sequence[float],
        plane_axes: Sequence[Sequence[float]],
        rotation: float,
        placement_jitter: float,
        rotation_jitter: float,
        seed: int,
    ) -> None:
        centre_t = torch.as_tensor(centre, dtype=torch.float64)
        axes = torch.as_tensor(plane_axes, dtype=torch.float64)
        if centre_t.shape != (3,):
            raise ValueError(f"centre must have 3 entries (x, y, z in m), got {list(centre)}")
        if axes.shape != (2, 3):
            raise ValueError(f"plane_axes must be two 3-vectors, got shape {tuple(axes.shape)}")
        e_u = axes[0] / axes[0].norm()
        normal = torch.linalg.cross(e_u, axes[1])
        if normal.norm() < 1e-9:
            raise ValueError(f"plane_axes must not be parallel, got {axes.tolist()}")
        normal = normal / normal.norm()
        e_v = torch.linalg.cross(normal, e_u)
        self.generator = torch.Generator().manual_seed(int(seed))
        jitter = (torch.rand(3, generator=self.generator, dtype=torch.float64) * 2.0 - 1.0)
        angle = rotation + rotation_jitter * float(jitter[2])
        c, s = math.cos(angle), math.sin(angle)
        self.axis_u = c * e_u + s * e_v
        self.axis_v = -s * e_u + c * e_v
        self.centre = centre_t + placement_jitter * (jitter[0] * e_u + jitter[1] * e_v)

    def __call__(self, uv: torch.Tensor, noise_std: float, in_plane: bool = False
                 ) -> torch.Tensor:
        if noise_std > 0 and in_plane:
            # Noise along the plane's axes only: the task stays planar (a constant normal
            # coordinate), as a planar tracker would measure it.
            uv = uv + noise_std * torch.randn(uv.shape, generator=self.generator,
                                              dtype=uv.dtype)
        x = self.centre + uv[..., :1] * self.axis_u + uv[..., 1:] * self.axis_v
        if noise_std > 0 and not in_plane:
            noise = torch.randn(x.shape, generator=self.generator, dtype=x.dtype)
            x = x + noise_std * noise
        return x


def grid(
    rows: int = 16,
    cols: int = 16,
    spacing: float = 0.1,
    centre: Sequence[float] = (0.0, 1.25, 0.0),
    plane_axes: Sequence[Sequence[float]] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    rotation: float = 0.0,
    placement_jitter: float = 0.0,
    rotation_jitter: float = 0.0,
    noise_std: float = 0.0,
    seed: int = 0,
) -> GridDataset:
    """A ``rows x cols`` grid with ``spacing`` m between neighbours, centred at ``centre``.

    Fig. 2 of the paper: 16 x 16 points, 0.1 m apart for the planar arm, 0.027 m for the
    PUMA (in the plane z = 0).
    """
    check_count(rows, "rows", 2)
    check_count(cols, "cols", 2)
    check_positive(spacing, "spacing")
    place = _Placement(centre, plane_axes, rotation, placement_jitter, rotation_jitter, seed)
    u = (torch.arange(cols, dtype=torch.float64) - (cols - 1) / 2) * spacing
    v = (torch.arange(rows, dtype=torch.float64) - (rows - 1) / 2) * spacing
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    uv = torch.stack([uu, vv], dim=-1).reshape(-1, 2)
    return GridDataset(x=place(uv, noise_std), shape=(rows, cols), spacing=spacing)


def reach_path(
    start: torch.Tensor,
    goal: torch.Tensor,
    duration: float = 1.0,
    dt: float = 0.01,
    power: float = 1.0,
    num_steps: int | None = None,
) -> torch.Tensor:
    """A straight reach ``start + s(t / duration)^power (goal - start)``, ``(T, 3)`` metres.

    Sampled every ``dt`` s from 0 to ``duration`` (``T = round(duration / dt) + 1``), or on
    ``num_steps`` samples when given: the exact path of a generated reach replayed with
    another duration or velocity profile (no resampling error).
    """
    check_positive(duration, "duration")
    check_positive(dt, "dt")
    check_positive(power, "power")
    steps = round(duration / dt) + 1 if num_steps is None else num_steps
    s = minimum_jerk(steps, dtype=torch.float64) ** power
    start = torch.as_tensor(start, dtype=torch.float64)
    goal = torch.as_tensor(goal, dtype=torch.float64)
    return start + s[:, None] * (goal - start)


def _powers(profile_powers: Sequence[float] | None, num: int) -> torch.Tensor:
    if profile_powers is None:
        return torch.ones(num, dtype=torch.float64)
    powers = torch.as_tensor(list(profile_powers), dtype=torch.float64)
    if powers.shape != (num,) or not bool((powers > 0).all()):
        raise ValueError(
            f"profile_powers must hold {num} positive numbers (one per reach), got "
            f"{list(profile_powers)}"
        )
    return powers


def _reaches(
    starts_uv: torch.Tensor,
    goals_uv: torch.Tensor,
    duration: float,
    num_steps: int,
    place: _Placement,
    noise_std: float,
    name: str,
    profile_powers: Sequence[float] | None = None,
    noise_in_plane: bool = False,
    bulges: torch.Tensor | None = None,
) -> TrajectoryDataset:
    powers = _powers(profile_powers, len(starts_uv))
    s = minimum_jerk(num_steps)[None, :, None] ** powers[:, None, None]
    chord = goals_uv - starts_uv
    uv = starts_uv[:, None] + s * chord[:, None]
    if bulges is not None:  # sideways (the chord turned a quarter) by bulge * sin(pi s)
        side = torch.stack([-chord[:, 1], chord[:, 0]], -1) / chord.norm(dim=-1, keepdim=True)
        uv = uv + bulges[:, None, None] * torch.sin(math.pi * s) * side[:, None]
    x = place(uv, noise_std, noise_in_plane)
    clean_ends = place(torch.stack([starts_uv, goals_uv], dim=1), 0.0)  # (M, 2, 3)
    return TrajectoryDataset(
        x=x,
        t=torch.linspace(0.0, duration, num_steps, dtype=torch.float64),
        labels=[f"reach {i}" for i in range(len(starts_uv))],
        periodic=False,
        name=name,
        params={"start": x[:, 0].clone(), "goal": x[:, -1].clone(),
                "target_start": clean_ends[:, 0], "target_goal": clean_ends[:, 1],
                "profile_power": powers, "plane": torch.stack([place.axis_u, place.axis_v]),
                "bulge": (torch.zeros(len(starts_uv), dtype=torch.float64) if bulges is None
                          else bulges)},
    )


def parallel_reaches(
    num_reaches: int = 6,
    spacing: float = 0.06,
    length: float = 0.3,
    duration: float = 1.0,
    num_steps: int = 100,
    centre: Sequence[float] = (0.45, -0.15, 0.0),
    plane_axes: Sequence[Sequence[float]] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    rotation: float = 0.0,
    placement_jitter: float = 0.0,
    rotation_jitter: float = 0.0,
    noise_std: float = 0.0,
    seed: int = 0,
    offsets: Sequence[float] | None = None,
    profile_powers: Sequence[float] | None = None,
    noise_in_plane: bool = False,
    bulge: float = 0.0,
    bulge_growth: float = 0.0,
) -> TrajectoryDataset:
    """Straight, parallel minimum-jerk reaches of ``length`` m along the plane's u axis.

    The reaches are ``spacing`` m apart along v, so they spread over
    ``(num_reaches - 1) * spacing``; all take ``duration`` s. ``offsets`` (m along v, one
    per reach) replace the equal spacing, e.g. to hold out a reach that is not midway
    between its neighbours; ``profile_powers`` give each reach its velocity profile
    ``s^p`` (module docstring). ``params`` holds each reach's ``start``/``goal`` (first and
    last samples, noisy if ``noise_std > 0``), the noise-free ``target_start``/
    ``target_goal``, ``profile_power`` and the task ``plane`` axes ``(2, 3)``.
    ``noise_in_plane`` draws the noise along the plane's two axes only (default: 3-D).

    ``bulge`` (m) and ``bulge_growth`` (1/m) bow each reach sideways (along v) by
    ``(bulge + bulge_growth * v_m^2) * sin(pi s)`` at progress ``s``, ``v_m`` its offset:
    a bow that grows nonlinearly with the task parameter, so the reaches are no longer
    affine images of one another (no single-demonstration transfer is exact); 0 (default):
    straight. ``params["bulge"]`` holds each reach's bow.
    """
    check_count(num_reaches, "num_reaches", 3)
    check_positive(spacing, "spacing")
    check_positive(length, "length")
    check_positive(duration, "duration")
    place = _Placement(centre, plane_axes, rotation, placement_jitter, rotation_jitter, seed)
    if offsets is None:
        v = (torch.arange(num_reaches, dtype=torch.float64) - (num_reaches - 1) / 2) * spacing
    else:
        v = torch.as_tensor(list(offsets), dtype=torch.float64)
        if v.shape != (num_reaches,):
            raise ValueError(f"offsets must hold num_reaches = {num_reaches} numbers, got "
                             f"{list(offsets)}")
    starts = torch.stack([torch.full_like(v, -length / 2), v], dim=-1)
    goals = torch.stack([torch.full_like(v, length / 2), v], dim=-1)
    bulges = bulge + bulge_growth * v**2 if (bulge or bulge_growth) else None
    return _reaches(starts, goals, duration, num_steps, place, noise_std, "parallel",
                    profile_powers, noise_in_plane, bulges)


def star(
    num_reaches: int = 10,
    inner_radius: float = 0.5,
    outer_radius: float = 2.0,
    scale: float = 0.15,
    duration: float = 1.0,
    num_steps: int = 100,
    centre: Sequence[float] = (0.3, -0.3, 0.0),
    plane_axes: Sequence[Sequence[float]] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    rotation: float = 0.0,
    placement_jitter: float = 0.0,
    rotation_jitter: float = 0.0,
    noise_std: float = 0.0,
    seed: int = 0,
    angles: Sequence[float] | None = None,
    profile_powers: Sequence[float] | None = None,
    noise_in_plane: bool = False,
) -> TrajectoryDataset:
    """Minimum-jerk reaches from a quarter circle of ``inner_radius`` to one of ``outer_radius``.

    Reach i starts at angle ``theta_i`` on the inner quarter circle and ends at the same angle
    on the outer one (``theta_i`` evenly spaced over [0, pi/2]); the paper's radii 0.5 and 2 are
    in arbitrary units, multiplied by ``scale`` (m per unit) to fit the workspace. The circles'
    common centre is at ``centre``. ``angles`` (rad, one per reach) replace the even quarter
    circle (e.g. a radial fan about the robot's base, or a held-out reach off the middle);
    ``profile_powers``, ``noise_in_plane`` and ``params`` as in :func:`parallel_reaches`.
    """
    check_count(num_reaches, "num_reaches", 3)
    check_positive(scale, "scale")
    if not 0 < inner_radius < outer_radius:
        raise ValueError(
            f"need 0 < inner_radius < outer_radius, got {inner_radius} and {outer_radius}"
        )
    place = _Placement(centre, plane_axes, rotation, placement_jitter, rotation_jitter, seed)
    if angles is None:
        theta = torch.linspace(0.0, math.pi / 2, num_reaches, dtype=torch.float64)
    else:
        theta = torch.as_tensor(list(angles), dtype=torch.float64)
        if theta.shape != (num_reaches,):
            raise ValueError(f"angles must hold num_reaches = {num_reaches} numbers, got "
                             f"{list(angles)}")
    direction = torch.stack([theta.cos(), theta.sin()], dim=-1)
    starts = scale * inner_radius * direction
    goals = scale * outer_radius * direction
    return _reaches(starts, goals, duration, num_steps, place, noise_std, "star",
                    profile_powers, noise_in_plane)


def figure8(
    amplitudes: Sequence[float] = (0.1, 0.2, 0.3),
    scale: float = 0.5,
    num_periods: float = 1.0,
    num_steps: int = 200,
    centre: Sequence[float] = (0.45, -0.15, 0.0),
    plane_axes: Sequence[Sequence[float]] = ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    rotation: float = 0.0,
    placement_jitter: float = 0.0,
    rotation_jitter: float = 0.0,
    noise_std: float = 0.0,
    seed: int = 0,
    noise_in_plane: bool = False,
) -> TrajectoryDataset:
    """Figure-8s ``u = A sin(pi t), v = A sin(2 pi t)`` for each amplitude ``A``.

    The paper's amplitudes (0.1, 0.2, 0.3 m) are multiplied by one factor ``scale`` so that
    they fit the PUMA's workspace at a fixed end-effector orientation, keeping their ratios.
    One period lasts 2 s; ``num_steps`` samples cover ``num_periods`` periods without
    repeating the first sample at the end. ``noise_in_plane``: noise along the plane's
    axes only.
    """
    check_count(num_steps, "num_steps", 8)
    check_positive(scale, "scale")
    check_positive(num_periods, "num_periods")
    amps = torch.as_tensor(amplitudes, dtype=torch.float64) * scale
    if amps.ndim != 1 or len(amps) < 2 or bool((amps <= 0).any()):
        raise ValueError(f"amplitudes must be >= 2 positive numbers, got {list(amplitudes)}")
    place = _Placement(centre, plane_axes, rotation, placement_jitter, rotation_jitter, seed)
    duration = 2.0 * num_periods
    t = torch.arange(num_steps, dtype=torch.float64) * (duration / num_steps)
    uv = torch.stack([torch.sin(math.pi * t), torch.sin(2 * math.pi * t)], dim=-1)
    x = place(amps[:, None, None] * uv, noise_std, noise_in_plane)
    return TrajectoryDataset(
        x=x,
        t=t,
        labels=[f"A={a:g}" for a in amplitudes],
        periodic=True,
        name="figure8",
        params={"amplitude": amps, "centre": place.centre.expand(len(amps), 3).clone(),
                "plane": torch.stack([place.axis_u, place.axis_v])},
    )
