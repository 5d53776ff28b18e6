<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>actor_node</name>
  <version>0.1.0</version>
  <description>Pinocchio IK, Ruckig trajectories, grasping with a stability predictor, pushing.</description>
  <maintainer email="robotics@example.com">Rearrangement team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rearrange_interfaces</exec_depend>
  <exec_depend>rearrange_common</exec_depend>
  <exec_depend>sim_bridge</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
