<!-- Shared world for every scene: ground, light, ground material. Scenes add obstacles. -->
<mujoco>
  <visual>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.6 0.6 0.6"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.3 0.35" rgb2="0.35 0.4 0.45" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
    <material name="obstacle" rgba="0.7 0.5 0.3 1"/>
  </asset>
  <default>
    <default class="obstacle">
      <geom type="box" material="obstacle" friction="0.9 0.02 0.001"/>
    </default>
  </default>
  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="ground" type="plane" size="0 0 0.05" material="grid" friction="0.9 0.02 0.001"/>
  </worldbody>
</mujoco>
