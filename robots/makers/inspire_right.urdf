<?xml version="1.0"?>
<!--
  Inspire RH56 hand (right): kinematics only, written for cortex_ik's benchmarks from the joint table of the maker's public
  description (as republished in the dex-urdf collection). Joint and link names, origins, axes, limits and mimic
  tags are the published ones; no meshes, visuals or inertials. Not a replacement for the maker's file.
-->
<robot name="inspire_right_min">
  <link name="base"/><link name="hand_base_link"/>
  <link name="thumb_proximal_base"/><link name="thumb_proximal"/><link name="thumb_intermediate"/><link name="thumb_distal"/>
  <link name="index_proximal"/><link name="index_intermediate"/>
  <link name="middle_proximal"/><link name="middle_intermediate"/>
  <link name="ring_proximal"/><link name="ring_intermediate"/>
  <link name="pinky_proximal"/><link name="pinky_intermediate"/>
  <link name="thumb_tip"/><link name="index_tip"/><link name="middle_tip"/><link name="ring_tip"/><link name="pinky_tip"/>
  <joint name="base_joint" type="fixed"><parent link="base"/><child link="hand_base_link"/><origin xyz="0 0 0" rpy="-1.57079 0 3.14159"/></joint>
  <joint name="thumb_proximal_yaw_joint" type="revolute"><origin xyz="-0.01696 -0.0691 -0.02045" rpy="1.5708 -1.5708 0"/><parent link="hand_base_link"/><child link="thumb_proximal_base"/><axis xyz="0 0 -1"/><limit lower="0.0" upper="1.308" effort="1" velocity="0.5"/></joint>
  <joint name="thumb_proximal_pitch_joint" type="revolute"><origin xyz="-0.0088099 0.010892 -0.00925" rpy="1.5708 0 2.8587"/><parent link="thumb_proximal_base"/><child link="thumb_proximal"/><axis xyz="0 0 1"/><limit lower="0" upper="0.6" effort="1" velocity="0.5"/></joint>
  <joint name="thumb_intermediate_joint" type="revolute"><origin xyz="0.04407 0.034553 -0.0008" rpy="0 0 0"/><parent link="thumb_proximal"/><child link="thumb_intermediate"/><axis xyz="0 0 1"/><limit lower="0" upper="0.8" effort="1" velocity="0.5"/><mimic joint="thumb_proximal_pitch_joint" multiplier="1.334" offset="0"/></joint>
  <joint name="thumb_distal_joint" type="revolute"><origin xyz="0.020248 0.010156 -0.0012" rpy="0 0 0"/><parent link="thumb_intermediate"/><child link="thumb_distal"/><axis xyz="0 0 1"/><limit lower="0" upper="0.4" effort="1" velocity="0.5"/><mimic joint="thumb_proximal_pitch_joint" multiplier="0.667" offset="0"/></joint>
  <joint name="index_proximal_joint" type="revolute"><origin xyz="0.00028533 -0.13653 -0.032268" rpy="-3.1067 0 0"/><parent link="hand_base_link"/><child link="index_proximal"/><axis xyz="0 0 1"/><limit lower="0" upper="1.47" effort="1" velocity="0.5"/></joint>
  <joint name="index_intermediate_joint" type="revolute"><origin xyz="-0.0026138 0.032026 -0.001" rpy="0 0 0"/><parent link="index_proximal"/><child link="index_intermediate"/><axis xyz="0 0 1"/><limit lower="-0.04545" upper="1.56" effort="1" velocity="0.5"/><mimic joint="index_proximal_joint" multiplier="1.06399" offset="-0.04545"/></joint>
  <joint name="middle_proximal_joint" type="revolute"><origin xyz="0.00028533 -0.1371 -0.01295" rpy="-3.1416 0 0"/><parent link="hand_base_link"/><child link="middle_proximal"/><axis xyz="0 0 1"/><limit lower="0" upper="1.47" effort="1" velocity="0.5"/></joint>
  <joint name="middle_intermediate_joint" type="revolute"><origin xyz="-0.0024229 0.032041 -0.001" rpy="0 0 0"/><parent link="middle_proximal"/><child link="middle_intermediate"/><axis xyz="0 0 1"/><limit lower="-0.04545" upper="1.56" effort="1" velocity="0.5"/><mimic joint="middle_proximal_joint" multiplier="1.06399" offset="-0.04545"/></joint>
  <joint name="ring_proximal_joint" type="revolute"><origin xyz="0.00028533 -0.13691 0.0062872" rpy="3.0892 0 0"/><parent link="hand_base_link"/><child link="ring_proximal"/><axis xyz="0 0 1"/><limit lower="0" upper="1.47" effort="1" velocity="0.5"/></joint>
  <joint name="ring_intermediate_joint" type="revolute"><origin xyz="-0.0024229 0.032041 -0.001" rpy="0 0 0"/><parent link="ring_proximal"/><child link="ring_intermediate"/><axis xyz="0 0 1"/><limit lower="-0.04545" upper="1.56" effort="1" velocity="0.5"/><mimic joint="ring_proximal_joint" multiplier="1.06399" offset="-0.04545"/></joint>
  <joint name="pinky_proximal_joint" type="revolute"><origin xyz="0.00028533 -0.13571 0.025488" rpy="3.0369 0 0"/><parent link="hand_base_link"/><child link="pinky_proximal"/><axis xyz="0 0 1"/><limit lower="0" upper="1.47" effort="1" velocity="0.5"/></joint>
  <joint name="pinky_intermediate_joint" type="revolute"><origin xyz="-0.0024229 0.032041 -0.001" rpy="0 0 0"/><parent link="pinky_proximal"/><child link="pinky_intermediate"/><axis xyz="0 0 1"/><limit lower="-0.04545" upper="1.56" effort="1" velocity="0.5"/><mimic joint="pinky_proximal_joint" multiplier="1.06399" offset="-0.04545"/></joint>
  <joint name="thumb_tip_joint" type="fixed"><origin xyz="0.0202 0.0140 -0.006" rpy="0 0 0"/><parent link="thumb_distal"/><child link="thumb_tip"/></joint>
  <joint name="index_tip_joint" type="fixed"><origin xyz="-0.0008 0.045 -0.005" rpy="0 0 0"/><parent link="index_intermediate"/><child link="index_tip"/></joint>
  <joint name="middle_tip_joint" type="fixed"><origin xyz="-0.001 0.048 -0.005" rpy="0 0 0"/><parent link="middle_intermediate"/><child link="middle_tip"/></joint>
  <joint name="ring_tip_joint" type="fixed"><origin xyz="-0.0008 0.045 -0.005" rpy="0 0 0"/><parent link="ring_intermediate"/><child link="ring_tip"/></joint>
  <joint name="pinky_tip_joint" type="fixed"><origin xyz="-0.0008 0.037 -0.005" rpy="0 0 0"/><parent link="pinky_intermediate"/><child link="pinky_tip"/></joint>
</robot>
