<?xml version="1.0"?>
<!--
  Two fingers on a palm that turns on a wrist, for cortex_ik's MuJoCo plant tests (tests/test_mujoco_plant.py).
  forearm (welded) -> palm (hinge WRJ1, its own servo A_WRJ1: above the fingers' common ancestor, so held) ->
    first finger: Shadow's names and kinematics (rh_FFJ4 .. rh_FFJ1, servos on J4 and J3, one on the fixed tendon
      rh_T_FFJ0 = J2 + J1), tip site rh_fftip;
    finger b: an actuated b_J2 (servo A_bJ2 with gear 2, so its command is twice the angle, and a 10 ms
      first-order filter, so it has an act state) and a passive, sprung b_J1, tip site b_tip.
  No keyframe: the start posture is START_DEG for the rh_FF joints, mid-range for the others. The site
  palm_centre does not end in "tip". Actuators are listed out of finger order on purpose. Contacts off.
-->
<mujoco model="toy_two_fingers">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <joint type="hinge" damping="0.01" armature="0.0001" frictionloss="0.001"/>
    <position kp="2"/>
    <geom type="capsule" size="0.008" density="1000" contype="0" conaffinity="0"/>
  </default>

  <worldbody>
    <body name="forearm" pos="0 0 0.2">
      <geom name="forearm_c" fromto="0 0 -0.1 0 0 0" size="0.02"/>
      <body name="palm">
        <joint name="WRJ1" axis="1 0 0" range="-0.4 0.2" damping="0.5"/>
        <geom name="palm_box" type="box" size="0.045 0.011 0.05" pos="0 0 0.05"/>
        <site name="palm_centre" pos="0 0 0.05"/>
        <body name="rh_ffknuckle" pos="0.033 0 0.095">
          <joint name="rh_FFJ4" axis="0 -1 0" range="-0.349066 0.349066"/>
          <geom name="ff_knuckle_ball" type="sphere" size="0.008"/>
          <body name="rh_ffproximal">
            <joint name="rh_FFJ3" axis="1 0 0" range="-0.261799 1.570796"/>
            <geom name="ff_proximal_c" fromto="0 0 0 0 0 0.045"/>
            <body name="rh_ffmiddle" pos="0 0 0.045">
              <joint name="rh_FFJ2" axis="1 0 0" range="0 1.570796" stiffness="0.1" springref="1.047198"/>
              <geom name="ff_middle_c" fromto="0 0 0 0 0 0.025"/>
              <body name="rh_ffdistal" pos="0 0 0.025">
                <joint name="rh_FFJ1" axis="1 0 0" range="0 1.570796" stiffness="0.1" springref="0.523599"/>
                <geom name="ff_distal_c" fromto="0 0 0 0 0 0.018"/>
                <site name="rh_fftip" pos="0 0 0.026"/>
              </body>
            </body>
          </body>
        </body>
        <body name="b_proximal" pos="-0.011 0 0.099">
          <joint name="b_J2" axis="1 0 0" range="0 1.2"/>
          <geom name="b_proximal_c" fromto="0 0 0 0 0 0.05"/>
          <body name="b_distal" pos="0 0 0.05">
            <joint name="b_J1" axis="1 0 0" range="-0.2 1.0" stiffness="0.1" springref="0.4"/>
            <geom name="b_distal_c" fromto="0 0 0 0 0 0.025"/>
            <site name="b_tip" pos="0 0 0.03"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="rh_T_FFJ0">
      <joint joint="rh_FFJ2" coef="1"/>
      <joint joint="rh_FFJ1" coef="1"/>
    </fixed>
  </tendon>

  <actuator>
    <position name="rh_A_FFJ4" joint="rh_FFJ4" ctrlrange="-0.349066 0.349066"/>
    <position name="A_WRJ1" joint="WRJ1" kp="20" ctrlrange="-0.4 0.2"/>
    <position name="A_bJ2" joint="b_J2" gear="2" timeconst="0.01" ctrlrange="0 2.4"/>
    <position name="rh_A_FFJ3" joint="rh_FFJ3" ctrlrange="-0.261799 1.570796"/>
    <position name="rh_A_FFJ0" tendon="rh_T_FFJ0" kp="1" ctrlrange="0 3.141593"/>
  </actuator>
</mujoco>
