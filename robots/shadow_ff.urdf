<?xml version="1.0"?>
<!--
  Shadow Dexterous Hand, right hand, first finger (FF), standard fingertip.
  Kinematics after Shadow's sr_description: root link rh_palm, four revolute joints
  (FFJ4 ab/adduction, FFJ3 MCP, FFJ2 PIP, FFJ1 DIP flexion) and a fixed tip frame rh_fftip.
  Palm frame: +z toward the fingertips, +x toward the thumb side, -y palm side.
  Lengths in metres, limits in radians. Visual geometry is simplified (cylinders, a sphere tip);
  inertials are plausible estimates (uniform solids of the visual shapes), not Shadow's data.
-->
<robot name="shadow_ff">
  <material name="grey"><color rgba="0.6 0.6 0.65 1.0"/></material>
  <material name="dark"><color rgba="0.2 0.2 0.25 1.0"/></material>

  <link name="rh_palm">
    <visual>
      <origin xyz="0.011 0 0.0475" rpy="0 0 0"/>
      <geometry><box size="0.084 0.022 0.095"/></geometry>
      <material name="dark"/>
    </visual>
    <inertial>
      <origin xyz="0.011 0 0.0475" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.000238" ixy="0" ixz="0" iyy="0.000402" iyz="0" izz="0.000189"/>
    </inertial>
  </link>

  <link name="rh_ffknuckle">
    <visual>
      <origin xyz="0 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.007" length="0.014"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.008"/>
      <inertia ixx="0.00000026" ixy="0" ixz="0" iyy="0.00000026" iyz="0" izz="0.00000020"/>
    </inertial>
  </link>

  <link name="rh_ffproximal">
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.009" length="0.045"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <mass value="0.030"/>
      <inertia ixx="0.0000057" ixy="0" ixz="0" iyy="0.0000057" iyz="0" izz="0.0000012"/>
    </inertial>
  </link>

  <link name="rh_ffmiddle">
    <visual>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.008" length="0.025"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <mass value="0.017"/>
      <inertia ixx="0.0000012" ixy="0" ixz="0" iyy="0.0000012" iyz="0" izz="0.00000054"/>
    </inertial>
  </link>

  <link name="rh_ffdistal">
    <visual>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0075" length="0.024"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="0.00000075" ixy="0" ixz="0" iyy="0.00000075" iyz="0" izz="0.00000034"/>
    </inertial>
  </link>

  <link name="rh_fftip">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.0075"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="0.00000002" ixy="0" ixz="0" iyy="0.00000002" iyz="0" izz="0.00000002"/>
    </inertial>
  </link>

  <joint name="rh_FFJ4" type="revolute">
    <parent link="rh_palm"/>
    <child link="rh_ffknuckle"/>
    <origin xyz="0.033 0 0.095" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.349066" upper="0.349066" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_FFJ3" type="revolute">
    <parent link="rh_ffknuckle"/>
    <child link="rh_ffproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_FFJ2" type="revolute">
    <parent link="rh_ffproximal"/>
    <child link="rh_ffmiddle"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_FFJ1" type="revolute">
    <parent link="rh_ffmiddle"/>
    <child link="rh_ffdistal"/>
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_FFtip" type="fixed">
    <parent link="rh_ffdistal"/>
    <child link="rh_fftip"/>
    <origin xyz="0 0 0.026" rpy="0 0 0"/>
  </joint>
</robot>
