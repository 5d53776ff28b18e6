# PyBullet settings measured to give reliable grasps and pushes
# (shared/reference/pybullet-panda-facts.md).
physics:
  time_step: 0.004166666666666667   # 1/240 s
  solver_iterations: 50
  gravity: -9.81
friction:
  finger_lateral: 1.0
  object_lateral: 1.0
  floor_lateral: 0.5
  spinning: 0.001
gripper:
  gear_erp: 0.1
  gear_max_force: 50.0
settle:
  max_seconds: 3.0
  velocity_threshold: 0.001          # m/s below which an object counts as at rest
