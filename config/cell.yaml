# The Franka Panda cell with a RealSense D415 overlooking the table.
# One source of truth: nodes read this file and accept ROS parameters as overrides.
# Frames: panda_link0 is the robot base, its z axis up, the table top at z = 0.

camera:
  # D415 colour stream at 640x480 (aligned depth shares these intrinsics), no distortion.
  width: 640
  height: 480
  fx: 615.0
  fy: 615.0
  cx: 320.0
  cy: 240.0
  frame_id: camera_color_optical_frame
  rate_hz: 15.0
  depth_min_m: 0.16        # D415 minimum range at 640x480
  depth_max_m: 3.0
  # Pose of camera_color_optical_frame (z forward, x right, y down) in panda_link0.
  # Eye at (1.15, 0, 0.80) looking at (0.50, 0, 0.05): opposite the robot, above the table.
  translation: [1.15, 0.0, 0.80]
  rotation_xyzw: [0.66251209, 0.66251209, -0.24713909, -0.24713909]
  noise:
    enabled: false           # on in robustness tests
    depth_sigma_m_at_1m: 0.002   # axial noise grows with depth squared
    dropout_fraction: 0.01

workspace:
  # Region the objects may occupy, in panda_link0 (metres).
  x: [0.25, 0.80]
  y: [-0.40, 0.40]
  z: [-0.02, 0.60]
  table_height: 0.0
  max_reach: 0.80

robot:
  base_frame: panda_link0
  joint_names: [panda_joint1, panda_joint2, panda_joint3, panda_joint4,
                panda_joint5, panda_joint6, panda_joint7]
  finger_joint_names: [panda_finger_joint1, panda_finger_joint2]
  # Official limits (libfranka datasheet).
  position_lower: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
  position_upper: [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
  velocity: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
  acceleration: [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
  jerk: [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]
  effort: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
  speed_scaling: 0.5         # fraction of the limits used by the trajectory generator
  home: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]

gripper:
  max_width: 0.08
  usable_width: 0.078
  grasp_margin: 0.01         # required clearance between object width and opening
  grasp_force: 40.0
  finger_friction: 1.0
  speed: 0.1

ros:
  # Names of the contract (realsense2_camera defaults, franka_ros2 controllers).
  color_topic: /camera/camera/color/image_raw
  depth_topic: /camera/camera/aligned_depth_to_color/image_raw
  camera_info_topic: /camera/camera/color/camera_info
  joint_states_topic: /joint_states
  joint_states_rate_hz: 50.0
  trajectory_action: /panda_arm_controller/follow_joint_trajectory
  grasp_action: /panda_gripper/grasp
  move_action: /panda_gripper/move
  load_task_service: /sim/load_task
  ground_truth_service: /sim/ground_truth
  # The node graph's own names.
  observation_topic: /perception/observation
  observe_goal_service: /perception/observe_goal
  capture_background_service: /perception/capture_background
  execute_decision_action: /actor/execute_decision
  decision_topic: /coordinator/decision
  rearrange_service: /rearrange
