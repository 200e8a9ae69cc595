<mujoco model="kaddar9 scene">
  <include file="kaddar9.xml"/>

  <statistic center="0 0 0.7" extent="1.8"/>

  <visual>
    <global offwidth="1280" offheight="960" azimuth="90" elevation="-10"/>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
  </visual>

  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture name="groundplane" type="2d" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <!-- floor mu = 0.7 (a choice [C], same as the optimiser) -->
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" contype="2" conaffinity="1"
          condim="3" friction="0.7 0.005 0.0001" solref="0.01 1"/>
    <camera name="track" mode="trackcom" pos="0 -3.5 1.0" xyaxes="1 0 0 0 0.1 1"/>
    <camera name="side" mode="fixed" pos="1.0 -5 1.0" xyaxes="1 0 0 0 0.1 1"/>
  </worldbody>
</mujoco>
