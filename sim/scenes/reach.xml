<!-- reach: move the gripper to the red marker. The marker (body "target", visual only) is placed at reset. -->
<mujoco model="reach">
  <include file="arm.xml"/>
  <worldbody>
    <body name="target" pos="0.1 0.1 0.15">
      <geom name="target" type="sphere" size="0.022" rgba="0.95 0.1 0.1 0.85" contype="0" conaffinity="0"/>
      <geom name="target_stem" type="cylinder" size="0.003 0.5" pos="0 0 -0.5" rgba="0.95 0.1 0.1 0.35" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
