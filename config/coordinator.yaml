# The HetGNN coordinator and its learned baselines (paper Sections IV-B, IV-C, IV-E).
graph:
  shape_code_dim: 12          # E_phi(V)
  location_dim: 3             # z, robot base frame (metres)
model:
  hidden: 64                  # 8 message functions x 3 layers, trains in minutes on 2 cores
  heads: 1
  conv: gatv2                 # gatv2 | gat: GAT's static attention cannot single out the
                              # object on a goal (val. object selection 0.90 vs 0.98, 60 groups)
  layers: 3                   # three graph-attention layers (paper)
  head_hidden: 64             # the two MLP heads on the current nodes
  dropout: 0.0
  edge_offset_scale_m: 0.1    # > 0: every edge's attention also reads the source's location
                              # minus the destination's, in units of this (0: node features only)
  edge_path_features: false   # true: the object relations' attention also reads six push-path
                              # distances (edge_geometry); validation 0.927 / 0.923 but held out
                              # 0.861 / 0.894 against 0.883 / 0.910 without (2026-12-17); with features
                              # as live, the factored head and mirror images, three networks
                              # 0.936 / 0.963 against 0.937 / 0.964 (2026-12-25): off
  goal_cross_edges: false     # true: HetGNN also reads every current object -> every goal and back
                              # (graph.CROSS_EDGE_TYPES, beyond the paper's correspondence edges)
  action_head: factored       # HetGNN's action head. mlp: one push logit (paper). factored: push unless
                              # graspable and no direct push path (the expert's rule), from a graspable
                              # logit on the node's own features and a direct-path logit on its embedding,
                              # each also trained on the expert's fact (loss.factor_weight)
  members: 3                  # networks trained alike from seeds train.seed + k (coordinator_node.ensemble);
                              # the decision averages their scores and push logits: HetGNN held out
                              # 0.896 / 0.930 for one network, 0.909 / 0.936 for three (2026-12-24)
loss:
  huber_delta: 1.15           # object-selection head
  action_weight: 0.65         # lambda: L = L_object + lambda * L_action (BCE on push)
  listwise_weight: 0.0        # > 0: + this x -log of the softmax mass (scores / listwise_temperature, over the
  listwise_temperature: 0.1   # objects not at their goal) on the expert's optimal first objects (training.listwise_loss)
  factor_weight: 0.2          # factored action head: + this x BCE of its graspable and direct logits
  graded_temperature: 0.0     # > 0: the object head's Huber target is exp(-(the plan's cost moving that object
                              # first - the optimal cost) / this) instead of 1 / 0 (the dataset's first_cost,
                              # planner revision 4; 0 for an object no plan moves first). One network held out
                              # 0.908 (T 1) and 0.910 (T 2) against 0.916 with 0 / 1 (2026-12-25): off
  pairwise_weight: 0.0        # > 0: + this x the logistic loss over each graph's object pairs ordered by the plan's
  pairwise_temperature: 0.1   # cost moving each first (first_cost; training.pairwise_loss), scores / this. One
                              # network held out 0.927 / 0.949 against 0.916 / 0.954 without, three 0.940 / 0.963
                              # against 0.937 / 0.964 (2026-12-25): off
  aux_weight: 0.0             # > 0: + this x BCE of a training-only head on the current nodes that
  aux_targets: []             # predicts the expert's facts named here (direct, occupant, graspable:
                              # a free straight push, standing on another's goal, graspable)
train:
  epochs: 30
  batch_size: 128
  lr: 0.003
  weight_decay: 0.0001
  patience: 5                 # early stopping on validation loss
  val_fraction: 0.1
  seed: 0
  height_shift_m: 0.0         # each training graph raised by U[0, this] (objects, goals and
                              # constraints alike): the labels depend on relative heights only
  lr_decay: 0.3               # < 1: multiply the learning rate by this when the validation loss
  lr_decay_patience: 2        # has not improved for this many epochs (1.0: constant rate)
  lr_schedule: plateau        # plateau: lr_decay as above; cosine: the rate falls from lr to lr x lr_decay
                              # along half a cosine over the epochs (a fixed budget of epochs)
  code_noise: 0.3             # object shape codes get N(0, this x their training std) per node
                              # and batch (training.jitter_codes): held out, 0.858 / 0.896 -> 0.861 / 0.921
  grasp_code_noise: 0.15      # the factored head's graspable branch gets its own, lighter jitter
  mirror_prob: 0.5            # > 0: each training graph is, with this probability, its mirror image in
                              # the robot's x-z plane (y -> -y, codes of the mirrored grids;
                              # training.mirror_batch): the Panda, the workspace and the expert are
                              # symmetric about it, so the mirrored scene keeps the expert's labels
                              # (three networks held out 0.932 / 0.962 -> 0.937 / 0.964, 2026-12-25)
