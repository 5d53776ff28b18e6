cmake_minimum_required(VERSION 3.8)
project(rearrange_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Decision.msg"
  "msg/ObjectObservation.msg"
  "msg/ConstraintObservation.msg"
  "msg/Observation.msg"
  "msg/JointTolerance.msg"
  "msg/GraspEpsilon.msg"
  "srv/Rearrange.srv"
  "srv/ObserveGoal.srv"
  "srv/LoadTask.srv"
  "srv/GetGroundTruth.srv"
  "action/ExecuteDecision.action"
  "action/FollowJointTrajectory.action"
  "action/Grasp.action"
  "action/Move.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs trajectory_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
