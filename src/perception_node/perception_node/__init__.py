"""RGB-D segmentation, object matching, voxel shape codes, and the perception node."""
