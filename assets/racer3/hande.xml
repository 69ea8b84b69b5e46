<!-- Robotiq Hand-E parallel gripper with its coupler, attached at the racer3 `flange` site.
     Frame: origin at the flange face, z along the tool axis, fingers slide along y. See README.md. -->
<mujoco model="hande">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="hande">
      <site group="4" size="0.004"/>
      <default class="hande_visual">
        <geom type="box" contype="0" conaffinity="0" group="2" density="0" material="hande_black"/>
      </default>
      <!-- Finger pads: the only gripper geoms in contact (cube, table plane). -->
      <default class="hande_pad">
        <geom type="box" group="3" contype="1" conaffinity="2" condim="4" friction="1.2 0.02 0.0005"
              solref="0.004 1" solimp="0.95 0.99 0.001" priority="1" density="0"/>
      </default>
      <default class="hande_finger">
        <joint type="slide" range="0 0.025" damping="10" armature="0.02" frictionloss="0.5"/>
        <general biastype="affine" gainprm="2500" biasprm="0 -2500 -60" forcerange="-130 130" ctrlrange="0 0.025"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="hande_black" rgba="0.12 0.12 0.13 1"/>
    <material name="hande_metal" rgba="0.62 0.63 0.65 1"/>
  </asset>

  <worldbody>
    <body name="hande" childclass="hande" gravcomp="1">
      <inertial pos="0 0 0.057" mass="0.86" diaginertia="1.018e-3 1.028e-3 4.90e-4"/>
      <geom class="hande_visual" type="cylinder" size="0.0375 0.0055" pos="0 0 0.0055" material="hande_metal"/>
      <geom class="hande_visual" size="0.0375 0.045 0.0495" pos="0 0 0.0605"/>
      <site name="hande_mount" pos="0 0 0"/>
      <site name="tcp" pos="0 0 0.1565"/>
      <!-- Wrist camera (a D405-class stereo module on the housing's side): 45 mm off the tool axis, 60 mm below the
           flange, looking down the fingers at the axis 93 mm past the TCP; 70 degree vertical field. -->
      <camera name="wrist" pos="0.07 0 0.09" xyaxes="0 1 0 0.949 0 0.316" fovy="60"/>
      <body name="left_finger_link" pos="0 0 0.110" gravcomp="1">
        <inertial pos="0 0.008 0.024" mass="0.038" diaginertia="1e-5 1e-5 5e-6"/>
        <joint name="left_finger" class="hande_finger" axis="0 1 0"/>
        <geom class="hande_visual" size="0.011 0.005 0.0233" pos="0 0.005 0.0233" material="hande_metal"/>
        <geom name="left_pad" class="hande_pad" size="0.011 0.004 0.015" pos="0 0.004 0.0315"/>
        <site name="left_pad" pos="0 0 0.0315"/>
      </body>
      <body name="right_finger_link" pos="0 0 0.110" gravcomp="1">
        <inertial pos="0 -0.008 0.024" mass="0.038" diaginertia="1e-5 1e-5 5e-6"/>
        <joint name="right_finger" class="hande_finger" axis="0 -1 0"/>
        <geom class="hande_visual" size="0.011 0.005 0.0233" pos="0 -0.005 0.0233" material="hande_metal"/>
        <geom name="right_pad" class="hande_pad" size="0.011 0.004 0.015" pos="0 -0.004 0.0315"/>
        <site name="right_pad" pos="0 0 0.0315"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="left_finger" class="hande_finger" joint="left_finger"/>
    <general name="right_finger" class="hande_finger" joint="right_finger"/>
  </actuator>

  <sensor>
    <!-- Interaction force between gripper and wrist: excessive-contact-force abort. -->
    <force name="flange_force" site="hande_mount"/>
  </sensor>
</mujoco>
