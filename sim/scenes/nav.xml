<!-- nav: a mobile base with a forward camera drives to the red ball in a 4 m x 4 m room with box obstacles.
     The base moves on slide joints base_x, base_y and hinge base_yaw driven by velocity actuators; the
     simulator turns (forward speed, turn rate) into them. Obstacles and the goal are placed at reset. -->
<mujoco model="nav">
  <compiler autolimits="true"/>
  <option timestep="0.004" gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="256" offheight="256"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
  </visual>
  <asset>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.55 0.55 0.52" rgb2="0.45 0.45 0.43" width="256" height="256"/>
    <material name="floor_mat" texture="floor_tex" texrepeat="8 8"/>
    <material name="wall_mat" rgba="0.82 0.80 0.74 1"/>
    <material name="obstacle_mat" rgba="0.45 0.32 0.2 1"/>
    <material name="robot_mat" rgba="0.25 0.25 0.3 1"/>
  </asset>
  <default>
    <default class="obstacle"><geom type="box" size="0.2 0.2 0.3" material="obstacle_mat"/></default>
  </default>
  <worldbody>
    <light name="ceiling" pos="0 0 3.5" dir="0 0 -1" diffuse="0.6 0.6 0.6" castshadow="false"/>
    <geom name="floor" type="plane" size="2 2 0.1" material="floor_mat"/>
    <geom name="wall_n" type="box" pos="0 2.05 0.4" size="2.1 0.05 0.4" material="wall_mat"/>
    <geom name="wall_s" type="box" pos="0 -2.05 0.4" size="2.1 0.05 0.4" material="wall_mat"/>
    <geom name="wall_e" type="box" pos="2.05 0 0.4" size="0.05 2.0 0.4" material="wall_mat"/>
    <geom name="wall_w" type="box" pos="-2.05 0 0.4" size="0.05 2.0 0.4" material="wall_mat"/>
    <camera name="overview" pos="0 0 6.2" xyaxes="1 0 0 0 1 0" fovy="40"/>
    <body name="obstacle0" pos="0.8 0.8 0.3"><geom name="obstacle0" class="obstacle"/></body>
    <body name="obstacle1" pos="-0.8 0.8 0.3"><geom name="obstacle1" class="obstacle" rgba="0.3 0.45 0.3 1"/></body>
    <body name="obstacle2" pos="0.8 -0.8 0.3"><geom name="obstacle2" class="obstacle" rgba="0.35 0.35 0.5 1"/></body>
    <body name="obstacle3" pos="-0.8 -0.8 0.3"><geom name="obstacle3" class="obstacle"/></body>
    <body name="obstacle4" pos="0 0 0.3"><geom name="obstacle4" class="obstacle" rgba="0.5 0.45 0.25 1"/></body>
    <body name="goal" pos="1.5 1.5 0">
      <geom name="goal_stand" type="cylinder" pos="0 0 0.15" size="0.05 0.15" rgba="0.9 0.9 0.9 1"/>
      <geom name="goal" type="sphere" pos="0 0 0.38" size="0.12" rgba="0.95 0.1 0.1 1"/>
    </body>
    <body name="base" pos="0 0 0.1">
      <joint name="base_x" type="slide" axis="1 0 0" damping="5"/>
      <joint name="base_y" type="slide" axis="0 1 0" damping="5"/>
      <joint name="base_yaw" type="hinge" axis="0 0 1" damping="1"/>
      <geom name="base" type="cylinder" size="0.15 0.08" material="robot_mat" mass="5" friction="0.1 0.005 0.0001"/>
      <geom name="mast" type="box" pos="0.08 0 0.16" size="0.03 0.03 0.08" material="robot_mat" contype="0" conaffinity="0"/>
      <geom name="nose" type="box" pos="0.14 0 0.05" size="0.02 0.06 0.02" rgba="0.9 0.8 0.1 1" contype="0" conaffinity="0"/>
      <camera name="ego" pos="0.12 0 0.26" xyaxes="0 -1 0 0.2 0 1" fovy="75"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="act_vx" joint="base_x" kv="200"/>
    <velocity name="act_vy" joint="base_y" kv="200"/>
    <velocity name="act_wz" joint="base_yaw" kv="20"/>
  </actuator>
</mujoco>
