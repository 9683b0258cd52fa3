<!-- The paper's gap course across the whole path: a pallet 15 cm high and 90 cm long
     (x 1.0..1.9 m), a 10 cm gap down to the ground (x 1.9..2.0 m), a beam 15 cm high and
     30 cm long (x 2.0..2.3 m), then flat ground. -->
<mujoco model="hyq gap">
  <include file="../hyq.xml"/>
  <include file="world.xml"/>
  <worldbody>
    <geom name="pallet" class="obstacle" pos="1.45 0 0.075" size="0.45 2.0 0.075"/>
    <geom name="beam" class="obstacle" pos="2.15 0 0.075" size="0.15 2.0 0.075"/>
  </worldbody>
</mujoco>
