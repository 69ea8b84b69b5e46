<!-- Task cube_to_fixture: scene.xml plus a fixture, a square nest that takes the cube only when its yaw matches the
     nest's within about 7.5 degrees (17 mm inner half size against the cube's 15 mm: 2 mm clearance per side;
     12 mm high, 6 mm thick walls).
     The blue container stays in the cell (the layout's second slot places it): putting the cube there instead is
     WRONG_CONTAINER. The walls touch the cube only, like the container's (finger reliefs: the pads pass). -->
<mujoco model="racer3_cell_fixture">
  <include file="scene.xml"/>
  <asset>
    <material name="fixture_yellow" rgba="0.92 0.78 0.12 1"/>
  </asset>
  <worldbody>
    <body name="fixture" mocap="true" pos="0.36 -0.14 0.15">
      <geom name="fixture_n" class="container_wall" size="0.023 0.003 0.006" pos="0 0.020 0.006" material="fixture_yellow"/>
      <geom name="fixture_s" class="container_wall" size="0.023 0.003 0.006" pos="0 -0.020 0.006" material="fixture_yellow"/>
      <geom name="fixture_e" class="container_wall" size="0.003 0.017 0.006" pos="0.020 0 0.006" material="fixture_yellow"/>
      <geom name="fixture_w" class="container_wall" size="0.003 0.017 0.006" pos="-0.020 0 0.006" material="fixture_yellow"/>
      <geom class="cell_visual" type="box" size="0.036 0.036 0.0008" pos="0 0 0.0008" material="fixture_yellow"/>
      <site name="fixture" pos="0 0 0" group="4"/>
    </body>
  </worldbody>
</mujoco>
