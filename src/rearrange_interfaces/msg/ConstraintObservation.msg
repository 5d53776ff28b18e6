# One environmental constraint (table, shelf board, bin, wall) seen by perception.
string id
string kind                     # e.g. "support", "wall", "bin"
geometry_msgs/Point centroid
geometry_msgs/Vector3 extents
float32[12] shape_code
float32[] points                # visible points, x y z flattened (base frame, subsampled)
