# Perception (paper Sec. IV-A, IV-B): segmentation of a colour + depth frame into objects and
# environmental constraints, the Siamese matching features, the voxel grids and shape codes.
# Read by perception_node. Lengths in metres, depths along the optical axis, pixels at the
# camera's resolution (config/cell.yaml).

background:
  # A model of the empty cell: the same camera looking at the constraints with no object.
  captures: 5                  # empty-scene depth frames combined by a per-pixel median
  depth_sigma_m_at_1m: 0.002   # D415 axial noise (grows with depth squared) for thresholds
  threshold_sigmas: 3.0        # an object pixel stands this many sigmas in front of the empty
  min_threshold_m: 0.005       # ... and at least this far (a 12 mm plate still shows)

segmentation:
  median_kernel: 5             # cv2.medianBlur of the depth first (3 or 5): noise and dropout
  depth_edge_m: 0.006          # a depth jump between neighbours above this + relative part ...
  depth_edge_relative: 0.004   # ... (fraction of depth) separates two surfaces
  color_edge: 0.07             # chromaticity jump between neighbours that separates objects
  color_min_value: 40          # darker pixels have no reliable chromaticity (0-255)
  min_pixels: 80               # blobs smaller than this are dropped (speckle, stray rims)
  fragment_pixels: 400         # pieces smaller than this join their best neighbour ...
  fragment_chroma: 0.25        # ... if their colours are no further apart than this
  merge_chroma: 0.05           # adjacent pieces with closer mean chromaticity may merge ...
  merge_continuity: 0.3        # ... if this share of their common border is depth-continuous
  attach_distance_m: 0.015     # a lone fragment this close in 3-D to its colour joins it
  rim_ratio: 0.25              # a same-coloured piece this much smaller ...
  small_piece_pixels: 800      # ... and below this size may be a rim or handle of the other
  occlusion_line_share: 0.9    # pieces split by an occluder: share of the line between
  max_object_extent_m: 0.35    # ... them on it or on the occluder, and their joint size
  occlusion_gap_px: 2          # on that line, a run of this many background pixels between two labelled
                               # ones counts as on it (the background showing past the occluder's edge)
  fallback_plane_distance_m: 0.008   # no empty scene: table-plane inlier distance
  fallback_min_plane_points: 4000    # ... and the size of a plane that counts as a constraint
  fallback_min_extent_m: 0.25        # ... and its length (the largest test object: 0.21 m)

constraints:
  # Planes fitted (Open3D RANSAC) to the empty-scene cloud become constraint nodes.
  voxel_m: 0.008               # the cloud is downsampled to this before fitting
  plane_distance_m: 0.006      # RANSAC inlier distance
  ransac_iterations: 300
  plane_refinements: 10        # least-squares refits of each RANSAC plane to its inliers (repeatable)
  max_planes: 14
  min_plane_points: 150        # smaller planes end the search
  horizontal_tolerance_deg: 12.0   # normal within this of z: a support; of horizontal: a wall
  cluster_eps_m: 0.025         # a plane's inliers split into pieces (two bins' floors)
  min_cluster_points: 80
  grid_side_m: 1.0             # constraint voxel grids: a 1 m cube (31 mm voxels)
  max_points: 6000             # points kept per constraint (evenly subsampled)

geometry:
  grid: 32                     # voxels per side (the encoder's input)
  object_grid_side_m: 0.25     # fixed metric cube: 7.8 mm voxels, size is preserved
  support_tolerance_m: 0.015   # an object's lowest point this close above a support rests on it
  max_points: 3000             # points kept per object (evenly subsampled)

matching:
  crop: 64                     # masked RGB-D crop side, pixels
  crop_margin: 1.15            # crop side = this x the mask's larger bounding-box side
  depth_range_m: 0.15          # depth channel = (depth - median) / this, clipped to [-1, 1]
  embedding: 10                # h in R^10 (paper Sec. IV-A)
  margin: 1.0                  # contrastive loss margin on L2-normalised embeddings

shape:
  code: 12                     # E_phi(V) in R^12 (paper Sec. IV-B)

data:
  # Rendered training crops and grids (perception_node.simdata), shared by both trainings.
  seed: 0
  train_objects: 200           # random training blocks / cylinders
  procedural_objects: 500      # procedurally generated shapes and colours (no test object)
  group_size: 6                # objects rendered together (occlusion, clutter)
  views: 8                     # renders of each group: poses, scenes, lighting, renderer
  val_fraction: 0.1            # objects held out for validation

train_matching:
  seed: 0
  epochs: 50
  batch_objects: 48            # objects per batch, two views each
  lr: 0.002
  weight_decay: 0.0001

train_autoencoder:
  seed: 1
  epochs: 8
  batch: 32
  lr: 0.002
  weight_decay: 0.0
  pos_weight: 2.0              # BCE weight of occupied voxels (they are the minority)

evaluation:
  # evaluate_perception: TEST objects, fixed scene instances.
  objects:                     # objects per task in each scene (latency: the 7-object frame)
    tabletop: 7
    shelf: 6
    bins: 6
    pantry: 6
    novel: 6
  latency_objects: 7
