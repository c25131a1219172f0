<?xml version="1.0"?>
<!--
  Shadow Dexterous Hand (E series), right hand, rooted at the palm (no forearm, no wrist), standard fingertips.
  Kinematics after Shadow's sr_description (sr_common, 2022 xacros; the same numbers as MuJoCo Menagerie's
  shadow_hand): FF, MF, RF with J4 (ab/adduction), J3 (MCP), J2 (PIP), J1 (DIP); LF with the metacarpal joint
  LFJ5 (tilted axis, 35 degrees from palm z toward +x) before them; the thumb TH with THJ5 (base rotation, frame
  tilted 45 degrees about y), THJ4, THJ3, THJ2, THJ1. Fixed tip frames 26 mm beyond J1 (27.5 mm for the thumb).
  The FF chain is exactly robots/shadow_ff.urdf's. On the real hand J1 and J2 of FF, MF, RF and LF are coupled
  by one motor (a transmission, not a mimic tag); here, as in the paper, they are independent.
  Palm frame: +z toward the fingertips, +x toward the thumb side, -y palm side. Lengths in metres, limits in
  radians. Visuals are simplified (boxes, cylinders, spheres); inertials are plausible estimates (uniform
  solids of the visual shapes), not Shadow's data.
-->
<robot name="shadow_hand_right">
  <material name="grey"><color rgba="0.6 0.6 0.65 1.0"/></material>
  <material name="dark"><color rgba="0.2 0.2 0.25 1.0"/></material>

  <link name="rh_palm">
    <visual>
      <origin xyz="0.0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.09 0.022 0.1"/></geometry>
      <material name="dark"/>
    </visual>
    <inertial>
      <origin xyz="0.0 0 0.05" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.000262" ixy="0" ixz="0" iyy="0.000453" iyz="0" izz="0.000215"/>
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
      <inertia ixx="2.29e-07" ixy="0" ixz="0" iyy="2.29e-07" iyz="0" izz="1.96e-07"/>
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
      <mass value="0.03"/>
      <inertia ixx="5.67e-06" ixy="0" ixz="0" iyy="5.67e-06" iyz="0" izz="1.21e-06"/>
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
      <inertia ixx="1.16e-06" ixy="0" ixz="0" iyy="1.16e-06" iyz="0" izz="5.44e-07"/>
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
      <inertia ixx="7.45e-07" ixy="0" ixz="0" iyy="7.45e-07" iyz="0" izz="3.37e-07"/>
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
      <inertia ixx="1.41e-08" ixy="0" ixz="0" iyy="1.41e-08" iyz="0" izz="2.81e-08"/>
    </inertial>
  </link>

  <link name="rh_mfknuckle">
    <visual>
      <origin xyz="0 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.007" length="0.014"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.008"/>
      <inertia ixx="2.29e-07" ixy="0" ixz="0" iyy="2.29e-07" iyz="0" izz="1.96e-07"/>
    </inertial>
  </link>

  <link name="rh_mfproximal">
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.009" length="0.045"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="5.67e-06" ixy="0" ixz="0" iyy="5.67e-06" iyz="0" izz="1.21e-06"/>
    </inertial>
  </link>

  <link name="rh_mfmiddle">
    <visual>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.008" length="0.025"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <mass value="0.017"/>
      <inertia ixx="1.16e-06" ixy="0" ixz="0" iyy="1.16e-06" iyz="0" izz="5.44e-07"/>
    </inertial>
  </link>

  <link name="rh_mfdistal">
    <visual>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0075" length="0.024"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="7.45e-07" ixy="0" ixz="0" iyy="7.45e-07" iyz="0" izz="3.37e-07"/>
    </inertial>
  </link>

  <link name="rh_mftip">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.0075"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.41e-08" ixy="0" ixz="0" iyy="1.41e-08" iyz="0" izz="2.81e-08"/>
    </inertial>
  </link>

  <link name="rh_rfknuckle">
    <visual>
      <origin xyz="0 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.007" length="0.014"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.008"/>
      <inertia ixx="2.29e-07" ixy="0" ixz="0" iyy="2.29e-07" iyz="0" izz="1.96e-07"/>
    </inertial>
  </link>

  <link name="rh_rfproximal">
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.009" length="0.045"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="5.67e-06" ixy="0" ixz="0" iyy="5.67e-06" iyz="0" izz="1.21e-06"/>
    </inertial>
  </link>

  <link name="rh_rfmiddle">
    <visual>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.008" length="0.025"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <mass value="0.017"/>
      <inertia ixx="1.16e-06" ixy="0" ixz="0" iyy="1.16e-06" iyz="0" izz="5.44e-07"/>
    </inertial>
  </link>

  <link name="rh_rfdistal">
    <visual>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0075" length="0.024"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="7.45e-07" ixy="0" ixz="0" iyy="7.45e-07" iyz="0" izz="3.37e-07"/>
    </inertial>
  </link>

  <link name="rh_rftip">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.0075"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.41e-08" ixy="0" ixz="0" iyy="1.41e-08" iyz="0" izz="2.81e-08"/>
    </inertial>
  </link>

  <link name="rh_lfmetacarpal">
    <visual>
      <origin xyz="0 0 0.032895" rpy="0 0 0"/>
      <geometry><cylinder radius="0.009" length="0.06579"/></geometry>
      <material name="dark"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.032895" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="1.14e-05" ixy="0" ixz="0" iyy="1.14e-05" iyz="0" izz="1.21e-06"/>
    </inertial>
  </link>

  <link name="rh_lfknuckle">
    <visual>
      <origin xyz="0 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.007" length="0.014"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.008"/>
      <inertia ixx="2.29e-07" ixy="0" ixz="0" iyy="2.29e-07" iyz="0" izz="1.96e-07"/>
    </inertial>
  </link>

  <link name="rh_lfproximal">
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.009" length="0.045"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="5.67e-06" ixy="0" ixz="0" iyy="5.67e-06" iyz="0" izz="1.21e-06"/>
    </inertial>
  </link>

  <link name="rh_lfmiddle">
    <visual>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.008" length="0.025"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.0125" rpy="0 0 0"/>
      <mass value="0.017"/>
      <inertia ixx="1.16e-06" ixy="0" ixz="0" iyy="1.16e-06" iyz="0" izz="5.44e-07"/>
    </inertial>
  </link>

  <link name="rh_lfdistal">
    <visual>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0075" length="0.024"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.012" rpy="0 0 0"/>
      <mass value="0.012"/>
      <inertia ixx="7.45e-07" ixy="0" ixz="0" iyy="7.45e-07" iyz="0" izz="3.37e-07"/>
    </inertial>
  </link>

  <link name="rh_lftip">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.0075"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.41e-08" ixy="0" ixz="0" iyy="1.41e-08" iyz="0" izz="2.81e-08"/>
    </inertial>
  </link>

  <link name="rh_thbase">
    <visual>
      <origin xyz="0 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.007" length="0.014"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.008"/>
      <inertia ixx="2.29e-07" ixy="0" ixz="0" iyy="2.29e-07" iyz="0" izz="1.96e-07"/>
    </inertial>
  </link>

  <link name="rh_thproximal">
    <visual>
      <origin xyz="0 0 0.019" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0095" length="0.038"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.019" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="4.29e-06" ixy="0" ixz="0" iyy="4.29e-06" iyz="0" izz="1.35e-06"/>
    </inertial>
  </link>

  <link name="rh_thhub">
    <visual>
      <origin xyz="0 0 0" rpy="0 1.570796 0"/>
      <geometry><cylinder radius="0.007" length="0.014"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.008"/>
      <inertia ixx="2.29e-07" ixy="0" ixz="0" iyy="2.29e-07" iyz="0" izz="1.96e-07"/>
    </inertial>
  </link>

  <link name="rh_thmiddle">
    <visual>
      <origin xyz="0 0 0.016" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0085" length="0.032"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.016" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.07e-06" ixy="0" ixz="0" iyy="2.07e-06" iyz="0" izz="7.23e-07"/>
    </inertial>
  </link>

  <link name="rh_thdistal">
    <visual>
      <origin xyz="0 0 0.01325" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0078" length="0.0265"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.01325" rpy="0 0 0"/>
      <mass value="0.014"/>
      <inertia ixx="1.03e-06" ixy="0" ixz="0" iyy="1.03e-06" iyz="0" izz="4.26e-07"/>
    </inertial>
  </link>

  <link name="rh_thtip">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.0075"/></geometry>
      <material name="grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.41e-08" ixy="0" ixz="0" iyy="1.41e-08" iyz="0" izz="2.81e-08"/>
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

  <joint name="rh_MFJ4" type="revolute">
    <parent link="rh_palm"/>
    <child link="rh_mfknuckle"/>
    <origin xyz="0.011 0 0.099" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.349066" upper="0.349066" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_MFJ3" type="revolute">
    <parent link="rh_mfknuckle"/>
    <child link="rh_mfproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_MFJ2" type="revolute">
    <parent link="rh_mfproximal"/>
    <child link="rh_mfmiddle"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_MFJ1" type="revolute">
    <parent link="rh_mfmiddle"/>
    <child link="rh_mfdistal"/>
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_MFtip" type="fixed">
    <parent link="rh_mfdistal"/>
    <child link="rh_mftip"/>
    <origin xyz="0 0 0.026" rpy="0 0 0"/>
  </joint>

  <joint name="rh_RFJ4" type="revolute">
    <parent link="rh_palm"/>
    <child link="rh_rfknuckle"/>
    <origin xyz="-0.011 0 0.095" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.349066" upper="0.349066" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_RFJ3" type="revolute">
    <parent link="rh_rfknuckle"/>
    <child link="rh_rfproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_RFJ2" type="revolute">
    <parent link="rh_rfproximal"/>
    <child link="rh_rfmiddle"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_RFJ1" type="revolute">
    <parent link="rh_rfmiddle"/>
    <child link="rh_rfdistal"/>
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_RFtip" type="fixed">
    <parent link="rh_rfdistal"/>
    <child link="rh_rftip"/>
    <origin xyz="0 0 0.026" rpy="0 0 0"/>
  </joint>

  <joint name="rh_LFJ5" type="revolute">
    <parent link="rh_palm"/>
    <child link="rh_lfmetacarpal"/>
    <origin xyz="-0.033 0 0.02071" rpy="0 0 0"/>
    <axis xyz="0.573576436 0 0.819152044"/>
    <limit lower="0" upper="0.785398" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_LFJ4" type="revolute">
    <parent link="rh_lfmetacarpal"/>
    <child link="rh_lfknuckle"/>
    <origin xyz="0 0 0.06579" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.349066" upper="0.349066" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_LFJ3" type="revolute">
    <parent link="rh_lfknuckle"/>
    <child link="rh_lfproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_LFJ2" type="revolute">
    <parent link="rh_lfproximal"/>
    <child link="rh_lfmiddle"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_LFJ1" type="revolute">
    <parent link="rh_lfmiddle"/>
    <child link="rh_lfdistal"/>
    <origin xyz="0 0 0.025" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.570796" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_LFtip" type="fixed">
    <parent link="rh_lfdistal"/>
    <child link="rh_lftip"/>
    <origin xyz="0 0 0.026" rpy="0 0 0"/>
  </joint>

  <joint name="rh_THJ5" type="revolute">
    <parent link="rh_palm"/>
    <child link="rh_thbase"/>
    <origin xyz="0.034 -0.00858 0.029" rpy="0 0.7853981633974483 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.047198" upper="1.047198" effort="5.0" velocity="4.0"/>
  </joint>

  <joint name="rh_THJ4" type="revolute">
    <parent link="rh_thbase"/>
    <child link="rh_thproximal"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.221730" effort="3.0" velocity="4.0"/>
  </joint>

  <joint name="rh_THJ3" type="revolute">
    <parent link="rh_thproximal"/>
    <child link="rh_thhub"/>
    <origin xyz="0 0 0.038" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.209440" upper="0.209440" effort="2.0" velocity="4.0"/>
  </joint>

  <joint name="rh_THJ2" type="revolute">
    <parent link="rh_thhub"/>
    <child link="rh_thmiddle"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.698132" upper="0.698132" effort="2.0" velocity="2.0"/>
  </joint>

  <joint name="rh_THJ1" type="revolute">
    <parent link="rh_thmiddle"/>
    <child link="rh_thdistal"/>
    <origin xyz="0 0 0.032" rpy="0 0 -1.5707963267948966"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.261799" upper="1.570796" effort="1.0" velocity="4.0"/>
  </joint>

  <joint name="rh_THtip" type="fixed">
    <parent link="rh_thdistal"/>
    <child link="rh_thtip"/>
    <origin xyz="0 0 0.0275" rpy="0 0 0"/>
  </joint>
</robot>