decision:
  push_threshold: 0.5         # push if p_a > 0.5
  stop_margin_m: 0.005        # the loop calls an object placed within tau minus this of its goal, as
                              # perceived: perception's centroid of a bowl or a mug moves by up to
                              # ~5 mm with the view, and episodes ended 3.4 cm off in truth, 2.x as seen
  min_progress_m: 0.01        # an action the actor calls done that brought its object less than this
                              # closer, still not placed as perceived, counts as failed for the offer
                              # (not offered again until another action succeeds): a push "done within
                              # 26 mm" of a goal the loop wants within 25 was repeated 11 times (shelf)
  grasp_width_tolerance_m: 0.01  # an object seen wider than the gripper grasps (cell.yaml usable_width less
                              # grasp_margin) by more than this can only be pushed: its push's corridor is
                              # kept free of goals the policy would fill first (corridors.path_first)
  hidden_goal_fraction: 0.35  # the episode's message names each goal shown with less than this of its object's
                              # largest view in the scene (apparent areas): located from what shows, it may be
                              # centimetres off (a tuna can behind a cracker box, 8 %: 3.7 cm; goal_visibility)
  hidden_goal_top_fraction: 0.5  # ... and with less than this of its top: a bottle whose cap shows is located
                              # well however much of it is hidden (11 %: 1 mm)
nerp:
  k_neighbours: 3             # k-GNN over object centres
  push_mask_pixels: 5500      # push an object whose mask is larger than this (else pick-place);
                              # the starting value: train_coordinator fits it to the training data
free_space:
  # The episode loop moves an object aside when its goal is taken and it is itself known (from
  # an earlier refusal) to stand on another object's goal: a swap or a longer cycle, which
  # moves to the goals alone never undo (the first benchmark's tabletop-6/7 episodes stalled
  # on them). Like the paper's Model baseline, it goes to free space: the nearest spot on
  # these rings around it (between them, on the grid_step_m grid, where outlines are seen)
  # that keeps clearance_m from every other object and every goal (centroids; the footprint_*
  # gaps with outlines), inside cell.yaml's workspace and the pusher's reach (carried: max_reach).
  radii_m: [0.10, 0.14, 0.18, 0.22, 0.26, 0.30]
  directions: 16
  clearance_m: 0.12           # between centroids, for objects up to typical_width_m across; a wider mover
  typical_width_m: 0.10       # keeps what it is wider by on top (its least footprint width, as perceived)
  fallback_clearance_m: 0.06  # where no ring spot keeps clearance_m (a crowded table), the roomiest
                              # spots that keep at least this are offered instead
  footprint_clearance_m: 0.03 # with the perceived outlines (the loops have them): the gap a spot keeps
                              # between the mover's outline and every other object's and goal's ...
  footprint_fallback_m: 0.01  # ... or, where none keeps it, the roomiest spots keeping at least this
                              # (clearance_m and fallback_clearance_m: centroids, without outlines)
  pusher_room_m: 0.15         # an object set aside for a push keeps clear its corridor and this much
                              # behind its start: the pusher's hand and forearm come down there (a bottle
                              # set aside beside a plate's corridor still met the forearm, tabletop-7)
  level_tolerance_m: 0.01     # a spot aside stays on the level the object stands on: no constraint point
                              # (a wall, a bin, a shelf edge's drop) more than this above or below it
                              # within its outline grown by level_margin_m (the loop offered spots inside a
                              # bin beside a flat box on the table, which the actor refused three at a time)
  level_ring_m: 0.03          # the level: the median constraint point around the object's outline (out to
                              # this) from 3 cm under its lowest point to level_tolerance_m above it
  level_margin_m: 0.01
  level_min_points: 2         # points off the level that rule a spot out (one may be a flying pixel)
  grid_step_m: 0.02           # with outlines, the spots are this grid over the whole workspace, nearest ring
                              # (a radii_m step) first: on a crowded table the rings left none
  tries: 3                    # aside spots offered to the actor in turn while it refuses them
                              # (it checks footprints; these are centroids: with one spot, a flat
                              # cracker box's was refused as taken in 8 steps running of a
                              # tabletop-7 benchmark episode)
  reach_margin_m: 0.01        # a spot aside stays this far inside actors.yaml push.max_distance_from_base
                              # (carried aside: inside cell.yaml workspace.max_reach, as far as a goal may be)
                              # (a plate's spot 0.6498 m out was refused as beyond 0.65 m: the actor's own
                              # estimate of the object is a few millimetres off the coordinator's)
  open_room_m: 0.05           # carried aside, spots with no wall or edge within this of the object come
                              # first (a bowl carried into a bin could be neither picked nor pushed out)
  push_room_m: 0.06           # the pusher's room behind an object (push.start_gap, the closed fingers, a
                              # margin): pushed aside, spots with this much clear behind it come first; an
                              # object that only a push brings back: spots from which that push, with this
                              # room behind it, crosses no other goal come first
node:
  goal_timeout_s: 5.0         # perception of the goal image
  observation_timeout_s: 5.0  # a fresh observation after each action (camera alive?)
  actor_timeout_s: 120.0      # one decision executed by the actor
  episode_timeout_s: 1800.0   # a whole /rearrange call
