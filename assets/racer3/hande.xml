<!-- Robotiq Hand-E parallel gripper with its coupler, attached at the racer3 `flange` site.
     Frame: origin at the flange face, z along the tool axis, fingers slide along y. See README.md. -->
<mujoco model="hande">
  <compiler angle="radian" autolimits="true"/>
  <include file="hande_defaults.xml"/>
  <worldbody>
    <include file="hande_body.xml"/>
  </worldbody>
  <include file="hande_actuators.xml"/>
</mujoco>
