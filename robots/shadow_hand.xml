<?xml version="1.0"?>
<!--
  Shadow Dexterous Hand (E series), right hand, as a MuJoCo physics plant: written by hand for cortex_ik from
  robots/shadow_hand.urdf (kinematics) and the published numbers of Shadow's hand as MuJoCo Menagerie's
  shadow_hand/right_hand.xml models it (actuation, joint physics, link masses and inertias).

  Kinematics. Exactly robots/shadow_hand.urdf's: every body is the URDF link of the same name, at the URDF joint's
  origin (pos = origin xyz, euler = origin rpy with eulerseq="XYZ", URDF's fixed-axis roll-pitch-yaw), every
  hinge the URDF joint of the same name with its axis and limits (radians). The URDF's fixed tip joints
  (rh_FFtip ... rh_THtip) are merged into the distal bodies: each leaves a site rh_<f>tip at the tip link's origin
  (26 mm beyond J1, 27.5 mm for the thumb) and its 1 g in the distal body's inertial, as Shadow's own model does.
  No forearm, no wrist: the URDF is rooted at rh_palm, which is welded to the world.

  Mount. The palm is fixed, rotated so that the fingers point horizontally (palm +z -> world +x) with the palm
  facing down (palm -y -> world -z, palm +x -> world +y): gravity acts along finger flexion.

  Actuation (Shadow E series, as in Menagerie): 18 position servos, weak by design. FF, MF, RF and LF have J4 and
  J3 servos; their J1 and J2 are driven together by one servo (J0) on the fixed tendon rh_T_<f>J0 = J1 + J2 and
  split that motion between them through the dynamics alone (no equality constraint): the under-actuation of the
  real hand. LF adds the metacarpal LFJ5; the thumb has one servo per joint (THJ5 ... THJ1).

  Units: metres, kilograms, seconds, radians, newton-metres.
-->
<mujoco model="shadow_hand_right">
  <compiler angle="radian" eulerseq="XYZ" autolimits="true"/>

  <!--
    Timestep 2.5 ms: two physics steps per 5 ms control period (cortex_ik holds each command for 5 ms; the step
    must divide it exactly). Checked: at the home keyframe with ctrl = home for 5 s the hand stays finite and
    contact-free, the fingertips sagging under gravity by 2 mm (LF 5 mm) and then creeping at < 0.004 rad/s; a
    0.3 rad step on rh_A_FFJ3 is followed within about 0.1 s; 1 ms gives the same motion to 1e-3 mm
    (tests/test_shadow_mjcf.py checks 2 s at rest and the step). Gravity is MuJoCo's default, written out.
  -->
  <option timestep="0.0025" gravity="0 0 -9.81"/>

  <default>
    <default class="shadow">
      <!-- Joint physics, every joint: Menagerie's shadow_hand values (damping 0.05, armature 0.0002, frictionloss
           0.01). -->
      <joint type="hinge" damping="0.05" armature="0.0002" frictionloss="0.01" limited="true"/>
      <!-- A servo: force = kp (ctrl - q); Menagerie's default finger servo: kp 1 (MuJoCo's default kp), force
           limited to +-1 N m. Classes below change kp and the force limit where Menagerie does. -->
      <position kp="1" ctrllimited="true" forcelimited="true" forcerange="-1 1"/>
      <!-- Collision geometry: capsules along the phalanges (radii from the URDF's visual cylinders, 7.5-9.5 mm). -->
      <geom type="capsule" contype="1" conaffinity="1" condim="3" friction="1 0.005 0.0001" rgba="0.6 0.6 0.65 1"/>
      <site type="sphere" size="0.002" rgba="1 0.3 0.3 1" group="4"/>
      <default class="visual">
        <!-- Drawn only (knuckles, thumb base and hub): no contacts, no mass (every body has an explicit inertial). -->
        <geom type="cylinder" contype="0" conaffinity="0" group="1" rgba="0.2 0.2 0.25 1"/>
      </default>
      <!-- Menagerie's middle_distal servo (the J0 tendon): kp 0.5. -->
      <default class="j0_servo">
        <position kp="0.5"/>
      </default>
      <!-- Menagerie's thumb servos: THJ5 kp 0.4, +-3 N m; THJ4 kp 1, +-2 N m; THJ3 kp 0.5; THJ2 kp 1.5; THJ1 kp 1. -->
      <default class="thj5_servo">
        <position kp="0.4" forcerange="-3 3"/>
      </default>
      <default class="thj4_servo">
        <position kp="1" forcerange="-2 2"/>
      </default>
      <default class="thj3_servo">
        <position kp="0.5"/>
      </default>
      <default class="thj2_servo">
        <position kp="1.5"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 1" dir="0 0 -1" directional="true"/>

    <!-- rh_palm: the URDF root, welded to the world (see Mount). Inertial: Shadow's palm (Menagerie: 0.3 kg). -->
    <body name="rh_palm" childclass="shadow" pos="0 0 0.3" quat="0.5 0.5 0.5 0.5">
      <inertial pos="0 0 0.035" mass="0.3" diaginertia="0.0003581 0.0005287 0.000191"/>
      <!-- The URDF's palm box (0.09 x 0.022 x 0.1 m, centred 50 mm up the palm). -->
      <geom name="rh_palm_box" type="box" size="0.045 0.011 0.05" pos="0 0 0.05" rgba="0.2 0.2 0.25 1"/>

      <!-- First finger. Link inertials (all four fingers): Shadow's, as in Menagerie, principal axes turned into the
           body frame: knuckle 8 g, proximal 30 g, middle 17 g, distal 13 g (12 g + the 1 g tip link). -->
      <body name="rh_ffknuckle" pos="0.033 0 0.095">
        <inertial pos="0 0 0" mass="0.008" diaginertia="2.6e-07 2.6e-07 3.2e-07"/>
        <joint name="rh_FFJ4" axis="0 -1 0" range="-0.349066 0.349066"/>
        <geom class="visual" size="0.007 0.007" euler="0 1.570796 0"/>
        <body name="rh_ffproximal">
          <inertial pos="0 0 0.0225" mass="0.03" diaginertia="9.8e-06 1e-05 1.8e-06"/>
          <joint name="rh_FFJ3" axis="1 0 0" range="-0.261799 1.570796"/>
          <geom name="rh_ffproximal_c" size="0.009" fromto="0 0 0 0 0 0.045"/>
          <body name="rh_ffmiddle" pos="0 0 0.045">
            <inertial pos="0 0 0.0125" mass="0.017" diaginertia="2.6e-06 2.7e-06 8.7e-07"/>
            <joint name="rh_FFJ2" axis="1 0 0" range="0 1.570796"/>
            <geom name="rh_ffmiddle_c" size="0.008" fromto="0 0 0 0 0 0.025"/>
            <body name="rh_ffdistal" pos="0 0 0.025">
              <inertial pos="0 0 0.0130769" mass="0.013" diaginertia="1.12092e-06 1.28092e-06 5.3e-07"/>
              <joint name="rh_FFJ1" axis="1 0 0" range="0 1.570796"/>
              <!-- Ends in a hemisphere whose pole is the tip. -->
              <geom name="rh_ffdistal_c" size="0.0075" fromto="0 0 0 0 0 0.0185"/>
              <!-- URDF joint rh_FFtip (fixed): the tip link's origin. -->
              <site name="rh_fftip" pos="0 0 0.026"/>
            </body>
          </body>
        </body>
      </body>

      <!-- Middle finger: as FF, knuckle at the URDF's rh_MFJ4 origin. -->
      <body name="rh_mfknuckle" pos="0.011 0 0.099">
        <inertial pos="0 0 0" mass="0.008" diaginertia="2.6e-07 2.6e-07 3.2e-07"/>
        <joint name="rh_MFJ4" axis="0 -1 0" range="-0.349066 0.349066"/>
        <geom class="visual" size="0.007 0.007" euler="0 1.570796 0"/>
        <body name="rh_mfproximal">
          <inertial pos="0 0 0.0225" mass="0.03" diaginertia="9.8e-06 1e-05 1.8e-06"/>
          <joint name="rh_MFJ3" axis="1 0 0" range="-0.261799 1.570796"/>
          <geom name="rh_mfproximal_c" size="0.009" fromto="0 0 0 0 0 0.045"/>
          <body name="rh_mfmiddle" pos="0 0 0.045">
            <inertial pos="0 0 0.0125" mass="0.017" diaginertia="2.6e-06 2.7e-06 8.7e-07"/>
            <joint name="rh_MFJ2" axis="1 0 0" range="0 1.570796"/>
            <geom name="rh_mfmiddle_c" size="0.008" fromto="0 0 0 0 0 0.025"/>
            <body name="rh_mfdistal" pos="0 0 0.025">
              <inertial pos="0 0 0.0130769" mass="0.013" diaginertia="1.12092e-06 1.28092e-06 5.3e-07"/>
              <joint name="rh_MFJ1" axis="1 0 0" range="0 1.570796"/>
              <geom name="rh_mfdistal_c" size="0.0075" fromto="0 0 0 0 0 0.0185"/>
              <site name="rh_mftip" pos="0 0 0.026"/>
            </body>
          </body>
        </body>
      </body>

      <!-- Ring finger: J4 axis +y (the URDF's, mirrored against FF and MF). -->
      <body name="rh_rfknuckle" pos="-0.011 0 0.095">
        <inertial pos="0 0 0" mass="0.008" diaginertia="2.6e-07 2.6e-07 3.2e-07"/>
        <joint name="rh_RFJ4" axis="0 1 0" range="-0.349066 0.349066"/>
        <geom class="visual" size="0.007 0.007" euler="0 1.570796 0"/>
        <body name="rh_rfproximal">
          <inertial pos="0 0 0.0225" mass="0.03" diaginertia="9.8e-06 1e-05 1.8e-06"/>
          <joint name="rh_RFJ3" axis="1 0 0" range="-0.261799 1.570796"/>
          <geom name="rh_rfproximal_c" size="0.009" fromto="0 0 0 0 0 0.045"/>
          <body name="rh_rfmiddle" pos="0 0 0.045">
            <inertial pos="0 0 0.0125" mass="0.017" diaginertia="2.6e-06 2.7e-06 8.7e-07"/>
            <joint name="rh_RFJ2" axis="1 0 0" range="0 1.570796"/>
            <geom name="rh_rfmiddle_c" size="0.008" fromto="0 0 0 0 0 0.025"/>
            <body name="rh_rfdistal" pos="0 0 0.025">
              <inertial pos="0 0 0.0130769" mass="0.013" diaginertia="1.12092e-06 1.28092e-06 5.3e-07"/>
              <joint name="rh_RFJ1" axis="1 0 0" range="0 1.570796"/>
              <geom name="rh_rfdistal_c" size="0.0075" fromto="0 0 0 0 0 0.0185"/>
              <site name="rh_rftip" pos="0 0 0.026"/>
            </body>
          </body>
        </body>
      </body>

      <!-- Little finger: the metacarpal joint LFJ5 (URDF axis, 35 degrees from palm z toward +x) first. Metacarpal
           inertial: Shadow's (Menagerie), 30 g. -->
      <body name="rh_lfmetacarpal" pos="-0.033 0 0.02071">
        <inertial pos="0 0 0.04" mass="0.03" diaginertia="1.45e-05 1.638e-05 4.272e-06"/>
        <joint name="rh_LFJ5" axis="0.573576436 0 0.819152044" range="0 0.785398"/>
        <!-- Inside the palm's outline: drawn, not colliding (the palm box stands for it). -->
        <geom class="visual" type="capsule" size="0.009" fromto="0 0 0 0 0 0.06579"/>
        <body name="rh_lfknuckle" pos="0 0 0.06579">
          <inertial pos="0 0 0" mass="0.008" diaginertia="2.6e-07 2.6e-07 3.2e-07"/>
          <joint name="rh_LFJ4" axis="0 1 0" range="-0.349066 0.349066"/>
          <geom class="visual" size="0.007 0.007" euler="0 1.570796 0"/>
          <body name="rh_lfproximal">
            <inertial pos="0 0 0.0225" mass="0.03" diaginertia="9.8e-06 1e-05 1.8e-06"/>
            <joint name="rh_LFJ3" axis="1 0 0" range="-0.261799 1.570796"/>
            <geom name="rh_lfproximal_c" size="0.009" fromto="0 0 0 0 0 0.045"/>
            <body name="rh_lfmiddle" pos="0 0 0.045">
              <inertial pos="0 0 0.0125" mass="0.017" diaginertia="2.6e-06 2.7e-06 8.7e-07"/>
              <joint name="rh_LFJ2" axis="1 0 0" range="0 1.570796"/>
              <geom name="rh_lfmiddle_c" size="0.008" fromto="0 0 0 0 0 0.025"/>
              <body name="rh_lfdistal" pos="0 0 0.025">
                <inertial pos="0 0 0.0130769" mass="0.013" diaginertia="1.12092e-06 1.28092e-06 5.3e-07"/>
                <joint name="rh_LFJ1" axis="1 0 0" range="0 1.570796"/>
                <geom name="rh_lfdistal_c" size="0.0075" fromto="0 0 0 0 0 0.0185"/>
                <site name="rh_lftip" pos="0 0 0.026"/>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- Thumb: base frame tilted 45 degrees about palm y (URDF rh_THJ5 rpy 0 pi/4 0). Inertials: Shadow's
           (Menagerie): base 10 g, proximal 40 g, hub 5 g, middle 20 g, distal 17 g (16 g + the 1 g tip link). -->
      <body name="rh_thbase" pos="0.034 -0.00858 0.029" euler="0 0.7853981633974483 0">
        <inertial pos="0 0 0" mass="0.01" diaginertia="1.6e-07 1.6e-07 1.6e-07"/>
        <joint name="rh_THJ5" axis="0 0 -1" range="-1.047198 1.047198"/>
        <geom class="visual" size="0.007 0.007" euler="0 1.570796 0"/>
        <body name="rh_thproximal">
          <inertial pos="0 0 0.019" mass="0.04" diaginertia="1.36e-05 1.36e-05 3.13e-06"/>
          <joint name="rh_THJ4" axis="1 0 0" range="0 1.221730"/>
          <geom name="rh_thproximal_c" size="0.0095" fromto="0 0 0 0 0 0.038"/>
          <body name="rh_thhub" pos="0 0 0.038">
            <inertial pos="0 0 0" mass="0.005" diaginertia="1e-06 1e-06 3e-07"/>
            <joint name="rh_THJ3" axis="1 0 0" range="-0.209440 0.209440"/>
            <geom class="visual" size="0.007 0.007" euler="0 1.570796 0"/>
            <body name="rh_thmiddle">
              <inertial pos="0 0 0.016" mass="0.02" diaginertia="5.1e-06 5.1e-06 1.21e-06"/>
              <joint name="rh_THJ2" axis="0 -1 0" range="-0.698132 0.698132"/>
              <geom name="rh_thmiddle_c" size="0.0085" fromto="0 0 0 0 0 0.032"/>
              <!-- URDF rh_THJ1 origin: 32 mm up, rpy 0 0 -pi/2. -->
              <body name="rh_thdistal" pos="0 0 0.032" euler="0 0 -1.5707963267948966">
                <inertial pos="0 0 0.0145588" mass="0.017" diaginertia="2.27794e-06 2.37794e-06 1e-06"/>
                <joint name="rh_THJ1" axis="1 0 0" range="-0.261799 1.570796"/>
                <geom name="rh_thdistal_c" size="0.0078" fromto="0 0 0 0 0 0.0197"/>
                <!-- URDF joint rh_THtip (fixed): 27.5 mm beyond THJ1. -->
                <site name="rh_thtip" pos="0 0 0.0275"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- MuJoCo already ignores a body against its parent. These pairs are two bodies apart (the body between has
       no colliding geom) and would touch at rest: each proximal phalanx starts inside the palm box, and the
       thumb's proximal and middle capsules meet at the hub. Fingers may still touch each other, the thumb and
       the palm. -->
  <contact>
    <exclude body1="rh_palm" body2="rh_ffproximal"/>
    <exclude body1="rh_palm" body2="rh_mfproximal"/>
    <exclude body1="rh_palm" body2="rh_rfproximal"/>
    <exclude body1="rh_palm" body2="rh_lfproximal"/>
    <exclude body1="rh_palm" body2="rh_thproximal"/>
    <exclude body1="rh_thproximal" body2="rh_thmiddle"/>
  </contact>

  <!-- Shadow's J0 coupling: one tendon length per finger, J1 + J2 (coefficients 1 and 1, as Shadow/Menagerie). -->
  <tendon>
    <fixed name="rh_T_FFJ0">
      <joint joint="rh_FFJ1" coef="1"/>
      <joint joint="rh_FFJ2" coef="1"/>
    </fixed>
    <fixed name="rh_T_MFJ0">
      <joint joint="rh_MFJ1" coef="1"/>
      <joint joint="rh_MFJ2" coef="1"/>
    </fixed>
    <fixed name="rh_T_RFJ0">
      <joint joint="rh_RFJ1" coef="1"/>
      <joint joint="rh_RFJ2" coef="1"/>
    </fixed>
    <fixed name="rh_T_LFJ0">
      <joint joint="rh_LFJ1" coef="1"/>
      <joint joint="rh_LFJ2" coef="1"/>
    </fixed>
  </tendon>

  <!-- Shadow's actuator names. ctrlrange: the joint's URDF range; a J0 servo: 0 .. pi (J1 + J2 both 0 .. pi/2).
       kp and forcerange: Menagerie's (see the defaults). -->
  <actuator>
    <position name="rh_A_FFJ4" class="shadow" joint="rh_FFJ4" ctrlrange="-0.349066 0.349066"/>
    <position name="rh_A_FFJ3" class="shadow" joint="rh_FFJ3" ctrlrange="-0.261799 1.570796"/>
    <position name="rh_A_FFJ0" class="j0_servo" tendon="rh_T_FFJ0" ctrlrange="0 3.141592653589793"/>
    <position name="rh_A_MFJ4" class="shadow" joint="rh_MFJ4" ctrlrange="-0.349066 0.349066"/>
    <position name="rh_A_MFJ3" class="shadow" joint="rh_MFJ3" ctrlrange="-0.261799 1.570796"/>
    <position name="rh_A_MFJ0" class="j0_servo" tendon="rh_T_MFJ0" ctrlrange="0 3.141592653589793"/>
    <position name="rh_A_RFJ4" class="shadow" joint="rh_RFJ4" ctrlrange="-0.349066 0.349066"/>
    <position name="rh_A_RFJ3" class="shadow" joint="rh_RFJ3" ctrlrange="-0.261799 1.570796"/>
    <position name="rh_A_RFJ0" class="j0_servo" tendon="rh_T_RFJ0" ctrlrange="0 3.141592653589793"/>
    <position name="rh_A_LFJ5" class="shadow" joint="rh_LFJ5" ctrlrange="0 0.785398"/>
    <position name="rh_A_LFJ4" class="shadow" joint="rh_LFJ4" ctrlrange="-0.349066 0.349066"/>
    <position name="rh_A_LFJ3" class="shadow" joint="rh_LFJ3" ctrlrange="-0.261799 1.570796"/>
    <position name="rh_A_LFJ0" class="j0_servo" tendon="rh_T_LFJ0" ctrlrange="0 3.141592653589793"/>
    <position name="rh_A_THJ5" class="thj5_servo" joint="rh_THJ5" ctrlrange="-1.047198 1.047198"/>
    <position name="rh_A_THJ4" class="thj4_servo" joint="rh_THJ4" ctrlrange="0 1.221730"/>
    <position name="rh_A_THJ3" class="thj3_servo" joint="rh_THJ3" ctrlrange="-0.209440 0.209440"/>
    <position name="rh_A_THJ2" class="thj2_servo" joint="rh_THJ2" ctrlrange="-0.698132 0.698132"/>
    <position name="rh_A_THJ1" class="shadow" joint="rh_THJ1" ctrlrange="-0.261799 1.570796"/>
  </actuator>

  <!--
    The paper's start posture (cortex_ik.protocol.START_DEG): FF, MF, RF, LF J4 0, J3 10, J2 60, J1 30 degrees;
    LFJ5 0; thumb THJ5 .. THJ1 0, 35, 0, 0, 30 degrees. qpos in joint order (FFJ4 FFJ3 FFJ2 FFJ1, MF, RF,
    LFJ5 LFJ4 LFJ3 LFJ2 LFJ1, THJ5 .. THJ1), radians; ctrl in actuator order: each joint servo its joint's angle,
    each J0 servo J1 + J2 = 90 degrees.
      10 deg = 0.17453292519943295, 30 deg = 0.5235987755982988, 35 deg = 0.6108652381980153,
      60 deg = 1.0471975511965976, 90 deg = 1.5707963267948966
  -->
  <keyframe>
    <key name="home"
      qpos="0 0.17453292519943295 1.0471975511965976 0.5235987755982988
            0 0.17453292519943295 1.0471975511965976 0.5235987755982988
            0 0.17453292519943295 1.0471975511965976 0.5235987755982988
            0 0 0.17453292519943295 1.0471975511965976 0.5235987755982988
            0 0.6108652381980153 0 0 0.5235987755982988"
      ctrl="0 0.17453292519943295 1.5707963267948966
            0 0.17453292519943295 1.5707963267948966
            0 0.17453292519943295 1.5707963267948966
            0 0 0.17453292519943295 1.5707963267948966
            0 0.6108652381980153 0 0 0.5235987755982988"/>
  </keyframe>
</mujoco>
