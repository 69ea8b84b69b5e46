<!-- The Racer 3 laboratory cell, task cube_to_container: the whole model (arm, Hand-E, table, camera, cube,
     container). Loads as it is: mujoco.MjModel.from_xml_path, python -m mujoco.viewer --mjcf. See README.md for
     every number. -->
<mujoco model="racer3_cell">
  <include file="racer3.xml"/>

  <option timestep="0.004" integrator="implicitfast" cone="elliptic" impratio="10" iterations="8"
          ls_iterations="8">
    <flag eulerdamp="disable"/>
  </option>
  <size memory="8M"/>
  <statistic center="0.4 0 0.3" extent="0.9"/>
  <visual>
    <global offwidth="640" offheight="640" azimuth="150" elevation="-25"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.2 0.2 0.2" specular="0 0 0"/>
    <quality shadowsize="2048"/>
  </visual>

  <default>
    <default class="cell_visual">
      <geom contype="0" conaffinity="0" group="2" density="0"/>
    </default>
    <!-- Container walls, visible and colliding: they touch the cube only (finger pads skip them unless the env
         config asks). -->
    <default class="container_wall">
      <geom type="box" contype="0" conaffinity="4" group="0" condim="3" friction="0.6 0.005 0.0001"/>
    </default>
  </default>

  <asset>
    <texture name="table_tex" type="2d" builtin="checker" rgb1="0.58 0.52 0.44" rgb2="0.54 0.48 0.40"
             width="256" height="256"/>
    <material name="table" texture="table_tex" texrepeat="8 8" rgba="1 1 1 1"/>
    <material name="floor" rgba="0.35 0.36 0.38 1"/>
    <material name="cube_green" rgba="0.10 0.70 0.20 1"/>
    <material name="container_blue" rgba="0.15 0.35 0.80 1"/>
    <material name="container_orange" rgba="0.90 0.45 0.10 1"/>
  </asset>

  <worldbody>
    <light name="main" pos="0.9 -0.6 1.6" dir="-0.45 0.3 -0.84" directional="true" castshadow="true"
           diffuse="0.75 0.75 0.72" ambient="0.25 0.25 0.25" specular="0.1 0.1 0.1"/>
    <!-- Work table: its top is 0.15 m above the robot's mounting plane (the arm stands on a plate in a
         recess at the table's back edge), which keeps the wrist away from the J5 = 0 singularity when the
         gripper points down at the table. The plane is the contact surface for cube and finger pads. -->
    <geom name="table" type="plane" size="0.55 0.6 0.02" pos="0.65 0 0.15" material="table"
          contype="2" conaffinity="1" condim="3" friction="0.8 0.005 0.0001"/>
    <geom name="table_body" class="cell_visual" type="box" size="0.55 0.6 0.03" pos="0.65 0 0.1199"
          material="table"/>
    <geom name="mount_plate" class="cell_visual" type="box" size="0.2 0.2 0.01" pos="0 0 -0.01" material="floor"/>
    <geom name="floor" class="cell_visual" type="plane" size="3 3 0.05" pos="0 0 -0.61" material="floor"/>
    <camera name="third_person" pos="1.10 0.50 0.77" xyaxes="-0.5924 0.8057 0.0000 -0.4563 -0.3355 0.8242"
            fovy="43" resolution="224 224"/>

    <body name="cube" pos="0.42 -0.12 0.165">
      <freejoint name="cube"/>
      <geom name="cube" type="box" size="0.015 0.015 0.015" mass="0.03" material="cube_green"
            contype="5" conaffinity="1" condim="4" friction="1.0 0.02 0.0005" priority="0"/>
    </body>

    <!-- Container: 100 x 100 mm inside, 40 mm high, 8 mm walls, open bottom on the table. Mocap: the
         layout sets its pose. -->
    <body name="container" mocap="true" pos="0.42 0.14 0.15">
      <geom name="container_n" class="container_wall" size="0.058 0.004 0.02" pos="0 0.054 0.02" material="container_blue"/>
      <geom name="container_s" class="container_wall" size="0.058 0.004 0.02" pos="0 -0.054 0.02" material="container_blue"/>
      <geom name="container_e" class="container_wall" size="0.004 0.05 0.02" pos="0.054 0 0.02" material="container_blue"/>
      <geom name="container_w" class="container_wall" size="0.004 0.05 0.02" pos="-0.054 0 0.02" material="container_blue"/>
      <geom class="cell_visual" type="box" size="0.058 0.058 0.001" pos="0 0 0.001" material="container_blue"/>
      <site name="container" pos="0 0 0" group="4"/>
    </body>
  </worldbody>
</mujoco>
