<!-- Default classes and materials of the Hand-E: hande.xml and racer3.xml include this file (MJCF <include>, not <attach>: a
     <model file> inside an included file resolves against the wrong folder, so the scenes would not load
     from any working folder but their own). -->
<mujoco>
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
</mujoco>
