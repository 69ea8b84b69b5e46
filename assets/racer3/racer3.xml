<!-- COMAU Racer 3 (Racer3-0.63) with the Robotiq Hand-E (hande.xml) mounted at its flange by MJCF attach.
     Numbers and their sources: README.md beside this file. -->
<mujoco model="racer3">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast"/>

  <default>
    <default class="racer3">
      <joint damping="2" armature="0.05" frictionloss="0.1"/>
      <general dyntype="none" biastype="affine" gaintype="fixed"/>
      <site group="4" size="0.005"/>
      <default class="visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" density="0" material="racer_white"/>
        <default class="visual_dark"><geom material="racer_grey"/></default>
      </default>
      <!-- Arm collision shapes: geometric safety checks only (arm-table clearance), no physical contact. -->
      <default class="collision">
        <geom type="capsule" contype="0" conaffinity="0" group="3" density="0"/>
      </default>
      <default class="big_joint">
        <joint damping="8" armature="0.2"/>
        <general gainprm="4000" biasprm="0 -4000 -120" forcerange="-400 400"/>
      </default>
      <default class="wrist_joint">
        <joint damping="1" armature="0.02"/>
        <general gainprm="600" biasprm="0 -600 -12" forcerange="-60 60"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="racer_white" rgba="0.92 0.92 0.90 1"/>
    <material name="racer_grey" rgba="0.25 0.27 0.30 1"/>
  </asset>

  <!-- The gripper (hande.xml) comes in three parts: its defaults and materials here, its bodies at the flange,
       its actuators and sensor after the arm's (so ctrl is [joint1..joint6, left_finger, right_finger]). -->
  <include file="hande_defaults.xml"/>

  <worldbody>
    <!-- Frame origin on J1's axis at the mounting plane; x forward, z up. -->
    <body name="base" childclass="racer3">
      <inertial pos="0 0 0.08" mass="8" diaginertia="0.05 0.05 0.04"/>
      <geom class="visual_dark" type="cylinder" size="0.09 0.08" pos="0 0 0.08"/>
      <geom class="collision" type="cylinder" size="0.09 0.08" pos="0 0 0.08"/>
      <body name="link1" gravcomp="1">
        <inertial pos="0.02 0 0.26" mass="6" diaginertia="0.06 0.06 0.03"/>
        <joint name="joint1" class="big_joint" axis="0 0 -1" range="-2.96706 2.96706"/>
        <geom class="visual" fromto="0 0 0.16 0 0 0.30" size="0.075"/>
        <geom class="visual" fromto="0.05 -0.07 0.365 0.05 0.07 0.365" size="0.06"/>
        <geom class="collision" fromto="0 0 0.16 0 0 0.30" size="0.075"/>
        <body name="link2" gravcomp="1" pos="0.05 0 0.365">
          <inertial pos="0 0 0.135" mass="5" diaginertia="0.04 0.04 0.008"/>
          <joint name="joint2" class="big_joint" axis="0 1 0" range="-1.65806 2.35619"/>
          <geom class="visual" fromto="0 0 0 0 0 0.27" size="0.05"/>
          <geom class="collision" fromto="0 0 0 0 0 0.27" size="0.05"/>
          <site name="elbow" pos="0 0 0.27"/>
          <body name="link3" gravcomp="1" pos="0 0 0.27">
            <inertial pos="0.02 0 0.04" mass="3" diaginertia="0.01 0.01 0.008"/>
            <joint name="joint3" class="big_joint" axis="0 -1 0" range="-2.70526 1.57080"/>
            <geom class="visual_dark" fromto="0 -0.06 0 0 0.06 0" size="0.055"/>
            <geom class="visual" fromto="0 0 0 0 0 0.05" size="0.05"/>
            <geom class="collision" fromto="0 -0.06 0 0 0.06 0" size="0.055"/>
            <body name="link4" gravcomp="1" pos="0 0 0.05">
              <inertial pos="0.16 0 0" mass="3" diaginertia="0.004 0.025 0.025"/>
              <joint name="joint4" class="wrist_joint" axis="-1 0 0" range="-3.49066 3.49066"/>
              <geom class="visual" fromto="0.02 0 0 0.27 0 0" size="0.042"/>
              <geom class="collision" fromto="0.02 0 0 0.27 0 0" size="0.042"/>
              <body name="link5" gravcomp="1" pos="0.30594 0 0">
                <inertial pos="0 0 0" mass="1.2" diaginertia="0.0015 0.0015 0.0015"/>
                <joint name="joint5" class="wrist_joint" axis="0 1 0" range="-2.18166 2.18166"/>
                <geom class="visual_dark" fromto="0 -0.045 0 0 0.045 0" size="0.038"/>
                <geom class="collision" fromto="0 -0.045 0 0 0.045 0" size="0.038"/>
                <site name="wrist" pos="0 0 0"/>
                <body name="link6" gravcomp="1">
                  <inertial pos="0.06 0 0" mass="0.4" diaginertia="0.0004 0.0003 0.0003"/>
                  <joint name="joint6" class="wrist_joint" axis="-1 0 0" range="-6.28319 6.28319"/>
                  <geom class="visual" type="cylinder" fromto="0.035 0 0 0.08 0 0" size="0.032"/>
                  <geom class="collision" type="cylinder" fromto="0.035 0 0 0.08 0 0" size="0.032"/>
                  <!-- Mounting flange: z axis is the tool axis (world +x at the calibration pose). -->
                  <site name="flange" pos="0.08 0 0" zaxis="1 0 0"/>
                  <!-- The Hand-E's frame coincides with the flange site's: origin at the flange face, z along
                       the tool axis. -->
                  <frame name="flange_mount" pos="0.08 0 0" zaxis="1 0 0">
                    <include file="hande_body.xml"/>
                  </frame>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="joint1" class="big_joint" joint="joint1" ctrlrange="-2.96706 2.96706"/>
    <general name="joint2" class="big_joint" joint="joint2" ctrlrange="-1.65806 2.35619"/>
    <general name="joint3" class="big_joint" joint="joint3" ctrlrange="-2.70526 1.57080"/>
    <general name="joint4" class="wrist_joint" joint="joint4" ctrlrange="-3.49066 3.49066"/>
    <general name="joint5" class="wrist_joint" joint="joint5" ctrlrange="-2.18166 2.18166"/>
    <general name="joint6" class="wrist_joint" joint="joint6" ctrlrange="-6.28319 6.28319"/>
  </actuator>
  <include file="hande_actuators.xml"/>
</mujoco>
