# PyBullet settings measured to give reliable grasps and pushes
# (shared/reference/pybullet-panda-facts.md).
physics:
  time_step: 0.004166666666666667   # 1/240 s
  solver_iterations: 50
  gravity: -9.81
  # Bullet deactivation of objects at rest: |v|^2 + |w|^2 below this for 2 s puts an object
  # to sleep (0 = never). A sleeping 7-object scene steps 5x faster (0.2 vs 1.0 ms), but the
  # closing fingers do not reliably wake it: off-centre grasps closed through sleeping
  # objects (pantry, 8 random-candidate grasps: 1 held with 1e-4, 6 without). Off until
  # that is solved; every teleport wakes objects anyway (objects.place_body).
  sleep_threshold: 0.0
friction:
  finger_lateral: 1.0
  object_lateral: 1.0
  floor_lateral: 0.5
  spinning: 0.001
  floor_rolling: 0.0          # rolling resistance of the table and the scene's boards and bins. With
                              # 0.001 a soup can knocked over at 0.3 m/s rolls 0.3 m and stops (with 0:
                              # 1.8 m in 5 s, and benchmark cans rolled off the table), but a can squeezed
                              # by an off-centre grasp no longer rolls out of it: random grasp candidates
                              # held (evaluate_actors seed 0: 82 -> 89 %) and the GSP, trained with 0, lost
                              # its margin (15 -> 6 points). 0 until the grasp data are made with it.
gripper:
  gear_erp: 0.1
  gear_max_force: 50.0
  move_tolerance_m: 0.002            # a Move succeeds when the width ends this close to the target
  extra_time_s: 0.5                  # allowed beyond |width change| / speed before giving up
  stopped_speed_m_s: 0.002           # finger speed below which a Grasp counts as stopped
settle:
  max_seconds: 3.0
  velocity_threshold: 0.001          # m/s below which an object counts as at rest
  angular_threshold: 0.01            # rad/s, so that a rocking object is not taken as at rest
  hold_seconds: 0.1                  # both must hold this long (not just at a bounce's apex)
arm:
  # PyBullet POSITION_CONTROL gains (its own defaults): with target velocities a 1 s
  # min-jerk move of all joints tracks within 8 mrad, ending within 0.2 mrad.
  position_gain: 0.1
  velocity_gain: 1.0
  start_tolerance_rad: 0.05          # a trajectory must start at the current joint state
  path_tolerance_rad: 0.1            # tracking error that aborts (e.g. the arm is blocked)
  goal_tolerance_rad: 0.01           # final error within which the goal counts as reached
  goal_time_s: 0.5                   # time after the last point to settle into the goal
  feedback_period_s: 0.1             # how often execute_trajectory reports progress
  # Observation pose: arm leaned back and folded, every link behind x = 0.13 m, so no robot
  # pixel covers the workspace or anything standing on it (checked with the camera).
  # Joints at least 0.36 rad inside the official limits.
  park: [0.0, -1.4, 0.0, -2.2, 0.0, 1.0, 0.785]
render:
  # ER_TINY_RENDERER settings; the projection is built from the camera intrinsics.
  near_m: 0.05                       # below the D415's depth_min so nothing close is clipped
  far_m: 5.0                         # beyond depth_max; the far plane is "no return"
  light_direction: [0.4, -0.3, 1.0]  # towards the light, in panda_link0
  # tiny: ER_TINY_RENDERER, always available. egl: hardware OpenGL through pybullet's
  # eglRenderer plugin (Mesa llvmpipe without a GPU); needs libEGL, and is loaded before any
  # body is created. Per 640x480 frame of a 7-test-object tabletop, this 2-core VM
  # (2026-12-16): tiny 330-380 ms, egl 155-200 ms (an earlier VM: ~90 and ~25 ms).
  renderer: tiny
  # The sim_bridge node renders on its own sim thread while the arm moves: with egl it keeps
  # ~14 Hz on the camera topics, with tiny ~9 Hz (python -m sim_bridge.bench_topics).
  bridge_renderer: egl
depth_noise:
  # Shape of the D415 dropout model (its size is in cell.yaml camera.noise).
  edge_jump_m: 0.01                  # depth step between neighbours that marks an edge pixel
  edge_share: 0.7                    # share of the dropped pixels taken from edge pixels
