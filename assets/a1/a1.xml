<!--
  Unitree A1: its published physical parameters (docs/MODEL.md gives every value with its
  source; tests/test_robot.py checks this file against that table).
  - Inertials: MuJoCo Menagerie's unitree_a1, which copies Unitree's A1 description: the trunk's
    full inertia tensor, and each leg link's principal moments with their orientation. The foot
    (0.06 kg) is part of the calf (0.226 kg). Total mass 12.453 kg.
  - Collision: the primitives of Unitree's A1 description as Unitree's own MuJoCo model
    (unitree_mujoco, data/a1) gives them: the trunk box, a cylinder at each hip motor, a box along
    each thigh and calf, a sphere at each foot. Every one of them touches the floor
    (contype 0 / conaffinity 1 here, the floor contype 1 / conaffinity 0): the robot's links
    collide with the floor only, not with each other.
  - Joints: damping, armature and frictionloss of Unitree's MuJoCo model of the A1; ranges and
    the 33.5 N*m torque limit of Unitree's description.
  - Contacts: MuJoCo's defaults but the time constant, 0.01 s (twice the 5 ms physics step, the
    stiffest MuJoCo's soft contacts allow there) for the A1's hard rubber feet.
  The joints are torque-driven (motor actuators); the PD law that turns joint-position targets
  into torques runs in a1_brax (robot.py) every physics step, so that motor-strength
  randomisation and the torque reward see the torque actually applied.
-->
<mujoco model="a1">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="a1">
      <joint damping="0.01" armature="0.01" frictionloss="0.2"/>
      <motor ctrlrange="-33.5 33.5"/>
      <default class="collision">
        <geom contype="0" conaffinity="1" condim="3" friction="0.875 0.005 0.0001" solref="0.01 1"
              rgba="0.15 0.15 0.15 1"/>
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
      <geom name="trunk" class="collision" type="box" size="0.1335 0.097 0.057" rgba="0.85 0.55 0.1 1"/>
      <site name="imu" pos="0 0 0"/>

      <body name="FR_hip" pos="0.183 -0.047 0">
        <inertial pos="-0.003311 -0.000635 3.1e-05" quat="0.507528 0.506268 0.491507 0.494499" mass="0.696"
                  diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="FR_hip_joint" class="hip"/>
        <geom name="FR_hip" class="collision" type="cylinder" size="0.04 0.04" pos="0 -0.055 0" zaxis="0 1 0"/>
        <body name="FR_thigh" pos="0 -0.08505 0">
          <inertial pos="-0.003237 0.022327 -0.027326" quat="0.999125 -0.00256393 -0.0409531 -0.00806091" mass="1.013"
                    diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="FR_thigh_joint" class="thigh"/>
          <geom name="FR_thigh" class="collision" type="box" size="0.017 0.01225 0.1" pos="0 0 -0.1"/>
          <body name="FR_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" quat="0.706886 0.017653 0.017653 0.706886" mass="0.226"
                      diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="FR_calf_joint" class="calf"/>
            <geom name="FR_calf" class="collision" type="box" size="0.008 0.008 0.1" pos="0 0 -0.1"/>
            <geom name="FR_foot" class="collision" type="sphere" size="0.02" pos="0 0 -0.2" rgba="0.1 0.1 0.1 1"/>
            <site name="FR_foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
      <body name="FL_hip" pos="0.183 0.047 0">
        <inertial pos="-0.003311 0.000635 3.1e-05" quat="0.494499 0.491507 0.506268 0.507528" mass="0.696"
                  diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="FL_hip_joint" class="hip"/>
        <geom name="FL_hip" class="collision" type="cylinder" size="0.04 0.04" pos="0 0.055 0" zaxis="0 1 0"/>
        <body name="FL_thigh" pos="0 0.08505 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" quat="0.999125 0.00256393 -0.0409531 0.00806091" mass="1.013"
                    diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="FL_thigh_joint" class="thigh"/>
          <geom name="FL_thigh" class="collision" type="box" size="0.017 0.01225 0.1" pos="0 0 -0.1"/>
          <body name="FL_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" quat="0.706886 0.017653 0.017653 0.706886" mass="0.226"
                      diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="FL_calf_joint" class="calf"/>
            <geom name="FL_calf" class="collision" type="box" size="0.008 0.008 0.1" pos="0 0 -0.1"/>
            <geom name="FL_foot" class="collision" type="sphere" size="0.02" pos="0 0 -0.2" rgba="0.1 0.1 0.1 1"/>
            <site name="FL_foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.183 -0.047 0">
        <inertial pos="0.003311 -0.000635 3.1e-05" quat="0.491507 0.494499 0.507528 0.506268" mass="0.696"
                  diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="RR_hip_joint" class="hip"/>
        <geom name="RR_hip" class="collision" type="cylinder" size="0.04 0.04" pos="0 -0.055 0" zaxis="0 1 0"/>
        <body name="RR_thigh" pos="0 -0.08505 0">
          <inertial pos="-0.003237 0.022327 -0.027326" quat="0.999125 -0.00256393 -0.0409531 -0.00806091" mass="1.013"
                    diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="RR_thigh_joint" class="thigh"/>
          <geom name="RR_thigh" class="collision" type="box" size="0.017 0.01225 0.1" pos="0 0 -0.1"/>
          <body name="RR_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" quat="0.706886 0.017653 0.017653 0.706886" mass="0.226"
                      diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="RR_calf_joint" class="calf"/>
            <geom name="RR_calf" class="collision" type="box" size="0.008 0.008 0.1" pos="0 0 -0.1"/>
            <geom name="RR_foot" class="collision" type="sphere" size="0.02" pos="0 0 -0.2" rgba="0.1 0.1 0.1 1"/>
            <site name="RR_foot" pos="0 0 -0.2"/>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.183 0.047 0">
        <inertial pos="0.003311 0.000635 3.1e-05" quat="0.506268 0.507528 0.494499 0.491507" mass="0.696"
                  diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="RL_hip_joint" class="hip"/>
        <geom name="RL_hip" class="collision" type="cylinder" size="0.04 0.04" pos="0 0.055 0" zaxis="0 1 0"/>
        <body name="RL_thigh" pos="0 0.08505 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" quat="0.999125 0.00256393 -0.0409531 0.00806091" mass="1.013"
                    diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="RL_thigh_joint" class="thigh"/>
          <geom name="RL_thigh" class="collision" type="box" size="0.017 0.01225 0.1" pos="0 0 -0.1"/>
          <body name="RL_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" quat="0.706886 0.017653 0.017653 0.706886" mass="0.226"
                      diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="RL_calf_joint" class="calf"/>
            <geom name="RL_calf" class="collision" type="box" size="0.008 0.008 0.1" pos="0 0 -0.1"/>
            <geom name="RL_foot" class="collision" type="sphere" size="0.02" pos="0 0 -0.2" rgba="0.1 0.1 0.1 1"/>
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
