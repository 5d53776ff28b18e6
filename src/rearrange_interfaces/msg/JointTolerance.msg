# Mirrors control_msgs/JointTolerance. 0 = default tolerance, -1 = no check.
string name
float64 position
float64 velocity
float64 acceleration
