<?xml version="1.0"?>
<!--
  A toy two-finger hand for the tests, made up for cortex_ik: what real hand URDFs do that the Shadow files do not.
  Finger "a": a fixed mount with a rotated frame between the palm and the finger, then a1 (ab/adduction),
  a2 (flexion) and a3, a mimic of a2 (a3 = 0.8 a2 + 0.05, so a2's range narrows to [0, 1.1875] rad).
  Finger "b": joints named by plain numbers, a skewed first axis, a rotated mount and a rotated middle frame.
  Also: a sensor branch with its own joint (on no finger's path), and mesh visuals whose files do not exist.
-->
<robot name="toy_hand">
  <link name="palm">
    <visual><geometry><mesh filename="package://no_such_package/meshes/palm.stl"/></geometry></visual>
  </link>
  <link name="a_mount"/>
  <link name="a_prox">
    <visual><geometry><mesh filename="meshes/missing_proximal.dae" scale="0.001 0.001 0.001"/></geometry></visual>
  </link>
  <link name="a_mid"/>
  <link name="a_dist"/>
  <link name="a_tip"/>
  <link name="b_mount"/>
  <link name="b_prox"/>
  <link name="b_mid"/>
  <link name="b_dist"/>
  <link name="b_tip"/>
  <link name="sensor"/>

  <joint name="palm_to_a" type="fixed">
    <parent link="palm"/><child link="a_mount"/>
    <origin xyz="0.02 0 0.08" rpy="0 0 0.2"/>
  </joint>
  <joint name="a1" type="revolute">
    <parent link="a_mount"/><child link="a_prox"/>
    <origin xyz="0 0 0.005" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-0.4" upper="0.4" effort="1" velocity="1"/>
  </joint>
  <joint name="a2" type="revolute">
    <parent link="a_prox"/><child link="a_mid"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1.5" effort="1" velocity="1"/>
  </joint>
  <joint name="a3" type="revolute">
    <parent link="a_mid"/><child link="a_dist"/>
    <origin xyz="0 0 0.03" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1.0" effort="1" velocity="1"/>
    <mimic joint="a2" multiplier="0.8" offset="0.05"/>
  </joint>
  <joint name="a_tip_joint" type="fixed">
    <parent link="a_dist"/><child link="a_tip"/>
    <origin xyz="0 0 0.02" rpy="0 0 0"/>
  </joint>

  <joint name="palm_to_b" type="fixed">
    <parent link="palm"/><child link="b_mount"/>
    <origin xyz="-0.03 -0.01 0.03" rpy="0.3 -0.5 0.7"/>
  </joint>
  <joint name="0" type="revolute">
    <parent link="b_mount"/><child link="b_prox"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0.2 0.3 0.9"/>
    <limit lower="-1.0" upper="1.0" effort="1" velocity="1"/>
  </joint>
  <joint name="1" type="revolute">
    <parent link="b_prox"/><child link="b_mid"/>
    <origin xyz="0 0 0.035" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.2" upper="1.2" effort="1" velocity="1"/>
  </joint>
  <joint name="2" type="revolute">
    <parent link="b_mid"/><child link="b_dist"/>
    <origin xyz="0 0.005 0.03" rpy="0.1 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="1.3" effort="1" velocity="1"/>
  </joint>
  <joint name="b_tip_joint" type="fixed">
    <parent link="b_dist"/><child link="b_tip"/>
    <origin xyz="0 0 0.022" rpy="0 0 0"/>
  </joint>

  <joint name="sensor_joint" type="revolute">
    <parent link="palm"/><child link="sensor"/>
    <origin xyz="0 0.01 0.01" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
</robot>
