<!-- pick_place: pick up the red block and put it into the blue bin. Block and bin positions are set at reset. -->
<mujoco model="pick_place">
  <include file="arm.xml"/>
  <default>
    <default class="bin_wall"><geom type="box" rgba="0.15 0.3 0.8 1" mass="1"/></default>
  </default>
  <worldbody>
    <body name="bin" pos="0.15 0 0">
      <geom name="bin_floor" class="bin_wall" pos="0 0 0.003" size="0.07 0.07 0.003"/>
      <geom name="bin_n" class="bin_wall" pos="0 0.066 0.025" size="0.07 0.004 0.025"/>
      <geom name="bin_s" class="bin_wall" pos="0 -0.066 0.025" size="0.07 0.004 0.025"/>
      <geom name="bin_e" class="bin_wall" pos="0.066 0 0.025" size="0.004 0.062 0.025"/>
      <geom name="bin_w" class="bin_wall" pos="-0.066 0 0.025" size="0.004 0.062 0.025"/>
    </body>
    <body name="block" pos="-0.1 0 0.02">
      <freejoint name="block"/>
      <geom name="block" type="box" size="0.02 0.02 0.02" rgba="0.9 0.15 0.12 1" mass="0.05" condim="4"/>
    </body>
  </worldbody>
</mujoco>
