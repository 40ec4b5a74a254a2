<!--
  AuboReach scene: the Aubo i5 of aubo_i5.xml and a marker that the environment moves to where the goal
  configuration would put the tool tip (a site: it is drawn but never collides).
-->
<mujoco model="aubo_i5_reach">
  <include file="aubo_i5.xml"/>

  <worldbody>
    <site name="goal_tip" pos="0 -0.3505 1.0085" size="0.03" rgba="0.2 0.8 0.3 0.6"/>
  </worldbody>
</mujoco>
