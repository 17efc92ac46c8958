<!-- reach: move the gripper to the red marker. The marker (body "target", visual only) is placed at reset. Its
     opaque stem runs down through the table: where it meets the table shows where the marker stands, its length how
     high (a single camera sees neither otherwise). 1.2 cm wide, about a pixel at 64 px (0.6 cm at 35 % opacity broke
     into dashes; docs/results/vapt-image.md). -->
<mujoco model="reach">
  <include file="arm.xml"/>
  <worldbody>
    <body name="target" pos="0.1 0.1 0.15">
      <geom name="target" type="sphere" size="0.022" rgba="0.95 0.1 0.1 0.85" contype="0" conaffinity="0"/>
      <geom name="target_stem" type="cylinder" size="0.006 0.5" pos="0 0 -0.5" rgba="0.8 0.1 0.1 1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
