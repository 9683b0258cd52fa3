<!-- Flat ground. -->
<mujoco model="hyq flat">
  <include file="../hyq.xml"/>
  <include file="world.xml"/>
</mujoco>
