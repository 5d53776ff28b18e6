# Low-level actors (paper Sec. IV-D): kinematics, trajectories, collision checks, grasping
# with the grasp stability predictor (GSP), pushing with a simple MPC.
# Read by actor_node. Lengths in metres, angles in degrees unless named _rad, times in seconds.
# Grasp and push numbers follow shared/reference/pybullet-panda-facts.md.

kinematics:
  grasp_frame: panda_grasptarget
  damping: 1.0e-4            # damped least squares lambda (facts: 1e-4 gave < 0.01 mm)
  max_iterations: 60         # per restart
  stall_window: 15           # a restart stops when its error is above stall_ratio x the error
  stall_ratio: 0.97          # ... stall_window iterations before (pressed on a limit, out of reach);
                             # 400 hard poses: 255 solved as without it, 2.4x faster (10 / 0.9: 254)
  step: 1.0                  # fraction of the DLS step taken per iteration
  restarts: 6                # seed from the current state first, then home, then random
  position_tolerance: 0.0005  # converged below 0.5 mm ...
  orientation_tolerance_deg: 0.3  # ... and 0.3 degree (targets: 1 mm / 1 degree)
  joint_margin_rad: 0.01     # solutions keep this far inside the official position limits
  reach_m: 0.95               # shoulder-to-grasp-frame distance beyond which a pose is refused

trajectory:
  sample_period_s: 0.004166666666666667   # the simulator's step (1/240 s)
  cartesian_tolerance: 0.004  # a straight Cartesian segment may deviate this much ...
  max_subdivisions: 4         # ... else it is split at IK midpoints, this many times at most

collision:
  link_padding: 0.004        # robot link boxes grown by this (contact margin for the sim)
  check_step_rad: 0.03       # joint-space resolution of trajectory collision checks
  heightmap_cell: 0.005      # constraint point cloud -> columns of this footprint ...
  heightmap_min_points: 2    # points a cell needs to become a column (drops isolated noise) ...
  support_min_points: 1      # ... and to make its height known as a support: perception's constraint clouds
                             # hold one point per 8 mm voxel, so with 2 the table, boards and bin floors were
                             # never seen and every support height fell back on the lowest seen point (0.4-0.7
                             # cm up; 2.9 cm behind a bin wall); with 1 they were exact. (Columns from single
                             # points tripled a pantry scene's boxes, 735 -> 2,493, and its planning time.)
  heightmap_top_band: 0.006  # ... each column spans only the points this close to its cell's top ...
  heightmap_edge_pad: 0.002  # ... grown by this (about a pixel's footprint), within the cell
  floor_depth: 0.05          # the table slab reaches this far below its top
  support_step: 0.006        # height change along a push path that counts as a discontinuity

points:                      # an object's points before grasping or pushing estimate it
  stray_radius: 0.01         # a point with fewer than stray_min_neighbours others this close is a stray (a mixed-depth
  stray_min_neighbours: 3    # ... silhouette pixel: one 7 cm off the demo's mustard bottle moved its centre 2.4 cm);
                             # a surface thinned to 3 mm has 15-30 neighbours within 1 cm, a corner 6 or more
  stray_max_fraction: 0.02   # more isolated points than this share: a sparse cloud, not noise, nothing dropped (demo: 1-4 of ~2,000)
  detached_gap: 0.015        # points closer than this are one piece (DBSCAN); pieces with less than
  detached_max_fraction: 0.05  # ... this share of the points are dropped, the largest kept (0: off): wall points
                               # a mask bled onto (15 of 2,353, 6 cm behind a box) moved its centre 5.7 cm
  detached_max_total: 0.10    # pieces holding more than this in all: a sparse cloud (a mesh's vertices:
                               # a plate's rim apart from its base, 48 of 144), nothing split off

