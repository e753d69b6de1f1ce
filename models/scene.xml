<!--
  armbench scene: the two-link arm on a table, lights, cameras and the target (a mocap body).

  The LASA frame maps onto the table by armbench/sim/workspace.py: LASA (x, y) [mm] lands at
  (0, 0.30) + 0.001·(x, y) [m] in the arm's plane, so the LASA target (0, 0) is 0.30 m straight
  ahead of the shoulder. The cameras look at that point.
-->
<mujoco model="armbench_scene">
  <include file="arm.xml"/>

  <statistic center="0 0.3 0.05" extent="0.5"/>

  <visual>
    <headlight diffuse="0.4 0.4 0.4" ambient="0.2 0.2 0.2" specular="0 0 0"/>
    <global offwidth="1280" offheight="960"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.8 0.8 0.78" rgb2="0.72 0.72 0.7"
             width="300" height="300" mark="edge" markrgb="0.7 0.7 0.7"/>
    <material name="table" texture="grid" texrepeat="10 10" reflectance="0.05"/>
  </asset>

  <worldbody>
    <light name="top" pos="0 0.3 1.5" dir="0 0 -1" diffuse="0.5 0.5 0.5"/>
    <light name="side" pos="0.8 -0.4 1.0" dir="-0.6 0.5 -0.7" diffuse="0.3 0.3 0.3"/>
    <geom name="table" type="box" size="0.5 0.45 0.02" pos="0 0.25 -0.02" material="table"
          contype="0" conaffinity="0"/>
    <camera name="top" pos="0 0.2 1.0" xyaxes="1 0 0 0 1 0" fovy="35"/>
    <camera name="perspective" pos="0.55 -0.35 0.65" xyaxes="0.6 0.8 0 -0.45 0.34 0.83"
            fovy="45"/>
    <body name="target" mocap="true" pos="0 0.3 0.005">
      <geom name="target" type="sphere" size="0.006" rgba="0.1 0.6 0.2 0.8" mass="0"
            contype="0" conaffinity="0" group="1"/>
      <site name="target" size="0.002" rgba="0 0.3 0 1" group="2"/>
    </body>
  </worldbody>

  <keyframe>
    <key name="home" qpos="0.6434 1.8546" mpos="0 0.3 0.005"/>
  </keyframe>
</mujoco>
