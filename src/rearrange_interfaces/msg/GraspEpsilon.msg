# Mirrors franka_msgs/GraspEpsilon: accepted deviation of the grasped width (metres).
float64 inner
float64 outer
