<!-- push: push the red block onto the green goal disk. Block and goal positions are set at reset. -->
<mujoco model="push">
  <include file="arm.xml"/>
  <worldbody>
    <body name="goal" pos="0.1 0 0.0005">
      <geom name="goal" type="cylinder" size="0.04 0.0005" rgba="0.1 0.8 0.2 1" contype="0" conaffinity="0"/>
    </body>
    <body name="block" pos="0 0 0.02">
      <freejoint name="block"/>
      <geom name="block" type="box" size="0.02 0.02 0.02" rgba="0.9 0.15 0.12 1" mass="0.1" friction="0.6 0.005 0.0001" condim="4"/>
    </body>
  </worldbody>
</mujoco>
