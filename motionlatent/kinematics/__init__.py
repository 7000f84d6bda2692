"""Robots from URDF: batched forward kinematics, Jacobians and inverse kinematics.

Notation and conventions
------------------------
========================  =====================================================================
``q``                     (..., dof) joint values, chain order root -> end effector (movable
                          joints only), radians (revolute) or metres (prismatic)
``x``                     (..., 3) end-effector position in the URDF root frame, metres
pose                      (..., 4, 4) homogeneous transform of the end-effector link in the root
                          frame
``J``                     (..., 6, dof) geometric Jacobian in root-frame coordinates; rows 0-2
                          linear velocity of the end-effector origin, rows 3-5 angular velocity
``q*``, ``W``             default pose and diagonal weight of the redundancy criterion
                          (q - q*)^T W (q - q*) (Bitzer et al. 2008)
========================  =====================================================================

Leading batch dimensions are arbitrary; FK and Jacobian outputs follow the input's dtype and
device; IK computes in float64 and returns the targets' dtype.

Robot metadata in the URDF
--------------------------
A ``<motionlatent>`` child of ``<robot>`` (ignored by other URDF parsers) carries what is
specific to motionlatent::

    <motionlatent>
      <default_q value="q1 ... qn"/>          default pose q*, joint order, rad / m
      <ik_weights value="w1 ... wn"/>         diagonal of W, positive
      <arm_branch righty="true" elbow_up="true" wrist_flip="false"/>   6R arms only
      <task_grid centre="x y z" spacing="s" shape="nx ny" plane="xy"/> free-form entries
    </motionlatent>

Without it ``default_q`` is zeros clipped to the joint limits and ``ik_weights`` are ones;
joints without limits (continuous, or no ``<limit>``) are unlimited (+-inf). Entries other than
``default_q``, ``ik_weights`` and ``arm_branch`` appear in ``Robot.metadata`` as
``{tag: {attribute: value}}`` with numbers parsed.

Shipped robots (``Robot.load``): ``planar3`` (3 revolute joints in the plane z = 0, links 1.2,
1.0, 0.8 m) and ``puma560`` (standard DH of Corke's model, d1 = 0); see the comments in
``urdf/*.urdf`` for their defaults and verified task regions.
"""

from __future__ import annotations

from motionlatent.kinematics.branch import ArmBranch
from motionlatent.kinematics.ik import IKResult, InverseKinematics, solve_ik
from motionlatent.kinematics.robot import Robot

__all__ = ["ArmBranch", "IKResult", "InverseKinematics", "Robot", "solve_ik"]
