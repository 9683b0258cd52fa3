<!-- The step: a 15 cm high, 90 cm long pallet across the whole path, from x = 1.0 m to 1.9 m. -->
<mujoco model="hyq step">
  <include file="../hyq.xml"/>
  <include file="world.xml"/>
  <worldbody>
    <geom name="pallet" class="obstacle" pos="1.45 0 0.075" size="0.45 2.0 0.075"/>
  </worldbody>
</mujoco>
