<!--
  Unitree A1, written from its published figures (Unitree's URDF as used by MuJoCo Menagerie's
  unitree_a1; docs/MODEL.md). Primitive geoms only. Collision: the four foot spheres and the
  trunk box (fall detection) against the floor; everything else is visual (group 1, no contacts).
  Joints are torque-driven (motor actuators, +-33.5 N*m); the PD law that turns joint-position
  targets into torques runs in a1_brax/robot.py every physics step, so that motor-strength
  randomisation and the torque reward see the torque actually applied.
-->
<mujoco model="a1">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="a1">
      <joint damping="0.1" armature="0.01"/>
      <motor ctrlrange="-33.5 33.5"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="1" rgba="0.15 0.15 0.15 1"/>
      </default>
      <default class="collision">
        <geom contype="0" conaffinity="1" group="3" condim="3" friction="0.875 0.005 0.0001"/>
      </default>
      <default class="hip">
        <joint axis="1 0 0" range="-0.802851 0.802851"/>
      </default>
      <default class="thigh">
        <joint axis="0 1 0" range="-1.0472 4.18879"/>
      </default>
      <default class="calf">
        <joint axis="0 1 0" range="-2.69653 -0.916298"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="trunk" pos="0 0 0.30" childclass="a1">
      <freejoint name="root"/>
      <inertial pos="0 0.0041 -0.0005" mass="4.713"
                fullinertia="0.0158533 0.0377999 0.0456542 -3.66e-5 -6.11e-5 -2.75e-5"/>
      <geom name="trunk_visual" class="visual" type="box" size="0.1335 0.097 0.057" rgba="0.85 0.55 0.1 1"/>
      <geom name="trunk_collision" class="collision" type="box" size="0.125 0.04 0.057"/>
      <site name="imu" pos="0 0 0"/>

      <body name="FR_hip" pos="0.183 -0.047 0">
        <inertial pos="-0.003311 -0.000635 3.1e-5" mass="0.696" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="FR_hip_joint" class="hip"/>
        <geom class="visual" type="cylinder" size="0.046 0.02" zaxis="1 0 0"/>
        <body name="FR_thigh" pos="0 -0.08505 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="FR_thigh_joint" class="thigh"/>
          <geom class="visual" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.2"/>
          <body name="FR_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" mass="0.226" diaginertia="0.00340344 0.00339393 3.54834e-5"/>
            <joint name="FR_calf_joint" class="calf"/>
            <geom class="visual" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.2"/>
            <geom name="FR_foot" class="collision" type="sphere" size="0.02" pos="0 0 -0.2"/>
            <site name="FR_foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>

      <body name="FL_hip" pos="0.183 0.047 0">
        <inertial pos="-0.003311 0.000635 3.1e-5" mass="0.696" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="FL_hip_joint" class="hip"/>
        <geom class="visual" type="cylinder" size="0.046 0.02" zaxis="1 0 0"/>
        <body name="FL_thigh" pos="0 0.08505 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="FL_thigh_joint" class="thigh"/>
          <geom class="visual" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.2"/>
          <body name="FL_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" mass="0.226" diaginertia="0.00340344 0.00339393 3.54834e-5"/>
            <joint name="FL_calf_joint" class="calf"/>
            <geom class="visual" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.2"/>
            <geom name="FL_foot" class="collision" type="sphere" size="0.02" pos="0 0 -0.2"/>
            <site name="FL_foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.183 -0.047 0">
        <inertial pos="0.003311 -0.000635 3.1e-5" mass="0.696" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="RR_hip_joint" class="hip"/>
        <geom class="visual" type="cylinder" size="0.046 0.02" zaxis="1 0 0"/>
        <body name="RR_thigh" pos="0 -0.08505 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="RR_thigh_joint" class="thigh"/>
          <geom class="visual" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.2"/>
          <body name="RR_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" mass="0.226" diaginertia="0.00340344 0.00339393 3.54834e-5"/>
            <joint name="RR_calf_joint" class="calf"/>
            <geom class="visual" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.2"/>
            <geom name="RR_foot" class="collision" type="sphere" size="0.02" pos="0 0 -0.2"/>
            <site name="RR_foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.183 0.047 0">
        <inertial pos="0.003311 0.000635 3.1e-5" mass="0.696" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="RL_hip_joint" class="hip"/>
        <geom class="visual" type="cylinder" size="0.046 0.02" zaxis="1 0 0"/>
        <body name="RL_thigh" pos="0 0.08505 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="RL_thigh_joint" class="thigh"/>
          <geom class="visual" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.2"/>
          <body name="RL_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" mass="0.226" diaginertia="0.00340344 0.00339393 3.54834e-5"/>
            <joint name="RL_calf_joint" class="calf"/>
            <geom class="visual" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.2"/>
            <geom name="RL_foot" class="collision" type="sphere" size="0.02" pos="0 0 -0.2"/>
            <site name="RL_foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor class="a1" name="FR_hip" joint="FR_hip_joint"/>
    <motor class="a1" name="FR_thigh" joint="FR_thigh_joint"/>
    <motor class="a1" name="FR_calf" joint="FR_calf_joint"/>
    <motor class="a1" name="FL_hip" joint="FL_hip_joint"/>
    <motor class="a1" name="FL_thigh" joint="FL_thigh_joint"/>
    <motor class="a1" name="FL_calf" joint="FL_calf_joint"/>
    <motor class="a1" name="RR_hip" joint="RR_hip_joint"/>
    <motor class="a1" name="RR_thigh" joint="RR_thigh_joint"/>
    <motor class="a1" name="RR_calf" joint="RR_calf_joint"/>
    <motor class="a1" name="RL_hip" joint="RL_hip_joint"/>
    <motor class="a1" name="RL_thigh" joint="RL_thigh_joint"/>
    <motor class="a1" name="RL_calf" joint="RL_calf_joint"/>
  </actuator>
</mujoco>
