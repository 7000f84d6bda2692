<?xml version="1.0"?>
<!--
  PUMA 560, kinematics only, built from the standard Denavit-Hartenberg table of Corke's
  Robotics Toolbox model (mdl_puma560 / rtb.models.DH.Puma560):

     i   a_i [m]   d_i [m]   alpha_i    joint limits [deg]
     1   0         0         +90        -160 .. 160
     2   0.4318    0           0         -45 .. 225
     3   0.0203    0.15005   -90        -225 ..  45
     4   0         0.4318    +90        -110 .. 170
     5   0         0         -90        -100 .. 100
     6   0         0           0        -266 .. 266

  Documented choice: no pedestal (d1 = 0), so the shoulder sits at the world origin and the
  plane z = 0 is the shoulder height. No tool offset: the end effector "flange" is the
  origin of DH frame 6, which is also the wrist centre (d6 = 0). Sanity values:
  q = 0 -> (0.4521, -0.15005, 0.4318); q = (0, pi/2, -pi/2, 0, 0, 0) -> (0.0203, -0.15005, 0.8636).

  Frame layout: joint i rotates about z of link_i; its <origin> is the constant part
  Tz(d) Tx(a) Rx(alpha) of DH row i-1 (identity for joint 1), so that
  T(flange) = prod_i Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i), and link_i is DH frame i-1
  rotated by q_i. Angles are in radians written to full double precision.

  Effort and velocity limits are not modelled (kinematic model); the URDF schema requires the
  attributes, so they are 0.

  The <motionlatent> element holds the IK defaults and task metadata read by
  motionlatent.Robot (schema in motionlatent/kinematics/__init__.py); URDF parsers ignore it.
  default_q is the paper's default pose q*: elbow up, forearm pointing down and forward,
  wrist bent by -45 deg so that the tool (flange z axis) points straight down. Its rotation is
  the default end-effector rotation of the PUMA experiments. It lies on the right-handed,
  elbow-up, non-flipped-wrist branch in the convention of Paul & Zhang (1986) / Corke's
  ikine6s ('r', 'u', 'n'; 'n' means sin(q5) < 0 in this DH model).
  task_grid: a 16 x 16 grid, 0.027 m apart, in the plane z = 0, centred at (0.62, 0, 0);
  every point is reachable at the default rotation on the default branch with >= 11 deg
  margin to every joint limit, to the stretched-elbow singularity and to |q5| = 0.
  workspace_box: an axis-aligned box in which every point is reachable the same way with
  >= 11 deg margins (for reaches and figure-8s at the default rotation).
-->
<robot name="puma560">
  <motionlatent>
    <default_q value="0 0.7853981633974483 -3.141592653589793 0 -0.7853981633974483 0"/>
    <ik_weights value="1 1 1 1 1 1"/>
    <arm_branch righty="true" elbow_up="true" wrist_flip="false"/>
    <task_grid centre="0.62 0 0" spacing="0.027" shape="16 16" plane="xy"/>
    <workspace_box min="0.50 -0.30 -0.30" max="0.75 0.30 0.20"/>
  </motionlatent>

  <link name="base_link"/>
  <link name="link1"/>
  <link name="link2"/>
  <link name="link3"/>
  <link name="link4"/>
  <link name="link5"/>
  <link name="link6"/>
  <link name="flange"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.792526803190927" upper="2.792526803190927" effort="0" velocity="0"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.7853981633974483" upper="3.9269908169872414" effort="0" velocity="0"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4318 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.9269908169872414" upper="0.7853981633974483" effort="0" velocity="0"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.0203 0 0.15005" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.9198621771937625" upper="2.9670597283903604" effort="0" velocity="0"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.4318" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7453292519943295" upper="1.7453292519943295" effort="0" velocity="0"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.642575810304916" upper="4.642575810304916" effort="0" velocity="0"/>
  </joint>
  <joint name="flange" type="fixed">
    <parent link="link6"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
