# One coordinator decision: which object to move next, how, and where to.
string ACTION_PUSH = "push"
string ACTION_PICK_PLACE = "pick_place"

std_msgs/Header header
uint32 step                     # 0-based step of the episode
string object_id                # id of the current object (perception's id)
string action                   # ACTION_PUSH or ACTION_PICK_PLACE
float32 p_o                     # object-selection score of the chosen object
float32 p_a                     # push probability of the chosen object (push if > 0.5)
geometry_msgs/Point target      # goal location of the object in the robot base frame
