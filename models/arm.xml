<!--
  armbench planar two-link arm (SPEC §5): the `default` embodiment.

  Two hinges about the vertical axis (shoulder, elbow) move a pen tip in a horizontal plane just
  above the table; gravity acts along the hinge axes, so it does no work on the joints. Each joint
  is driven by a velocity servo: ctrl is the commanded joint velocity [rad/s], clamped to
  ctrlrange (the joint velocity limit), torque = kv·(ctrl − q̇) limited to forcerange.

  Units: lengths [m], masses [kg], damping [N·m·s/rad], armature [kg·m²], kv [N·m·s/rad],
  forcerange [N·m], ctrlrange [rad/s]. armbench/sim/embodiment.py composes the other presets and
  the overrides from this file with dm_control.mjcf (it edits the named elements); models/README.md
  explains the numbers.
-->
<mujoco model="armbench_arm">
  <compiler angle="radian" autolimits="true"/>

  <!-- no contacts: the arm touches nothing (all geoms have contype 0); skipping collision
       detection saves 15 % of every step -->
  <option timestep="0.004" integrator="implicitfast">
    <flag contact="disable"/>
  </option>

  <!-- 16 KiB of arena and stack per MjData: the arm uses ~1.1 KiB and ~0.5 KiB with both joint
       limits active (tests/test_model.py checks the headroom), and a small MjData stays in
       cache. -->
  <size memory="16K"/>

  <default>
    <default class="arm">
      <joint type="hinge" axis="0 0 1" damping="0.1" armature="0.01"/>
      <geom type="capsule" contype="0" conaffinity="0" group="1" density="0"/>
      <site group="2" size="0.006" rgba="0.9 0.2 0.2 1"/>
      <velocity forcelimited="true" ctrllimited="true"/>
      <default class="link">
        <geom rgba="0.85 0.55 0.2 1"/>
      </default>
      <default class="visual">
        <geom mass="0" rgba="0.25 0.25 0.3 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0.05" childclass="arm">
      <geom name="base" class="visual" type="cylinder" size="0.04 0.025" pos="0 0 -0.025"/>
      <body name="upper_arm">
        <joint name="shoulder" range="-1.0 2.6"/>
        <geom name="upper_arm" class="link" fromto="0 0 0 0.25 0 0" size="0.02" mass="1.0"/>
        <site name="shoulder" pos="0 0 0"/>
        <body name="forearm" pos="0.25 0 0">
          <joint name="elbow" range="0.15 2.8"/>
          <geom name="forearm" class="link" fromto="0 0 0 0.25 0 0" size="0.015" mass="0.6"/>
          <geom name="pen" class="visual" type="cylinder" size="0.004 0.02" pos="0.25 0 -0.025"
                rgba="0.1 0.1 0.1 1"/>
          <site name="elbow" pos="0 0 0"/>
          <site name="pen_tip" pos="0.25 0 -0.045"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="shoulder" class="arm" joint="shoulder" kv="10" forcerange="-20 20"
              ctrlrange="-3 3"/>
    <velocity name="elbow" class="arm" joint="elbow" kv="5" forcerange="-10 10"
              ctrlrange="-3 3"/>
  </actuator>
</mujoco>
