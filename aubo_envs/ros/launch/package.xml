<?xml version="1.0"?>
<!-- Makes this folder the ROS package aubo_envs, so roslaunch finds aubo_i5_sim.launch and its node script.
     Put it on ROS_PACKAGE_PATH; aubo-sim-node prints the folder when given the print-package-path flag. -->
<package format="2">
  <name>aubo_envs</name>
  <version>0.1.0</version>
  <description>The MuJoCo Aubo i5 of the sb3-aacher Python package as a ROS 1 node (aubo-sim-node).</description>
  <maintainer email="noreply@example.org">sb3-aacher</maintainer>
  <license>MIT</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
</package>
