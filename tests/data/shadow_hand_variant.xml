<?xml version="1.0"?>
<!--
  A second Shadow-named physics hand, for cortex_ik's generalisation tests: the same finger bodies, joints (names,
  axes, origins, ranges), tip sites and actuator names as robots/shadow_hand.xml (hence robots/shadow_hand.urdf's
  finger kinematics in the rh_palm frame), but another plant:
    - a two-joint wrist above the palm, Shadow's (sr_description via Menagerie): rh_forearm (fixed) -> rh_wrist
      (rh_WRJ2, hinge about y, -30 .. 10 degrees) -> rh_palm (rh_WRJ1, hinge about x, -40 .. 28 degrees), with the
      servos rh_A_WRJ2, rh_A_WRJ1;
    - mounted upright: forearm along world +z, fingers pointing up (palm axes = world axes at WRJ1 = WRJ2 = 0),
      so gravity acts along the fingers, not along flexion;
    - stiffer servos: every finger and thumb kp 1.5 x robots/shadow_hand.xml's (Menagerie's), force limits
      +-1.5 N m (thumb base +-4, THJ4 +-3); wrist kp 1.5 x Menagerie's (15, 12), its force limits (+-10, +-5);
    - more joint friction and damping: damping 0.1 (wrist 0.5, Menagerie's), armature 0.0005, frictionloss 0.02;
    - timestep 1 ms (five physics steps per 5 ms control period), Menagerie's hardened contacts (solref 0.005 1).
  Masses and inertias as robots/shadow_hand.xml (Shadow's, via Menagerie); forearm 3 kg and wrist 0.1 kg likewise.
  A hand-written file, not generated at run time. Units: metres, kilograms, seconds, radians, newton-metres.
-->
<mujoco model="shadow_hand_right_variant">
  <compiler angle="radian" eulerseq="XYZ" autolimits="true"/>

  <option timestep="0.001" gravity="0 0 -9.81"/>

  <default>
    <default class="shadow">
      <joint type="hinge" damping="0.1" armature="0.0005" frictionloss="0.02" limited="true"/>
      <position kp="1.5" ctrllimited="true" forcelimited="true" forcerange="-1.5 1.5"/>
      <geom type="capsule" contype="1" conaffinity="1" condim="3" friction="1 0.005 0.0001" solref="0.005 1"
        rgba="0.55 0.6 0.55 1"/>
      <site type="sphere" size="0.002" rgba="1 0.3 0.3 1" group="4"/>
      <default class="visual">
        <geom type="cylinder" contype="0" conaffinity="0" group="1" rgba="0.2 0.25 0.2 1"/>
      </default>
      <!-- Wrist: Menagerie's damping 0.5; WRJ2 kp 10 -> 15, +-10 N m; WRJ1 kp 8 -> 12, +-5 N m. -->
      <default class="wrist">
        <joint damping="0.5"/>
        <default class="wrj2_servo">
          <position kp="15" forcerange="-10 10"/>
        </default>
        <default class="wrj1_servo">
          <position kp="12" forcerange="-5 5"/>
        </default>
      </default>
      <default class="j0_servo">
        <position kp="0.75"/>
      </default>
      <default class="thj5_servo">
        <position kp="0.6" forcerange="-4 4"/>
      </default>
      <default class="thj4_servo">
        <position kp="1.5" forcerange="-3 3"/>
      </default>
      <default class="thj3_servo">
        <position kp="0.75"/>
      </default>
      <default class="thj2_servo">
        <position kp="2.25"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 1.5" dir="0 0 -1" directional="true"/>

    <!-- Forearm, fixed, upright. Inertial and the forearm -> wrist offset: Shadow's (Menagerie). -->
    <body name="rh_forearm" childclass="shadow" pos="0 0 0">
      <inertial pos="0 0 0.09" mass="3" diaginertia="0.0138 0.0138 0.00744"/>
      <geom name="rh_forearm_c" size="0.04" fromto="0 0 0.02 0 0 0.15"/>
      <body name="rh_wrist" pos="0.01 0 0.21301">
        <inertial pos="0 0 0.029" mass="0.1" diaginertia="3.5e-05 6.4e-05 4.38e-05"/>
        <joint name="rh_WRJ2" class="wrist" axis="0 1 0" range="-0.523599 0.174533"/>
        <geom class="visual" size="0.0135 0.015" euler="1.570796 0 0"/>
        <!-- Palm 34 mm above the wrist joint (Shadow's). -->
        <body name="rh_palm" pos="0 0 0.034">
          <inertial pos="0 0 0.035" mass="0.3" diaginertia="0.0003581 0.0005287 0.000191"/>
          <joint name="rh_WRJ1" class="wrist" axis="1 0 0" range="-0.698132 0.488692"/>
          <geom name="rh_palm_box" type="box" size="0.045 0.011 0.05" pos="0 0 0.05" rgba="0.2 0.25 0.2 1"/>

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
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="rh_forearm" body2="rh_palm"/>
    <exclude body1="rh_palm" body2="rh_ffproximal"/>
    <exclude body1="rh_palm" body2="rh_mfproximal"/>
    <exclude body1="rh_palm" body2="rh_rfproximal"/>
    <exclude body1="rh_palm" body2="rh_lfproximal"/>
    <exclude body1="rh_palm" body2="rh_thproximal"/>
    <exclude body1="rh_thproximal" body2="rh_thmiddle"/>
  </contact>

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

  <actuator>
    <position name="rh_A_WRJ2" class="wrj2_servo" joint="rh_WRJ2" ctrlrange="-0.523599 0.174533"/>
    <position name="rh_A_WRJ1" class="wrj1_servo" joint="rh_WRJ1" ctrlrange="-0.698132 0.488692"/>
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

  <!-- The paper's start posture as in robots/shadow_hand.xml, the wrist straight (WRJ2 = WRJ1 = 0, first). -->
  <keyframe>
    <key name="home"
      qpos="0 0
            0 0.17453292519943295 1.0471975511965976 0.5235987755982988
            0 0.17453292519943295 1.0471975511965976 0.5235987755982988
            0 0.17453292519943295 1.0471975511965976 0.5235987755982988
            0 0 0.17453292519943295 1.0471975511965976 0.5235987755982988
            0 0.6108652381980153 0 0 0.5235987755982988"
      ctrl="0 0
            0 0.17453292519943295 1.5707963267948966
            0 0.17453292519943295 1.5707963267948966
            0 0.17453292519943295 1.5707963267948966
            0 0 0.17453292519943295 1.5707963267948966
            0 0.6108652381980153 0 0 0.5235987755982988"/>
  </keyframe>
</mujoco>
