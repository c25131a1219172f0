<?xml version="1.0"?>
<!--
  LEAP Hand (right): kinematics only, written for cortex_ik's benchmarks from the joint table of the maker's public
  description (as republished in the dex-urdf collection). Joint and link names, origins, axes, limits and mimic
  tags are the published ones; no meshes, visuals or inertials. Not a replacement for the maker's file.
-->
<robot name="leap_right_min">
  <link name="base"/><link name="palm_lower"/>
  <link name="mcp_joint"/><link name="pip"/><link name="dip"/><link name="fingertip"/>
  <link name="mcp_joint_2"/><link name="pip_2"/><link name="dip_2"/><link name="fingertip_2"/>
  <link name="mcp_joint_3"/><link name="pip_3"/><link name="dip_3"/><link name="fingertip_3"/>
  <link name="thumb_temp_base"/><link name="thumb_pip"/><link name="thumb_dip"/><link name="thumb_fingertip"/>
  <link name="thumb_tip_head"/><link name="index_tip_head"/><link name="middle_tip_head"/><link name="ring_tip_head"/>
  <joint name="base_joint" type="fixed"><parent link="base"/><child link="palm_lower"/><origin xyz="0 0.038 0.098" rpy="0 -1.57079 0"/></joint>
  <joint name="1" type="revolute"><origin xyz="-0.0070 0.0230 -0.0187" rpy="1.57079 1.57079 0"/><parent link="palm_lower"/><child link="mcp_joint"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-0.314" upper="2.23"/></joint>
  <joint name="0" type="revolute"><origin xyz="-0.0122 0.03810 0.01450" rpy="-1.57079 0 1.57079"/><parent link="mcp_joint"/><child link="pip"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-1.047" upper="1.047"/></joint>
  <joint name="2" type="revolute"><origin xyz="0.015 0.0143 -0.013" rpy="1.57079 -1.57079 0"/><parent link="pip"/><child link="dip"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-0.506" upper="1.885"/></joint>
  <joint name="3" type="revolute"><origin xyz="0 -0.0361 0.0002" rpy="0 0 0"/><parent link="dip"/><child link="fingertip"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-0.366" upper="2.042"/></joint>
  <joint name="5" type="revolute"><origin xyz="-0.0071 -0.0224 -0.0187" rpy="1.57079 1.57079 0"/><parent link="palm_lower"/><child link="mcp_joint_2"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-0.314" upper="2.23"/></joint>
  <joint name="4" type="revolute"><origin xyz="-0.0122 0.0381 0.0145" rpy="-1.57079 0 1.57079"/><parent link="mcp_joint_2"/><child link="pip_2"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-1.047" upper="1.047"/></joint>
  <joint name="6" type="revolute"><origin xyz="0.015 0.0143 -0.013" rpy="1.57079 -1.57079 0"/><parent link="pip_2"/><child link="dip_2"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-0.506" upper="1.885"/></joint>
  <joint name="7" type="revolute"><origin xyz="0 -0.0361 0.0002" rpy="0 0 0"/><parent link="dip_2"/><child link="fingertip_2"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-0.366" upper="2.042"/></joint>
  <joint name="9" type="revolute"><origin xyz="-0.00709 -0.0678 -0.0187" rpy="1.57079 1.57079 0"/><parent link="palm_lower"/><child link="mcp_joint_3"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-0.314" upper="2.23"/></joint>
  <joint name="8" type="revolute"><origin xyz="-0.0122 0.0381 0.0145" rpy="-1.57079 0 1.57079"/><parent link="mcp_joint_3"/><child link="pip_3"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-1.047" upper="1.047"/></joint>
  <joint name="10" type="revolute"><origin xyz="0.015 0.0143 -0.013" rpy="1.57079 -1.57079 0"/><parent link="pip_3"/><child link="dip_3"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-0.506" upper="1.885"/></joint>
  <joint name="11" type="revolute"><origin xyz="0 -0.03609 0.0002" rpy="0 0 0"/><parent link="dip_3"/><child link="fingertip_3"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-0.366" upper="2.042"/></joint>
  <joint name="12" type="revolute"><origin xyz="-0.0693 -0.0012 -0.0216" rpy="0 1.57079 0"/><parent link="palm_lower"/><child link="thumb_temp_base"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-0.349" upper="2.094"/></joint>
  <joint name="13" type="revolute"><origin xyz="0 0.0143 -0.013" rpy="1.57079 -1.57079 0"/><parent link="thumb_temp_base"/><child link="thumb_pip"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-0.47" upper="2.443"/></joint>
  <joint name="14" type="revolute"><origin xyz="0 0.0145 -0.017" rpy="-1.57079 0 0"/><parent link="thumb_pip"/><child link="thumb_dip"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-1.20" upper="1.90"/></joint>
  <joint name="15" type="revolute"><origin xyz="0 0.0466 0.0002" rpy="0 0 3.14159"/><parent link="thumb_dip"/><child link="thumb_fingertip"/><axis xyz="0 0 -1"/><limit effort="0.95" velocity="8.48" lower="-1.34" upper="1.88"/></joint>
  <joint name="thumb_tip" type="fixed"><parent link="thumb_fingertip"/><child link="thumb_tip_head"/><origin rpy="0 0 0" xyz="0 -0.06 -0.015"/></joint>
  <joint name="index_tip" type="fixed"><parent link="fingertip"/><child link="index_tip_head"/><origin rpy="0 0 0" xyz="0 -0.048 0.015"/></joint>
  <joint name="middle_tip" type="fixed"><parent link="fingertip_2"/><child link="middle_tip_head"/><origin rpy="0 0 0" xyz="0 -0.048 0.015"/></joint>
  <joint name="ring_tip" type="fixed"><parent link="fingertip_3"/><child link="ring_tip_head"/><origin rpy="0 0 0" xyz="0 -0.048 0.015"/></joint>
</robot>
