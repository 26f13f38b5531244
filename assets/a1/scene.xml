<!-- The A1 on a flat floor. Physics options (timestep, solver iterations) are set from the
     config in a1_brax/robot.py; the values here are the defaults for native MuJoCo viewing. -->
<mujoco model="a1 scene">
  <include file="a1.xml"/>
  <option timestep="0.005" iterations="4" ls_iterations="4">
    <flag eulerdamp="disable"/>
  </option>
  <statistic center="0 0 0.2" extent="1.0"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="-130" elevation="-20" offwidth="640" offheight="480"/>
  </visual>
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="groundplane"
          contype="1" conaffinity="0" condim="3" friction="0.875 0.005 0.0001"/>
    <camera name="track" mode="trackcom" pos="0.8 -1.6 0.6" xyaxes="0.894 0.447 0 -0.13 0.26 0.96"/>
  </worldbody>
</mujoco>
