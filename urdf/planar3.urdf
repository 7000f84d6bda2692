<?xml version="1.0"?>
<!--
  Planar 3-link arm (shoulder, elbow, elbow), kinematics only. All three joints rotate about
  the world z axis, so the arm moves in the plane z = 0. Link lengths l1, l2, l3 =
  1.2, 1.0, 0.8 m (reach 3.0 m); the end effector "tool" is the tip of link 3.
  Forward kinematics: x = sum_i l_i cos(q1 + ... + q_i), y = sum_i l_i sin(q1 + ... + q_i).
  Joint limits +-170 deg. Effort and velocity limits are not modelled (0).

  Position IK (2-D task, 3 joints) has a one-dimensional self-motion manifold; redundancy is
  resolved towards the default pose q* = default_q with the diagonal weight W = ik_weights
  (identity here; the paper's weighted variant is W = diag(4, 1, 1)).

  task_grid: the paper's 16 x 16 grid, 0.1 m apart (1.5 m x 1.5 m), centred at (1.6, 0, 0):
  x in [0.85, 2.35], y in [-0.75, 0.75]. Checked by brute force along the self-motion manifold
  for W = I and W = diag(4, 1, 1): at every grid point the constrained minimiser is unique
  (the next local minimum is >= 3 rad^2 worse), the smallest singular value of the 2 x 3
  position Jacobian there is >= 0.75 m, all joints stay within +-130 deg, and neighbouring
  grid points' solutions differ by < 8 deg.
-->
<robot name="planar3">
  <motionlatent>
    <default_q value="-0.9 1.9 0.7"/>
    <ik_weights value="1 1 1"/>
    <task_grid centre="1.6 0 0" spacing="0.1" shape="16 16" plane="xy"/>
  </motionlatent>

  <link name="base_link"/>
  <link name="link1"/>
  <link name="link2"/>
  <link name="link3"/>
  <link name="tool"/>

  <joint name="shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="0" velocity="0"/>
  </joint>
  <joint name="elbow1" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.2 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="0" velocity="0"/>
  </joint>
  <joint name="elbow2" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="0" velocity="0"/>
  </joint>
  <joint name="tool" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0.8 0 0" rpy="0 0 0"/>
  </joint>
</robot>
