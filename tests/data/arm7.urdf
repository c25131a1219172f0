<?xml version="1.0"?>
<!--
  A 7-joint arm made up for the cortex_ik tests (any serial chain must train, evaluate and reach): joint names
  A1..A7, alternating vertical and horizontal axes like a lightweight collaborative arm, limits of +-170 and
  +-120 degrees. At mid-range (all zero) it stands straight up: its outstretched singularity.
-->
<robot name="arm7">
  <link name="base"/>
  <link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/><link name="l5"/><link name="l6"/>
  <link name="l7"/><link name="tool"/>
  <joint name="A1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.15"/><axis xyz="0 0 1"/><limit lower="-2.967" upper="2.967" effort="1" velocity="1"/></joint>
  <joint name="A2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/><limit lower="-2.094" upper="2.094" effort="1" velocity="1"/></joint>
  <joint name="A3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/><limit lower="-2.967" upper="2.967" effort="1" velocity="1"/></joint>
  <joint name="A4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 -1 0"/><limit lower="-2.094" upper="2.094" effort="1" velocity="1"/></joint>
  <joint name="A5" type="revolute"><parent link="l4"/><child link="l5"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/><limit lower="-2.967" upper="2.967" effort="1" velocity="1"/></joint>
  <joint name="A6" type="revolute"><parent link="l5"/><child link="l6"/>
    <origin xyz="0 0 0.19"/><axis xyz="0 1 0"/><limit lower="-2.094" upper="2.094" effort="1" velocity="1"/></joint>
  <joint name="A7" type="revolute"><parent link="l6"/><child link="l7"/>
    <origin xyz="0 0 0.08"/><axis xyz="0 0 1"/><limit lower="-3.054" upper="3.054" effort="1" velocity="1"/></joint>
  <joint name="flange" type="fixed"><parent link="l7"/><child link="tool"/><origin xyz="0.0 0.03 0.05" rpy="0 0 0"/></joint>
</robot>
