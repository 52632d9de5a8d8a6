<?xml version="1.0"?>
<!--
  Franka Emika Panda, kinematics only (no meshes, inertias or collision geometry): the chain
  panda_link0 (robot base) .. panda_link8 (flange) for handeyed's SerialChain::FromUrdfFile.

  Written by hand from the kinematic parameters Franka publishes (modified / Craig DH):
    joint  a (m)     d (m)   alpha (rad)
      1    0         0.333   0
      2    0         0       -pi/2
      3    0         0.316   pi/2
      4    0.0825    0       pi/2
      5   -0.0825    0.384   -pi/2
      6    0         0       pi/2
      7    0.088     0       pi/2
    flange           0.107   0
  Row i is Rx(alpha) Tx(a) Rz(q_i) Tz(d) = Rx(alpha) Tx(a) Tz(d) Rz(q_i) (Rz and Tz commute),
  so joint i has rpy = (alpha 0 0) and xyz = Rx(alpha) (a, 0, d) = (a, -d sin(alpha),
  d cos(alpha)), and rotates about its frame's z: joint1 xyz 0 0 0.333, joint3 0 -0.316 0,
  joint5 -0.0825 0.384 0. pi/2 is written to 17 digits so that the
  URDF and the DH table agree to ~1e-16.
  Limits (rad) from the Franka datasheet. At q = 0 the flange is at (0.088, 0, 0.926) m,
  rotated by pi about the base x axis (q4 = 0 lies just outside its limits).
-->
<robot name="panda">
  <link name="panda_link0"/>
  <link name="panda_link1"/>
  <link name="panda_link2"/>
  <link name="panda_link3"/>
  <link name="panda_link4"/>
  <link name="panda_link5"/>
  <link name="panda_link6"/>
  <link name="panda_link7"/>
  <link name="panda_link8"/>

  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.1750"/>
  </joint>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.1750"/>
  </joint>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.1750"/>
  </joint>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.1750"/>
  </joint>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.6100"/>
  </joint>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.6100"/>
  </joint>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.6100"/>
  </joint>
  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
</robot>
