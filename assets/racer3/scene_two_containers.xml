<!-- Task cube_to_target_container: scene.xml plus a second (orange) container. The task id names the target. -->
<mujoco model="racer3_cell_two_containers">
  <include file="scene.xml"/>
  <worldbody>
    <body name="container_b" mocap="true" pos="0.30 -0.20 0.15">
      <geom name="container_b_n" class="container_wall" size="0.058 0.004 0.02" pos="0 0.054 0.02" material="container_orange"/>
      <geom name="container_b_s" class="container_wall" size="0.058 0.004 0.02" pos="0 -0.054 0.02" material="container_orange"/>
      <geom name="container_b_e" class="container_wall" size="0.004 0.05 0.02" pos="0.054 0 0.02" material="container_orange"/>
      <geom name="container_b_w" class="container_wall" size="0.004 0.05 0.02" pos="-0.054 0 0.02" material="container_orange"/>
      <geom class="cell_visual" type="box" size="0.058 0.058 0.001" pos="0 0 0.001" material="container_orange"/>
      <site name="container_b" pos="0 0 0" group="4"/>
    </body>
  </worldbody>
</mujoco>
