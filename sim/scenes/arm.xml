<!-- d2e sim: shared table, Cartesian gantry arm with a two-finger gripper, lights and the agent camera.
     Included by every manipulation scene. Table top is z = 0; the workspace is |x|, |y| <= 0.3 m.
     The arm: slide joints arm_x, arm_y, arm_z (position actuators act_x/y/z, gravity compensated by the
     simulator), fingers finger_l / finger_r (opening 0..0.04 m each, actuators act_fl / act_fr).
     Site "grip" is the point between the fingertips; policies move it in end-effector deltas. -->
<mujocoinclude>
  <compiler autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.81" cone="elliptic" impratio="5"/>
  <visual>
    <global offwidth="256" offheight="256"/>
    <quality offsamples="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>
  <asset>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.32 0.34 0.36" rgb2="0.28 0.30 0.32" width="256" height="256"/>
    <material name="floor_mat" texture="floor_tex" texrepeat="6 6"/>
    <texture name="table_tex" type="2d" builtin="flat" rgb1="0.62 0.50 0.38" width="64" height="64" mark="random" markrgb="0.58 0.46 0.34" random="0.3"/>
    <material name="table_mat" texture="table_tex" texrepeat="2 2"/>
    <material name="arm_mat" rgba="0.75 0.75 0.78 1" specular="0.4"/>
    <material name="dark_mat" rgba="0.18 0.18 0.2 1"/>
  </asset>
  <default>
    <geom friction="1 0.005 0.0001" solref="0.01 1"/>
    <default class="finger">
      <geom type="box" size="0.006 0.012 0.018" material="dark_mat" friction="1.5 0.01 0.001" condim="4" mass="0.02"/>
    </default>
  </default>
  <worldbody>
    <light name="key" pos="0.4 -0.6 1.4" dir="-0.3 0.5 -1" diffuse="0.6 0.6 0.6" castshadow="false"/>
    <light name="fill" pos="-0.6 0.4 1.2" dir="0.4 -0.3 -1" diffuse="0.25 0.25 0.25" castshadow="false"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="3 3 0.1" material="floor_mat"/>
    <geom name="table" type="box" pos="0 0 -0.025" size="0.42 0.42 0.025" material="table_mat"/>
    <geom name="table_leg" type="box" pos="0 0 -0.4" size="0.05 0.05 0.35" material="dark_mat" contype="0" conaffinity="0"/>
    <!-- the gantry frame; group 3 is not rendered, so only the column, palm and fingers show -->
    <geom name="rail_l" type="box" pos="-0.44 0 0.5" size="0.015 0.45 0.015" material="arm_mat" contype="0" conaffinity="0" group="3"/>
    <geom name="rail_r" type="box" pos="0.44 0 0.5" size="0.015 0.45 0.015" material="arm_mat" contype="0" conaffinity="0" group="3"/>
    <camera name="agentview" pos="0 -0.5 0.52" xyaxes="1 0 0 0 0.72 0.69" fovy="58"/>
    <camera name="topdown" pos="0 0 1.2" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <body name="carriage_x" pos="0 0 0.5">
      <joint name="arm_x" type="slide" axis="1 0 0" range="-0.32 0.32" damping="40"/>
      <geom name="bridge" type="box" size="0.02 0.45 0.012" material="arm_mat" contype="0" conaffinity="0" mass="0.5" group="3"/>
      <body name="carriage_y" pos="0 0 0">
        <joint name="arm_y" type="slide" axis="0 1 0" range="-0.32 0.32" damping="40"/>
        <geom name="slider" type="box" size="0.035 0.035 0.02" material="dark_mat" contype="0" conaffinity="0" mass="0.3" group="3"/>
        <body name="hand" pos="0 0 -0.3">
          <joint name="arm_z" type="slide" axis="0 0 1" range="-0.19 0.2" damping="40"/>
          <geom name="column" type="cylinder" pos="0 0 0.16" size="0.012 0.14" material="arm_mat" contype="0" conaffinity="0" mass="0.2"/>
          <geom name="palm" type="box" pos="0 0 0.03" size="0.05 0.016 0.01" material="arm_mat" mass="0.1"/>
          <site name="grip" pos="0 0 0" size="0.006" rgba="1 1 0 0.0"/>
          <body name="finger_l" pos="-0.006 0 0.002">
            <joint name="finger_l" type="slide" axis="-1 0 0" range="0 0.04" damping="2"/>
            <geom name="finger_l" class="finger"/>
          </body>
          <body name="finger_r" pos="0.006 0 0.002">
            <joint name="finger_r" type="slide" axis="1 0 0" range="0 0.04" damping="2"/>
            <geom name="finger_r" class="finger"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="act_x" joint="arm_x" kp="1500" ctrlrange="-0.32 0.32"/>
    <position name="act_y" joint="arm_y" kp="1500" ctrlrange="-0.32 0.32"/>
    <position name="act_z" joint="arm_z" kp="1500" ctrlrange="-0.19 0.2"/>
    <position name="act_fl" joint="finger_l" kp="300" ctrlrange="0 0.04" forcerange="-12 12"/>
    <position name="act_fr" joint="finger_r" kp="300" ctrlrange="0 0.04" forcerange="-12 12"/>
  </actuator>
</mujocoinclude>
