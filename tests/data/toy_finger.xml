<?xml version="1.0"?>
<!--
  A Shadow-like first finger for cortex_ik's MuJoCo plant tests (tests/test_mujoco_plant.py): the kinematics of
  robots/shadow_ff.urdf (knuckle at 0.033 0 0.095 in the palm, phalanges 45, 25 and 26 mm, J4 about -y, J3..J1
  about +x), light capsule links, and Shadow's actuation: joint servos on J4 and J3, one servo on the fixed tendon
  T_J0 = J2 + J1 (like Shadow's J0), whose split between J2 and J1 the joints' springs decide. Damping, armature,
  frictionloss and gravity (along -y, the flexion direction) are all on, so the constraint solver runs every step.
  Timestep 2 ms: a 5 ms control period rounds to 3 steps. No contacts (geoms contype 0).
-->
<mujoco model="toy_finger">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" gravity="0 -9.81 0" integrator="implicitfast"/>

  <default>
    <joint type="hinge" damping="0.01" armature="0.0001" frictionloss="0.001"/>
    <position kp="2"/>
    <geom type="capsule" size="0.008" density="1000" contype="0" conaffinity="0"/>
  </default>

  <worldbody>
    <body name="palm" pos="0 0 0.1">
      <geom name="palm_box" type="box" size="0.045 0.011 0.05" pos="0 0 0.05"/>
      <site name="palm_centre" pos="0 0 0.05"/>
      <body name="knuckle" pos="0.033 0 0.095">
        <joint name="J4" axis="0 -1 0" range="-0.349066 0.349066"/>
        <geom name="knuckle_ball" type="sphere" size="0.008"/>
        <body name="proximal">
          <joint name="J3" axis="1 0 0" range="-0.261799 1.570796"/>
          <geom name="proximal_c" fromto="0 0 0 0 0 0.045"/>
          <body name="middle" pos="0 0 0.045">
            <joint name="J2" axis="1 0 0" range="0 1.570796" stiffness="0.1" springref="1.047198"/>
            <geom name="middle_c" fromto="0 0 0 0 0 0.025"/>
            <body name="distal" pos="0 0 0.025">
              <joint name="J1" axis="1 0 0" range="0 1.570796" stiffness="0.1" springref="0.523599"/>
              <geom name="distal_c" fromto="0 0 0 0 0 0.018"/>
              <site name="fftip" pos="0 0 0.026"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="T_J0">
      <joint joint="J2" coef="1"/>
      <joint joint="J1" coef="1"/>
    </fixed>
  </tendon>

  <actuator>
    <position name="A_J4" joint="J4" ctrlrange="-0.349066 0.349066"/>
    <position name="A_J3" joint="J3" ctrlrange="-0.261799 1.570796"/>
    <position name="A_J0" tendon="T_J0" kp="1" ctrlrange="0 3.141593"/>
  </actuator>

  <!-- The paper's q0 (J4 0, J3 10, J2 60, J1 30 degrees); ctrl: J0 = J2 + J1 = 90 degrees. -->
  <keyframe>
    <key name="home" qpos="0 0.174533 1.047198 0.523599" ctrl="0 0.174533 1.570796"/>
  </keyframe>
</mujoco>
