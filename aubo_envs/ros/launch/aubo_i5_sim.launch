<?xml version="1.0"?>
<!-- The simulated Aubo i5 behind the robot's topics: joint_path_command in, joint_states out (in the namespace ns).
     roslaunch aubo_envs aubo_i5_sim.launch [rate:=250] [real_time_factor:=1.0] [model:=reach_scene.xml] [ns:=/]
     roslaunch starts a master first when ROS_MASTER_URI names none. -->
<launch>
  <arg name="rate" default="250"/>
  <arg name="real_time_factor" default="1.0"/>
  <arg name="model" default="reach_scene.xml"/>
  <arg name="initial_positions" default="0 0 0 0 0 0"/>
  <arg name="ns" default="/"/>
  <group ns="$(arg ns)">
    <node name="aubo_sim" pkg="aubo_envs" type="aubo_sim_node" output="screen" required="true"
          args="--rate $(arg rate) --real-time-factor $(arg real_time_factor) --model $(arg model) --initial-positions $(arg initial_positions)"/>
  </group>
</launch>
