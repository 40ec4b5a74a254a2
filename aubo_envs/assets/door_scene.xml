<!--
  DoorOpening scene: the Aubo i5 of aubo_i5.xml in front of a closed door on a damped vertical hinge.

  The door (0.5 m wide, 0.8 m tall, 3 kg) hangs in a frame 0.5 m in front of the robot; its hinge is on the robot's
  left and it swings away from the robot when pushed. A lever handle near the free edge points at the robot. The door
  and the frame collide with the arm (contype 1 / conaffinity 2, as the floor) but not with each other: the hinge's
  range stops the door at closed (0 rad) and at fully open (1.4 rad).
-->
<mujoco model="aubo_i5_door">
  <include file="aubo_i5.xml"/>

  <asset>
    <material name="door" rgba="0.7 0.5 0.32 1"/>
    <material name="frame" rgba="0.85 0.85 0.8 1"/>
    <material name="handle" rgba="0.75 0.75 0.78 1"/>
  </asset>

  <worldbody>
    <!-- Drawn where the handle will be when the door stands at the target angle; the environment moves it. -->
    <site name="target_handle" pos="0.425 -0.24 0.5" size="0.025" rgba="0.2 0.8 0.3 0.6"/>
    <camera name="door_view" pos="-0.1 -1.55 1.35" xyaxes="0.928 -0.371 0 0.185 0.463 0.867"/>

    <geom name="frame_hinge_post" class="world" type="box" pos="0.5 0.235 0.45" size="0.03 0.03 0.45" material="frame"/>
    <geom name="frame_latch_post" class="world" type="box" pos="0.5 -0.335 0.45" size="0.03 0.03 0.45" material="frame"/>
    <geom name="frame_lintel" class="world" type="box" pos="0.5 -0.05 0.88" size="0.03 0.315 0.02" material="frame"/>

    <!-- The body frame sits on the hinge axis; the panel extends along -y, so opening (+z rotation) swings it to +x. -->
    <body name="door" pos="0.5 0.2 0">
      <joint name="door_hinge" type="hinge" axis="0 0 1" range="0 1.4" damping="5" frictionloss="0.5" armature="0.02"/>
      <geom name="door_panel" class="world" type="box" pos="0 -0.25 0.45" size="0.015 0.245 0.4" mass="3" material="door"/>
      <geom name="handle_standoff" class="world" type="cylinder" fromto="-0.015 -0.44 0.5 -0.075 -0.44 0.5" size="0.012"
            mass="0.1" material="handle"/>
      <geom name="handle_lever" class="world" type="capsule" fromto="-0.075 -0.44 0.5 -0.075 -0.33 0.5" size="0.013"
            mass="0.1" material="handle"/>
      <site name="handle" pos="-0.075 -0.44 0.5" size="0.015" rgba="0.9 0.6 0.1 1"/>
    </body>
  </worldbody>
</mujoco>
