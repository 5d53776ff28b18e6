"""How a grasp-sampling pre-filter agrees with the planner's FCL check after IK (shared by the
grasp and clutter tests)."""

from __future__ import annotations

import numpy as np

from actor_node.motion import translate
from actor_node.trajectories import PlanningError


def agreement(pick, candidates, passes, scene, rng) -> tuple[int, int, int, int]:
    """(checked, refused by FCL, let through by the filter but refused by FCL, refused by the
    filter but accepted by FCL) over the reachable ``candidates``: the open hand's way in from
    the pre-grasp, IK-solved at 11 points, checked against ``scene``."""
    m = pick.motion
    checked = rejected = let_through = lost = 0
    for cand in candidates:
        try:
            q = m.ik(cand.pose, pick.observe_q, rng, "grasp")
            way_in = [m.ik(translate(cand.pose, -s * cand.approach), q, rng, "approach")
                      for s in np.linspace(pick.cfg.approach_distance, 0.0, 11)]
        except PlanningError:
            continue  # out of reach: the filter has nothing to agree with
        hit = m.collision.path_collision(scene, way_in, pick.opening(cand.width))
        ok = passes(cand.pose, cand.width)
        checked += 1
        rejected += hit is not None
        let_through += ok and hit is not None
        lost += not ok and hit is None
    return checked, rejected, let_through, lost
