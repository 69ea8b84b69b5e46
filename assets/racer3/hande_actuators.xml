<!-- Actuators and force sensor of the Hand-E: hande.xml and racer3.xml include this file (MJCF <include>, not <attach>: a
     <model file> inside an included file resolves against the wrong folder, so the scenes would not load
     from any working folder but their own). -->
<mujoco>
  <actuator>
    <general name="left_finger" class="hande_finger" joint="left_finger"/>
    <general name="right_finger" class="hande_finger" joint="right_finger"/>
  </actuator>

  <sensor>
    <!-- Interaction force between gripper and wrist: excessive-contact-force abort. -->
    <force name="flange_force" site="hande_mount"/>
  </sensor>
</mujoco>
