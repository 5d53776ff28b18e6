# Environmental constraints (paper Sec. V-A): tabletop, shelf, bins, pantry and a novel layout.
# Read by sim_bridge.scenes. Lengths in metres in panda_link0 (table top at z = 0), RGBA in [0, 1].
# Every scene dimension is a range {default, low, high}: the fixed instance (evaluation) uses
# the defaults, random variants (training, "arbitrary constraints") draw uniformly in [low, high].
# All of it stays inside the camera's view (eye at x = 1.15 m looking back at the robot) and the
# Panda's reach: raised levels face the camera, bins are shallow, no board covers another level.

common:
  surface_margin: 0.02      # placements keep this far from edges, steps and walls
  wall_thickness: 0.012     # bin walls, dividers, pantry walls
  board_thickness: 0.02     # the wooden top of shelves and platforms
  riser_inset: 0.003        # risers sit this far inside their board's edge (a visible lip)
  overhang: 0.07            # raised boards run this far past the workspace edge they touch
  reach_polygon_sides: 96   # polygon standing in for the reach disc when clipping surfaces
  colors:                   # wood, white and grey: distinct from every object colour
    table: [0.60, 0.44, 0.29, 1.0]    # oak
    board: [0.87, 0.75, 0.57, 1.0]    # light wood
    riser: [0.93, 0.93, 0.90, 1.0]    # white
    wall: [0.52, 0.53, 0.56, 1.0]     # grey
    bin: [0.80, 0.81, 0.83, 1.0]      # light grey

table:                      # the slab the Panda base stands on; its top is z = 0
  x: [-0.35, 0.95]
  y: [-0.65, 0.65]
  thickness: 0.04

shelf:                      # table plus one raised board: a step that cannot be pushed across
  height: {default: 0.08, low: 0.06, high: 0.12}
  depth: {default: 0.22, low: 0.16, high: 0.30}   # how far the board reaches into the workspace
  sides: [back, left, right]  # edge it stands on (back = robot side); fixed instance: first
  # Random variants only (training data; the fixed instance has one board): with this
  # probability a second board stands on the lower one's outer part, a level above a raised
  # level (moves between them are pick-place, as between a pantry's two levels).
  upper_fraction: 0.5
  upper_rise: {default: 0.06, low: 0.05, high: 0.08}    # above the lower board
  upper_depth: {default: 0.12, low: 0.10, high: 0.14}   # how far it reaches into the workspace
  upper_min_strip: 0.12     # the lower board keeps at least this much in front of it

bins:                       # open shallow bins standing on the table, side by side along y
  count: {default: 2, low: 2, high: 3}
  inner_x: {default: 0.28, low: 0.18, high: 0.30}
  inner_y: {default: 0.30, low: 0.16, high: 0.30}
  wall_height: {default: 0.08, low: 0.05, high: 0.11}   # <= 0.12 so the hand reaches in
  centre_x: {default: 0.62, low: 0.45, high: 0.64}   # front half: table space at the back
  floor_thickness: 0.01
  gap: 0.06                 # least gap between neighbouring bins

pantry:                     # two raised levels side by side at the back, table in front, walls
  low_height: {default: 0.06, low: 0.05, high: 0.08}    # level on the +y side
  high_height: {default: 0.12, low: 0.10, high: 0.14}   # level on the -y side (tall objects on it stay in view)
  back_x: {default: 0.18, low: 0.16, high: 0.20}        # back edge of both levels
  front_x: {default: 0.50, low: 0.46, high: 0.54}       # front edge, facing the camera
  split_y: {default: 0.0, low: -0.08, high: 0.08}       # where the two levels meet
  side_wall_y: {default: 0.43, low: 0.42, high: 0.46}   # inner faces of the side walls
  side_wall_height: {default: 0.10, low: 0.06, high: 0.12}  # above the high level
  back_wall_height: {default: 0.06, low: 0.04, high: 0.08}  # above the high level

novel:                      # unseen in training: an L-shaped low platform, one bin, a divider
  platform_height: {default: 0.045, low: 0.035, high: 0.055}
  arm_depth: {default: 0.17, low: 0.14, high: 0.20}     # arm A: x extent past workspace x0
  arm_length: {default: 0.22, low: 0.18, high: 0.26}    # arm B: x extent past arm A
  arm_width: {default: 0.20, low: 0.16, high: 0.24}     # arm B: y extent from workspace y1
  arm_y0: {default: 0.06, low: 0.0, high: 0.10}         # arm A: its -y edge
  bin_size: {default: 0.22, low: 0.20, high: 0.25}      # inner side of the square bin
  bin_centre_x: {default: 0.63, low: 0.61, high: 0.65}
  bin_centre_y: {default: -0.25, low: -0.26, high: -0.22}
  bin_wall_height: {default: 0.07, low: 0.06, high: 0.08}
  divider_x: {low: 0.50, high: 0.74}                    # a low wall along x on the table
  divider_y: {default: 0.05, low: 0.02, high: 0.08}
  divider_height: {default: 0.06, low: 0.05, high: 0.07}

sampler:                    # sim_bridge.sampler: random tasks the way the paper makes them
  object_clearance: 0.01    # least gap between objects when they are placed
  drop_height: 0.005        # objects are released this far above their surface, then settle
  placement_tries: 300      # random poses tried per object before the configuration is dropped
  configuration_tries: 300  # goal configurations tried before giving up (the bins need
                            # up to ~80 when unachievable draws are re-initialised)
  start_tries: 10           # start configurations tried per goal configuration
  redraw_objects_after: 5   # failed goal configurations before the object set is redrawn
  max_shift: 0.02           # settling may move an object this far, else it was not stable
  max_tilt_deg: 10.0        # more than this from its rest orientation counts as toppled
  level_tolerance: 0.01     # its bottom must stay this close to its surface's height
  min_visible_pixels: 150   # at the camera's full resolution, in both start and goal
  visibility_scale: 0.5     # the visibility check renders at this fraction of the resolution
  min_displacement: 0.04    # a start this close to its goal is redrawn (> tau: not solved)
  task_reach: 0.65          # sample_task (benchmark, demo, evaluations) keeps every object
                            # this close to the base: the pusher is reliable within ~0.65 m
                            # (facts: a wide box flipped at 0.70 m); dataset groups use
                            # cell.yaml workspace.max_reach, as their labels were made with it
