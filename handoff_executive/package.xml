<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>handoff_executive</name>
  <version>0.1.0</version>
  <description>ROS 2 node serving the /execute_handoff action: the whole handoff, executed.</description>
  <maintainer email="maintainers@handoff-planner.dev">Handoff planner maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>handoff_core</exec_depend>
  <exec_depend>handoff_msgs</exec_depend>
  <exec_depend>handoff_ros</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
