# The expert planner (paper Sec. IV-E: labels and the upper-bound baseline) and the training
# dataset it annotates. Read by sim_bridge.expert, sim_bridge.generate_dataset and
# sim_bridge.dataset_sheet. Costs and tau come from task.yaml, the gripper from cell.yaml.
# Lengths in metres.

planner:
  # What a direct pushing path must not touch: the constraint boxes only, or also the other
  # objects where they stand at that moment (state-dependent paths). The labels, the expert
  # and the model/plan baselines all use the objects too, because the push actor refuses a
  # path through another object: with constraints only, the first benchmark (docs/results.md,
  # 312d4d6) saw 604 refused pushes against 93 made. The paper's expert cost of 8.42 on
  # tabletop-5 also suggests it (ours, seeds 0-2: 6/5/5 with constraints, 8/7/9 with objects).
  path_obstacles: constraints_and_objects   # constraints | constraints_and_objects
  path_lift: 0.003              # the swept prism starts this far above its support surface
  block_clearance: 0.005        # an object closer than this to another's goal occupies it
  # The goal an occupant blocks: the other object at its goal position as the actors leave it
  # (as_moved: its start orientation, and each quarter turn of it if it can be picked; the
  # actors refuse a goal only if every such footprint meets a neighbour) or in the task's goal
  # pose (task). Success is a position within tau, so the goal yaw is never reached; with
  # "task", the first benchmark's expert met goals it had planned as free refused as occupied.
  goal_orientation: as_moved    # as_moved | task
  buffer_grid: 0.02             # candidate buffer spots: a grid of this pitch per surface
  buffer_clearance: 0.01        # a buffer closer than this to a placement overlaps it
  buffer_max_distance: 0.0      # buffers at most this far from the base (0: anywhere; the
                                # benchmark's baselines use actors.yaml push.max_distance_from_base,
                                # beyond which the actor refuses a push)
  buffer_min_distance: 0.0      # buffers on the object's own surface at least this far from it (0: any;
                                # the benchmark's baselines use task.yaml's tau: a spot closer is one
                                # the push actor calls reached at once, without moving the object, and
                                # the expert re-planned the same 2 cm nudge of a tuna can for 10 steps)
  buffer_candidates: 60         # candidate spots examined per occupant (nearest first)
  buffers_per_object: 4         # spots kept per occupant, each with other overlaps
  max_expansions: 200000        # A* gives up beyond this many nodes (reported infeasible)
  enumerate_ties: true          # record every optimal first move (search from each successor)

dataset:
  images_per_group: 12          # images of one object set in one constraint layout
  objects: {low: 4, high: 7}    # objects per group, uniform
  scenes: [tabletop, shelf, bins]   # training constraints (random variants of each)
  group_tries: 6                # object sets / layouts redrawn before a group is given up
  config_tries: 60              # configurations tried per group for its images
  constraint_points: 2048       # points kept per constraint element (float16)
  png_compression: 3            # OpenCV PNG level for the stored images (0-9)
  renderer: tiny                # tiny (as the benchmark's camera) | egl (faster, llvmpipe)

sheet:
  fraction: 0.02                # share of the pairs drawn on the contact sheet
  pairs_per_page: 8
  tile_width: 320               # each of start | goal is scaled to this width
