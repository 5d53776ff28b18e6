# One perceived object: geometry in the robot base frame and learned features.
string id
geometry_msgs/Point centroid    # 3-D location z (metres, base frame)
geometry_msgs/Vector3 extents   # axis-aligned size of the object's points (metres)
float32[12] shape_code          # encoder E_phi of the object's 32^3 voxel grid
float32[10] match_features      # Siamese embedding h used for current-goal matching
uint32 pixel_count              # size of the instance mask
float32[] points                # visible points, x y z flattened (base frame, subsampled)
