# Costs and success criteria of a rearrangement (paper Section V, Definitions 1-2).
costs:
  push: 1.0
  pick_place: 3.0
  ungraspable_no_direct_path: 3.0   # several pushes around an obstacle
success:
  tau_m: 0.03                       # every object within 3 cm of its goal
  step_limit_factor: 2              # at most 2N steps for N objects
  episode_timeout_s: 600.0          # a simulated episode (benchmark, evaluations) running longer fails: a timeout is a failure
  report_tilt_deg: 20.0             # not part of success (the paper's is position only): an object whose up axis stands
                                    # turned more than this from its goal's is named in the demo's ground truth (make demo
                                    # ended "success" with the mug, never acted on, knocked onto its side 2 cm from its goal)
