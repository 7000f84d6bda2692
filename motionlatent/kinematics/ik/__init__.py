"""Inverse kinematics: a solver that holds a robot's chain, its options and its caches.

``InverseKinematics(robot, weights=..., branch=..., tol=...)`` is the solver (its module,
``solver``, documents the algorithm); ``.solve(targets, q0=..., orientation=...,
trajectory=...)`` returns an :class:`IKResult`. ``solve_ik(robot, targets, **kwargs)`` and
``Robot.ik(targets, **kwargs)`` are the one-call forms. ``_seeds`` draws the on-branch seed
tables of 6R arms with a spherical wrist.
"""

from __future__ import annotations

from motionlatent.kinematics.ik.solver import (
    IKResult,
    InverseKinematics,
    position_hessian,
    solve_ik,
)

__all__ = ["IKResult", "InverseKinematics", "position_hessian", "solve_ik"]
