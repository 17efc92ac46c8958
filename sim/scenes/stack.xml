<!-- stack: put the red block on top of the blue block. Both positions are set at reset. -->
<mujoco model="stack">
  <include file="arm.xml"/>
  <worldbody>
    <body name="block" pos="-0.1 0 0.02">
      <freejoint name="block"/>
      <geom name="block" type="box" size="0.02 0.02 0.02" rgba="0.9 0.15 0.12 1" mass="0.05" condim="4"/>
    </body>
    <body name="base_block" pos="0.1 0 0.02">
      <freejoint name="base_block"/>
      <geom name="base_block" type="box" size="0.025 0.025 0.02" rgba="0.15 0.3 0.85 1" mass="0.2" condim="4"/>
    </body>
  </worldbody>
</mujoco>