grasp:
  candidates: 96             # sampled per object before scoring
  max_tilt_deg: 35.0         # approach up to this far from vertical (top-down and tilted)
  depth: [0.0, 0.035]        # grasp frame this far below the sampled surface point
  random_yaw_fraction: 0.2   # candidates with an arbitrary closing axis; the rest close across the footprint's
                             # narrow side, a quarter of them exactly, the others within yaw_jitter_deg. At 1.0 (any
                             # yaw, as the paper's sampler) the GSP chose as well (evaluate_actors --trials 20: GSP 98 /
                             # 94 %, random 91 / 79 %, seeds 0 / 1; here, seed 0: 97 / 84 %), but in clutter boxes near the
                             # gripper's width were refused as too wide: benchmark --methods hetgnn --trials 3, 2 of 21
                             # successes at 1.0 against 4 of 20 (of 21; one pantry episode unfinished) at 0.2 (docs/results.md)
  yaw_jitter_deg: 20.0       # spread of the closing axis around the narrow side
  top_face_share: 0.6        # candidates started on top-facing points (normal within ~45 deg of up); the rest
                             # anywhere that faces up at all (rims, curved and vertical sides). Uniform (0) with tilts
                             # to 55 deg and a GSP trained on it: GSP 83 %, random 80 % (evaluate_actors --trials 20,
                             # seed 0; docs/actors.md): the GSP chose tilted grasps that drop bottles; with the shipped
                             # GSP, 96 / 92 % against 80 / 78 % (seeds 0 / 1): a wider margin, a lower GSP success
  finger_below_target: 0.0125   # fingertips reach this far beyond the grasp frame
  palm_above_target: 0.031   # palm bottom above the grasp frame
  support_clearance: 0.004   # fingertips stay this far above the support surface
  approach_distance: 0.10    # pre-grasp: back along the approach axis
  lift_height: 0.10          # straight up after closing
  transfer_clearance: 0.05   # carried object's bottom clears constraints by this
  release_height: 0.004      # object bottom this far above the surface when released
  retreat_distance: 0.08     # back along the approach axis after releasing
  approach_speed: 0.15       # m/s, at most, on the last approach, the lift and the descent
  carry_speed: 0.15          # m/s, at most, of the grasp frame while carrying (the transfer): held by friction
                             # alone, objects slid in the fingers on a full-speed carry (a mustard bottle 2.4 cm,
                             # ending 5 cm off its goal; 1.4 cm at 0.3 m/s, 0.3 cm at 0.15)
  carry_turn_rate: 0.5       # rad/s, at most, of the hand's turn on the transfer (a turn to the goal's yaw spins the
                             # object about the fingers)
  min_held_width: 0.004      # a closed gripper wider than this holds something
  grasp_epsilon: 0.01        # franka Grasp epsilons (inner and outer) around the expected width
  open_margin: 0.01          # open this much wider than the object on each side
  way_in_margin: 0.001       # sampling keeps a candidate only if the open hand, grown by this, misses the object all the way in
                             # from the pre-grasp (the joint path strays from the line; 60 on a tall box: 0 mm let 6 through that FCL refused, 1 mm none, 4 lost)
  completion: extrude        # shape completion: extrude (rims down to the support) | mirror (+ reflection) | none
  rank_tilt_penalty: 0.1    # GSP ranking: score minus this x tilt / max_tilt ... (grasp data: lifted and
  rank_centre_penalty: 0.05 # ... held 98 % top-down vs 71 % at 35 deg; 93 % within 5 mm of the centre vs 67 %
                            # beyond 5 cm) minus this x the grasp's horizontal offset / the footprint's half-diagonal
  rank_lever_penalty: 0.0   # ... minus this x gravity's horizontal lever about the closing line (the distance from it of the
                            # completed points' voxel centroid) / the half-diagonal: a mug held off its centre of mass swings
                            # about the fingers like a pendulum and is set down on its side (scripts/experiments/carry_stages.py).
                            # 0.2: upright 84 / 84 one-object pick-places against 82; benchmark (HetGNN and expert, 70
                            # episodes) success 40 against 41, mugs over 8 / 56 against 11 / 59 (docs/actors.md, 2026-12-25): off
  min_gsp_score: 0.0         # > 0: candidates the GSP scores below this are not tried (a refusal names the best score); in
                             # session 37's benchmark a grasp scored under 0.1 failed or left its object over in 37 of 111;
                             # 0.1: benchmark (HetGNN and expert, 70 episodes) success 39 against 41 (docs/actors.md): off
  match_goal_yaw: false      # turn the object to the goal's yaw when placing (pointcloud.matching_turns): off, since
                             # turned carries dropped or misplaced objects (evaluate_actors --trials 3: GSP 12/15 vs 13/15;
                             # a banana turned 175 deg landed 28 cm off, a mustard bottle 5 cm); the mugs did land closer
  goal_yaw_last_resort: true # with match_goal_yaw off: the turn to the goal's yaw is tried after every other turn was
                             # refused (a mug whose quarter turns all put its handle into the wall beside its goal)
  align_min_aspect: 1.8      # with match_goal_yaw off: an object whose footprint rectangle is this many times longer
                             # than wide (a standing cracker box 2.7, a sugar box 2.4) is turned so that its long side
                             # lies along the goal's, at most a quarter turn either way; unturned, a cracker box placed
                             # 77 deg off its goal's yaw covered a bottle's goal beside it (pantry), another a
                             # mustard bottle's (novel). 0: off
  place_reference: rectangle # the point put on the goal's: rectangle (the footprint rectangle's centre, which a mug's
                             # handle pulls half its reach away) or area (pointcloud.area_centre, near a mug's body);
                             # area, evaluate_actors --trials 20 --seed 0: GSP 98 %, random 92 % (rectangle 98 / 91), median
                             # error mug 1.47 cm (1.59), banana 0.26 (0.46), but mustard bottle 0.49 (0.27), sugar box 0.21
                             # (0.08): the visible points' area is as much the camera's as the object's
  turn_step_deg: 5.0         # footprint turns tried this far apart ...
  turn_tolerance: 0.001      # ... the smallest within this (m, mean point distance) of the best match wins (rendered test
                             # objects: a box's half turn within 0.05 mm, a bottle unturned within 0.1 mm mostly,
                             # a mug's handle or a banana turned away 2-3 mm worse)
  turn_max_shift: 0.015      # the footprint fit moves the centre at most this far (seen: up to 9 mm on a banana)
  goal_slack: [0.005, 0.01, 0.015, 0.02]  # goal occupied or its path blocked: aims this far from it (8 directions each,
                                    # nearest first) are tried too; 2 cm + a push's own tolerance (8 mm) still lands within tau
  goal_clear_above: 0.004    # a goal is taken where another object stands in the footprint more than this above the
                             # support (the carry's 1.2 cm bottom gap let a soup can be set down on a tray's 8 mm floor,
                             # and both left the table when the tray was moved)

