<!--
  Aubo i5 on a floor: the robot that reach_scene.xml and door_scene.xml include.

  Kinematics and inertials follow aubo_description/urdf/aubo_i5.urdf (AuboRobot/aubo_robot, BSD): each body's
  pos/euler is the URDF joint origin (euler uses the URDF's fixed-axis roll-pitch-yaw, hence eulerseq="XYZ"), every
  joint turns about its local z, and the inertials are the URDF's, so the links weigh 9.88 kg in total. The meshes
  of the URDF are not public, so the geometry is capsules and cylinders sized to the links; the pusher tool carries
  no mass. The arm's geoms collide with the world (floor, door) but not with each other.
-->
<mujoco model="aubo_i5">
  <compiler angle="radian" eulerseq="XYZ" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="4096"/>
    <headlight diffuse="0.5 0.5 0.5" ambient="0.25 0.25 0.25"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.6 0.75 0.9" rgb2="0.2 0.25 0.3" width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.36" rgb2="0.42 0.44 0.46" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0.1"/>
    <material name="link" rgba="0.92 0.92 0.9 1"/>
    <material name="joint_cap" rgba="0.2 0.35 0.6 1"/>
    <material name="tool" rgba="0.25 0.25 0.25 1"/>
  </asset>

  <default>
    <!-- contype 2 / conaffinity 1: arm geoms touch the world (contype 1, conaffinity 2) but never each other. -->
    <default class="arm">
      <geom contype="2" conaffinity="1" material="link" condim="3" friction="0.8 0.02 0.001"/>
      <joint axis="0 0 1" range="-3.04 3.04"/>
      <default class="big_joint">
        <joint damping="2" armature="0.2"/>
        <position ctrlrange="-3.04 3.04" forcerange="-150 150"/>
      </default>
      <!-- The wrist links weigh 0.16 - 0.5 kg; armature keeps their stiff position servos stable at 2 ms steps. -->
      <default class="wrist_joint">
        <joint damping="0.5" armature="0.05"/>
        <position ctrlrange="-3.04 3.04" forcerange="-30 30"/>
      </default>
      <default class="cap">
        <geom material="joint_cap" type="cylinder"/>
      </default>
    </default>
    <default class="world">
      <geom contype="1" conaffinity="2" condim="3"/>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="-1 -2 3" dir="0.3 0.6 -1" directional="true" castshadow="true" diffuse="0.6 0.6 0.6"/>
    <geom name="floor" class="world" type="plane" size="3 3 0.05" material="floor"/>
    <camera name="overview" pos="1.7 -1.5 1.4" xyaxes="0.636 0.772 0 -0.292 0.240 0.926"/>

    <!-- gravcomp: the controller cancels gravity, as the real arm's does, so position servos hold without sag. -->
    <body name="base_link" childclass="arm">
      <inertial pos="0 0.0015384 0.020951" mass="0.83419" fullinertia="0.0014414 0.0013542 0.0024659 0 0 -1.4364e-05"/>
      <geom name="base" type="cylinder" fromto="0 0 0 0 0 0.07" size="0.075"/>

      <body name="shoulder_Link" pos="0 0 0.122" euler="0 0 3.14159265358979" gravcomp="1">
        <inertial pos="0 0.0053496 -0.0088369" mass="1.57658" fullinertia="0.004064 0.0039286 0.003087 0 0 -0.00016015"/>
        <joint name="shoulder" class="big_joint"/>
        <geom name="shoulder_housing" class="cap" fromto="0 0 -0.05 0 0 0.05" size="0.065"/>
        <geom name="shoulder_neck" type="cylinder" fromto="0 0 0 0 0.06 0" size="0.055"/>

        <body name="upperArm_Link" pos="0 0.1215 0" euler="-1.5707963267949 -1.5707963267949 0" gravcomp="1">
          <inertial pos="0.204 0 0.012764" mass="4.04176" fullinertia="0.009654 0.14499 0.14261 0 0 0"/>
          <joint name="upperArm" class="big_joint"/>
          <geom name="upperArm_housing" class="cap" fromto="0 0 -0.06 0 0 0.06" size="0.065"/>
          <geom name="upperArm_tube" type="capsule" fromto="0.06 0 0 0.35 0 0" size="0.05"/>
          <geom name="elbow_housing" class="cap" fromto="0.408 0 -0.055 0.408 0 0.055" size="0.055"/>

          <body name="foreArm_Link" pos="0.408 0 0" euler="-3.14159265358979 0 0" gravcomp="1">
            <inertial pos="0.18892 0 0.098103" mass="2.27146" fullinertia="0.0021432 0.044393 0.044127 0 -0.00073121 0"/>
            <joint name="foreArm" class="big_joint"/>
            <geom name="foreArm_tube" type="capsule" fromto="0.05 0 0 0.33 0 0" size="0.04"/>

            <body name="wrist1_Link" pos="0.376 0 0" euler="3.14159265358979 0 1.5707963267949" gravcomp="1">
              <inertial pos="0 0.0062481 -0.0039237" mass="0.50048" fullinertia="0.00071195 0.00040588 0.00068557 0 0 -2.3081e-05"/>
              <joint name="wrist1" class="wrist_joint"/>
              <geom name="wrist1_housing" class="cap" fromto="0 0 -0.045 0 0 0.045" size="0.045"/>
              <geom name="wrist1_neck" type="capsule" fromto="0 0.02 0 0 0.06 0" size="0.04"/>

              <body name="wrist2_Link" pos="0 0.1025 0" euler="-1.5707963267949 0 0" gravcomp="1">
                <inertial pos="0 -0.0062481 -0.0039237" mass="0.50048" fullinertia="0.00071195 0.00040588 0.00068557 0 0 2.3081e-05"/>
                <joint name="wrist2" class="wrist_joint"/>
                <geom name="wrist2_housing" class="cap" fromto="0 0 -0.045 0 0 0.045" size="0.045"/>
                <geom name="wrist2_neck" type="capsule" fromto="0 -0.02 0 0 -0.055 0" size="0.04"/>

                <body name="wrist3_Link" pos="0 -0.094 0" euler="1.5707963267949 0 0" gravcomp="1">
                  <inertial pos="0 0.00017579 -0.021329" mass="0.15831" fullinertia="7.3138e-05 7.1953e-05 0.00010877 0 0 0"/>
                  <joint name="wrist3" class="wrist_joint"/>
                  <geom name="wrist3_flange" class="cap" fromto="0 0 -0.035 0 0 0" size="0.045"/>
                  <!-- The pusher tool: a massless mount and finger whose rounded tip is the end-effector site. -->
                  <geom name="tool_mount" type="cylinder" fromto="0 0 0 0 0 0.025" size="0.032" material="tool"/>
                  <geom name="tool_finger" type="capsule" fromto="0 0 0.025 0 0 0.12" size="0.015" material="tool"/>
                  <site name="tool_tip" pos="0 0 0.135" size="0.01" rgba="0.9 0.2 0.2 1"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Position servos on all six joints; kv adds damping that implicitfast integrates stably. -->
  <actuator>
    <position name="shoulder" joint="shoulder" class="big_joint" kp="2000" kv="120"/>
    <position name="upperArm" joint="upperArm" class="big_joint" kp="2500" kv="150"/>
    <position name="foreArm" joint="foreArm" class="big_joint" kp="1500" kv="80"/>
    <position name="wrist1" joint="wrist1" class="wrist_joint" kp="300" kv="8"/>
    <position name="wrist2" joint="wrist2" class="wrist_joint" kp="300" kv="8"/>
    <position name="wrist3" joint="wrist3" class="wrist_joint" kp="300" kv="8"/>
  </actuator>
</mujoco>
