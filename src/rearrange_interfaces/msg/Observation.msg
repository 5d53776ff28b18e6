# Everything perception extracts from one RGB-D frame.
std_msgs/Header header          # stamp and frame of the source image
ObjectObservation[] objects
ConstraintObservation[] constraints
float32 latency_ms              # segmentation + features for this frame