occlusion:                   # space another object hides from the camera (actor_node.occlusion)
  cell_px: 4                 # the shadows' depth image: cells this many camera pixels wide (6 mm at 1.5 m) ...
  grow_cells: 0              # ... each shadow widened by this many cells (a subsampled cloud's gaps) ...
  margin_m: 0.01             # ... a point this much farther from the camera than another object's surface is hidden
  rank_hidden_fingers_last: false  # grasp candidates whose fingers come down in hidden space go after the others
  max_hidden_fingers: 0.2    # candidates with more of their finger volume hidden are not tried; none left: the pick-place
                             # is refused, naming the objects in the camera's way (the coordinator moves them first). 1: off.
                             # Benchmark, HetGNN + expert, 70 episodes: grasp-phase failures 8 against 16, success 42
                             # against 41 (docs/actors.md, 2026-12-25)
  push_starts: false         # the same cap on the closed fingers at a push start: a start with more hidden moves back, and
                             # where none within push.max_start_back is seen the push is refused as partly hidden (on:
                             # success 44 against 42 with the grasp cap alone, HetGNN 20 against 21, pushes failed 27 / 223
                             # against 23 / 232: off)

gsp:
  grid: 16                   # voxels per side of the GSP input (6.25 mm voxels)
  extent: 0.10               # metres per side, centred on the grasp frame (covers the fingers)
  channels: [8, 16, 32]      # 3-D conv widths (small: trains in minutes on 2 CPU cores)
  hidden: 64

