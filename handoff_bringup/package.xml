<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>handoff_bringup</name>
  <version>0.1.0</version>
  <description>Brings the handoff graph up, records it to MCAP, replays bags.</description>
  <maintainer email="maintainers@handoff-planner.dev">Handoff planner maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>handoff_core</exec_depend>
  <exec_depend>handoff_msgs</exec_depend>
  <exec_depend>handoff_ros</exec_depend>
  <exec_depend>hander_grasp_planner</exec_depend>
  <exec_depend>receiver_grasp_planner</exec_depend>
  <exec_depend>arm_motion_planner</exec_depend>
  <exec_depend>handoff_executive</exec_depend>
  <exec_depend>jaco_sim_driver</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
