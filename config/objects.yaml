# Objects (paper Sec. IV-E and Fig. of the test objects): the training blocks and cylinders,
# and the everyday test set that differs from them in size, colour and shape.
# Read by sim_bridge.objects. Lengths in metres, masses in kg, RGBA in [0, 1]. Lateral and
# spinning friction come from sim.yaml (friction.object_lateral, friction.spinning).

physics:
  rolling_friction: 0.0        # the objects' own; the floor's is sim.yaml friction.floor_rolling
  mesh_decomposition: vhacd    # concave meshes: vhacd (cached next to the file) or hull
  vhacd_resolution: 100000

grasp:
  min_height: 0.015            # flatter than this: the fingers cannot close under it

train:                         # random blocks and cylinders
  cylinder_fraction: 0.4
  wide_fraction: 0.3           # push-only: wider than the 8 cm gripper in every direction
  narrow_side: {low: 0.030, high: 0.065}   # a graspable box has one side in here ...
  any_side: {low: 0.030, high: 0.140}      # ... and the other anywhere in here
  wide_side: {low: 0.085, high: 0.140}     # both sides of a push-only box
  box_height: {low: 0.030, high: 0.100}
  narrow_radius: {low: 0.016, high: 0.032}
  wide_radius: {low: 0.043, high: 0.070}
  cylinder_height: {low: 0.040, high: 0.120}
  density: 600.0               # painted wood
  mass: {low: 0.03, high: 0.8}
  saturation: {low: 0.75, high: 1.0}       # vivid toy colours; the test set is muted
  value: {low: 0.55, high: 0.95}

coordinator_train:             # the coordinator dataset's blocks and cylinders (object set
  # "train_full", generate_dataset's default). Same families and colours as train, which the
  # perception and GSP data still use, but sizes that span everyday objects (standing cereal
  # boxes to flat slabs) and reach the graspability boundary from both sides (the opening less
  # the margin, 6.8 cm in cell.yaml; grasp.min_height). Trained on train's sizes, with their
  # gap around the boundary (narrow <= 6.5 cm, wide >= 8.5 cm, heights 3-12 cm), the
  # coordinator guessed at standing boxes, flat cans and trays: held-out action accuracy 0.39
  # on a standing cracker box, 0.62 on the tuna can, 0.59 on the tray.
  cylinder_fraction: 0.4
  wide_fraction: 0.3
  narrow_side: {low: 0.025, high: 0.068}
  any_side: {low: 0.025, high: 0.200}
  wide_side: {low: 0.070, high: 0.200}
  box_height: {low: 0.010, high: 0.200}
  narrow_radius: {low: 0.015, high: 0.034}
  wide_radius: {low: 0.035, high: 0.075}
  cylinder_height: {low: 0.010, high: 0.160}
  density: 600.0
  mass: {low: 0.03, high: 0.8}
  saturation: {low: 0.75, high: 1.0}
  value: {low: 0.55, high: 0.95}

coordinator_compounds:         # object set "train_mixed" (generate_dataset --object-set): coordinator_train's
  # blocks and cylinders, and this fraction of them a random union of blocks and cylinders
  # instead, parts stacked on the one below (centred within half its reach, so the whole
  # stands) or standing beside the base, touching it. None is a test family (bowl, plate,
  # mug, bottle, ...): outlines with steps, notches and overhangs, beyond one convex prism.
  # Tried as the coordinator's second folder (2026-12-25) and not shipped: held out 0.932 /
  # 0.964 against 0.937 / 0.964 without (docs/coordinator.md "Compound training objects").
  fraction: 0.5
  min_parts: 2
  max_parts: 3
  stack_fraction: 0.5          # a part stacked on the one before, else beside the base
  side: {low: 0.020, high: 0.120}
  height: {low: 0.012, high: 0.100}
  radius: {low: 0.012, high: 0.055}
  slim_fraction: 0.5           # this many grow along one axis from parts narrow across it ...
  slim_side: {low: 0.020, high: 0.062}     # ... (within the 6.8 cm grasp limit, cell.yaml)
  slim_radius: {low: 0.012, high: 0.031}
  max_extent: 0.22             # footprint diagonal at most this (the shape grid is 0.25 m)

# The test set (YCB-like). dims by kind:
#   box [x, y, z] | cylinder [radius, height] | bowl [rim radius, base radius, height, wall]
#   plate [radius, thickness, rim height] | mug [radius, height, wall, handle reach]
#   bottle [radius, body height, neck radius, neck height]
#   mustard [x, y, body height, cap radius, cap height] | banana [arc radius, arc rad, thickness]
#   tray [x, y, height, wall]
test:
  - {name: soup_can, kind: cylinder, dims: [0.033, 0.101], color: [0.72, 0.25, 0.22, 1.0], mass: 0.35}
  - {name: tuna_can, kind: cylinder, dims: [0.043, 0.033], color: [0.55, 0.70, 0.80, 1.0], mass: 0.17}
  - {name: bottle, kind: bottle, dims: [0.032, 0.15, 0.013, 0.07], color: [0.35, 0.62, 0.55, 1.0], mass: 0.35}
  - {name: mustard_bottle, kind: mustard, dims: [0.085, 0.055, 0.14, 0.014, 0.04], color: [0.88, 0.70, 0.20, 1.0], mass: 0.43}
  - {name: cracker_box, kind: box, dims: [0.16, 0.06, 0.21], color: [0.80, 0.38, 0.26, 1.0], mass: 0.41}
  - {name: cracker_box_flat, kind: box, dims: [0.21, 0.16, 0.06], color: [0.70, 0.30, 0.33, 1.0], mass: 0.41}
  - {name: sugar_box, kind: box, dims: [0.09, 0.038, 0.175], color: [0.92, 0.88, 0.62, 1.0], mass: 0.51}
  - {name: bowl, kind: bowl, dims: [0.08, 0.045, 0.055, 0.008], color: [0.40, 0.52, 0.78, 1.0], mass: 0.15}
  - {name: plate, kind: plate, dims: [0.10, 0.012, 0.012], color: [0.70, 0.80, 0.92, 1.0], mass: 0.28}
  - {name: mug, kind: mug, dims: [0.032, 0.085, 0.006, 0.028], color: [0.58, 0.42, 0.70, 1.0], mass: 0.12}
  - {name: banana, kind: banana, dims: [0.12, 1.4, 0.035], color: [0.97, 0.90, 0.50, 1.0], mass: 0.12}
  - {name: tray, kind: tray, dims: [0.20, 0.14, 0.03, 0.008], color: [0.36, 0.47, 0.47, 1.0], mass: 0.25}