push:
  segment_length: 0.015      # facts: 1.5 cm segments
  speed: 0.05                # m/s along a segment
  reposition_angle_deg: 25.0  # pusher-to-object angle that triggers a re-position
  backoff: 0.015             # leaving the object: back this far from it ...
  lift: 0.06                 # ... and up this much (re-approach: this high above its top)
  start_gap: 0.02            # pusher starts this far behind the object
  start_step: 0.005          # ... then this much further back at a time until the arm clears the object's points
  max_start_back: 0.12       # ... at most this much further (the palm and link 7 behind a tall object)
  pusher_half_thickness: 0.010  # closed fingers along the push direction
  pusher_half_width: 0.018      # ... and across it
  min_tip_clearance: 0.01    # fingertips this far above the support when pushing low objects
  palm_clearance: 0.006      # palm bottom this far above the object's top where possible
  tall_pitch_deg: 35.0       # where the palm would touch the object: tip the hand forward this much (fingertips lead; > 26 deg clears the palm), else upright
  tall_pitch_alternatives_deg: [45.0, 30.0]  # ... else these (the first out of reach near the base), before upright
  goal_tolerance: 0.008      # stop pushing when the object is this close to its goal
  max_pushes: 10             # straight pushes (each re-planned from a fresh observation; a re-position ends one)
  max_segments: 60           # segments over all pushes
  max_duration_s: 75.0       # no new push or segment starts past this much wall time of one decision (it ends as a
                             # failed push: the coordinator re-observes and goes on, where its actor_timeout_s, 120 s,
                             # would have ended the whole call; a crowded push ran past that in session 35's demo)
  mpc_angles_deg: [-30.0, -15.0, 0.0, 15.0, 30.0]  # candidate corrections per segment
  voxel: 0.01                # voxel size of the MSE between the object and its goal
  min_visible_fraction: 0.15  # fewer points than this share of the push's first view: the prediction stands in
  track_iterations: 20       # ICP iterations fitting the first view to a partial one after each segment
  track_gate: 0.02           # ... pairs further apart than this are left out
  track_voxel: 0.005         # ... the seen points thinned to one per this first (3 mm: 2.8x the points and the time)
  track_max_residual: 0.004  # ... a fit whose median distance exceeds this is not trusted
  self_filter_margin: 0.006  # observed points this close to the arm's link boxes are the arm's, not the object's
  max_distance_from_base: 0.65  # facts: a wide box flipped at 0.70 m
  path_clearance: 0.005      # the swept footprint is grown by this for the path check (walls, columns)
  detour_along: [0.0, 0.25, 0.5, 0.75, 1.0]  # straight path blocked: via points at these fractions of it ...
  detour_side: [0.04, 0.08, 0.12, 0.16]      # ... this far to either side (objects in the way are 4-10 cm across)
  via_tolerance: 0.015       # a via point is reached this close (the next leg is re-planned from there)
  max_legs: 3                # legs of one push decision (a detour, and one more if the object came off it)
  max_pose_searches: 4       # paths passing the path checks whose pusher poses are searched per route for the straight aims (IK costs seconds) ...
  max_detour_searches: 12    # ... and for the two-leg detours (both legs' poses each)
  same_start_deg: 10.0       # a push direction whose pusher start fits no mode rules out the aims and first legs this close to it
  tip_friction: 0.5          # object-on-support friction for the tipping rule (facts: floor 0.5 x object 1.0)

train:
  val_fraction: 0.15
  batch_size: 128
  learning_rate: 0.001
  weight_decay: 0.0001
  max_epochs: 40
  patience: 6                # epochs without a better validation loss before stopping
  augment_flip: true         # mirror across the closing axis (a parallel grasp is symmetric)

node:
  fresh_state_s: 0.5         # trajectories start from a /joint_states (50 Hz) newer than the request, waited for this long
