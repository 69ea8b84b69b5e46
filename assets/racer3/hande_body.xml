<!-- The body tree of the Hand-E: hande.xml and racer3.xml include this file (MJCF <include>, not <attach>: a
     <model file> inside an included file resolves against the wrong folder, so the scenes would not load
     from any working folder but their own). -->
<mujoco>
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
</mujoco>
