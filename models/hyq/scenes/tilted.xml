<!-- Terrain the template generator does not make (it draws level-topped bars, gaps, blocks
     and stairs, and mildly rough ground): sloped and tilted surfaces. A ramp rising 6 deg
     to 8.4 cm (x 0.80..1.60 m), a level deck (x 1.60..1.90 m), three slabs rolled 8 deg
     sideways, alternately, with 4 cm gaps to the ground between them (x 1.92..2.48 m), and
     a ramp falling 6 deg back to the ground (x 2.50..3.30 m). Angles are in radians, as
     hyq.xml's compiler reads them (0.10472 = 6 deg, 0.139626 = 8 deg). -->
<mujoco model="hyq tilted">
  <include file="../hyq.xml"/>
  <include file="world.xml"/>
  <worldbody>
    <geom name="ramp_up" class="obstacle" pos="1.2 0 0.012" size="0.4 2.0 0.03" euler="0 -0.10472 0"/>
    <geom name="deck" class="obstacle" pos="1.75 0 0.042" size="0.15 2.0 0.042"/>
    <geom name="slab1" class="obstacle" pos="2.0 0 0.042" size="0.08 2.0 0.042" euler="0.139626 0 0"/>
    <geom name="slab2" class="obstacle" pos="2.2 0 0.042" size="0.08 2.0 0.042" euler="-0.139626 0 0"/>
    <geom name="slab3" class="obstacle" pos="2.4 0 0.042" size="0.08 2.0 0.042" euler="0.139626 0 0"/>
    <geom name="ramp_down" class="obstacle" pos="2.9 0 0.012" size="0.4 2.0 0.03" euler="0 0.10472 0"/>
  </worldbody>
</mujoco>
